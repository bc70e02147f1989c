//! `sononav bench latency`: image → command latency of the running scan graph over loopback
//! DDS at 30 Hz. Starts sim_probe (robot mode, 30 Hz images), impedance_command, us_image
//! (relay), rl_policy, view_recognizer and the coordinator as processes, acquires `--view`
//! for up to `--steps` steps through the action, and for every step takes the decision image's stamp
//! (the coordinator's step status carries it) and the stamp of the target pose the step sent:
//! the image's capture → the command out, through the relay, both agents and the coordinator.
//! Baseline in the same run: the same work in one process without DDS (policy forward,
//! recognizer forward, the state machine's step) on images of the same phantom.

use anyhow::{Context, bail};
use coordinator::{Config as CoreConfig, Event, Machine, Output};
use sim_probe::phantom::{Phantom, PhantomSpec};
use sim_probe::{ImagingParams, Slicer, StdView};
use sononav_msgs::geometry_msgs::PoseStamped;
use sononav_msgs::sononav_msgs::{AcquireViewFeedback, AcquireViewGoal, AcquireViewResult, ScanStatus};
use sononav_runtime::{DiscoveryConfig, RosArgs, RosNode, qos};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn pct(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

struct Graph {
    procs: Vec<(String, Child)>,
}

impl Graph {
    /// SIGINT to each; true when every one exited 0 within 10 s.
    fn stop(&mut self) -> Vec<(String, bool)> {
        for (_, c) in &self.procs {
            let _ = Command::new("kill").args(["-INT", &c.id().to_string()]).status();
        }
        let deadline = Instant::now() + Duration::from_secs(10);
        self.procs
            .drain(..)
            .map(|(n, mut c)| {
                let ok = loop {
                    match c.try_wait() {
                        Ok(Some(s)) => break s.success(),
                        _ if Instant::now() > deadline => {
                            let _ = c.kill();
                            let _ = c.wait();
                            break false;
                        }
                        _ => std::thread::sleep(Duration::from_millis(50)),
                    }
                };
                (n, ok)
            })
            .collect()
    }
}

impl Drop for Graph {
    fn drop(&mut self) {
        for (_, c) in &mut self.procs {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

pub fn run(steps: u32, domain: u16, view: u8) -> anyhow::Result<()> {
    let dir = std::env::temp_dir().join(format!("sononav_latency_{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    eprintln!("[latency] the default v2 patient (subject 0; cached in data/cache)");
    let spec = PhantomSpec { model: sim_probe::PhantomModel::V2, ..Default::default() };
    let ph = Phantom::generate_cached(&spec, std::path::Path::new("data/cache")).map_err(anyhow::Error::msg)?;
    let vol = dir.join("phantom.mha");
    sim_probe::io::write_volume(&vol, &ph.volume, true)?;
    let bin_dir = std::env::current_exe()?.parent().context("the sononav binary's folder")?.to_path_buf();
    let env = [
        ("ROS_DOMAIN_ID", domain.to_string()),
        ("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST".into()),
        ("ROS_LOCALHOST_ONLY", "1".into()),
        ("OMP_NUM_THREADS", "1".into()),
    ];
    let volume = format!("volume:={}", vol.display());
    let nodes: [(&str, Vec<String>); 6] = [
        ("sim_probe", vec!["mode:=robot".into(), volume.clone()]),
        ("impedance_command", vec!["guard.max_step_m:=0.15".into()]),
        ("us_image", vec!["source:=relay".into()]),
        ("rl_policy", vec![]),
        ("view_recognizer", vec![]),
        (
            "coordinator",
            vec![
                volume,
                "scan.arrive_mm:=1.5".into(),
                "scan.arrive_deg:=1.0".into(),
                "scan.settle_s:=0.1".into(),
                "scan.arrive_timeout_s:=8.0".into(),
            ],
        ),
    ];
    let mut graph = Graph { procs: vec![] };
    for (name, params) in nodes {
        let bin = bin_dir.join(name);
        if !bin.is_file() {
            bail!("{} not found: build the nodes first (cargo build --release --workspace --bins)", bin.display());
        }
        let mut args = vec!["--ros-args".to_string()];
        for p in params {
            args.extend(["-p".into(), p]);
        }
        let log = std::fs::File::create(dir.join(format!("{name}.log")))?;
        let child = Command::new(&bin)
            .envs(env.clone())
            .args(&args)
            .stdin(Stdio::null())
            .stdout(log.try_clone()?)
            .stderr(log)
            .spawn()
            .with_context(|| format!("starting {}", bin.display()))?;
        graph.procs.push((name.to_string(), child));
    }
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    let (lat, received) = rt.block_on(measure(steps, domain, view))?;
    let exits = graph.stop();
    let base = baseline(&ph, lat.len().max(30))?;

    let mut l = lat.clone();
    l.sort_by(f64::total_cmp);
    let mut r = received;
    r.sort_by(f64::total_cmp);
    let mut b = base;
    b.sort_by(f64::total_cmp);
    println!("image → command, {} decisions at 30 Hz over loopback DDS (ms):", l.len());
    println!("| path | p50 | p99 | max |");
    println!("|---|---|---|---|");
    println!(
        "| graph: image stamp → target pose stamp (coordinator) | {:.2} | {:.2} | {:.2} |",
        pct(&l, 0.5),
        pct(&l, 0.99),
        pct(&l, 1.0)
    );
    println!(
        "| graph: image stamp → target pose received (observer) | {:.2} | {:.2} | {:.2} |",
        pct(&r, 0.5),
        pct(&r, 0.99),
        pct(&r, 1.0)
    );
    println!(
        "| baseline: the same work in one process, no DDS | {:.2} | {:.2} | {:.2} |",
        pct(&b, 0.5),
        pct(&b, 0.99),
        pct(&b, 1.0)
    );
    println!("graph / in-process (p50): {:.1}×", pct(&l, 0.5) / pct(&b, 0.5));
    let clean = exits.iter().all(|(_, ok)| *ok);
    println!(
        "SIGINT: {}",
        exits
            .iter()
            .map(|(n, ok)| format!("{n} {}", if *ok { "exit 0" } else { "FAILED" }))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let _ = std::fs::remove_dir_all(&dir);
    if !clean {
        bail!("not every node exited cleanly on SIGINT");
    }
    Ok(())
}

/// Per decision: target stamp − image stamp, and received − image stamp (ms).
async fn measure(steps: u32, domain: u16, view: u8) -> anyhow::Result<(Vec<f64>, Vec<f64>)> {
    let disc = DiscoveryConfig { domain_id: domain, localhost_only: true };
    let (mut me, ()) = RosNode::start_in(&disc, "sononav_latency", RosArgs::default(), &())?;
    let client = me.action_client::<AcquireViewGoal, AcquireViewResult, AcquireViewFeedback>(
        "/scan/acquire_view",
        "sononav_msgs/action/AcquireView",
    )?;
    let statuses = me.subscription::<ScanStatus>("/scan/status", qos::reliable_depth(100))?;
    let targets = me.subscription::<PoseStamped>("/probe/target_pose", qos::reliable_depth(100))?;
    let found = tokio::time::timeout(Duration::from_secs(60), client.wait_for_server(&mut me)).await;
    if found.is_err() {
        bail!("the coordinator's action server did not appear within 60 s");
    }
    tokio::time::sleep(Duration::from_secs(2)).await;
    eprintln!("[latency] acquiring view {view} for up to {steps} steps");
    let (id, accepted) = client.send_goal(AcquireViewGoal { view, max_steps: steps }).await?;
    if !accepted {
        bail!("goal rejected (see the coordinator's log)");
    }
    let result = client.result(id);
    tokio::pin!(result);
    let deadline = tokio::time::sleep(Duration::from_secs(30 + 5 * steps as u64));
    tokio::pin!(deadline);
    let mut decision: Vec<i64> = vec![];
    let mut sent: Vec<(i64, i64)> = vec![];
    loop {
        tokio::select! {
            r = &mut result => { r?; break }
            s = statuses.recv() => {
                if s.state == ScanStatus::STATE_NAVIGATING && s.step > 0 && s.detail.starts_with("coordinator: step") {
                    decision.push(s.header.stamp.to_nanos());
                }
            }
            t = targets.recv() => sent.push((t.header.stamp.to_nanos(), me.now().to_nanos())),
            _ = &mut deadline => bail!("no result within {} s", 30 + 5 * steps),
        }
    }
    // Drain what is in flight.
    let until = Instant::now() + Duration::from_millis(300);
    while Instant::now() < until {
        while let Some(t) = targets.try_recv() {
            sent.push((t.header.stamp.to_nanos(), me.now().to_nanos()));
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    // Each step's target is the first one stamped after its decision image.
    let mut lat = vec![];
    let mut rec = vec![];
    for s in decision {
        if let Some((t, r)) = sent.iter().filter(|(t, _)| *t >= s).min_by_key(|(t, _)| *t) {
            lat.push((t - s) as f64 / 1e6);
            rec.push((r - s) as f64 / 1e6);
        }
    }
    if lat.is_empty() {
        bail!("no decision was matched to a command");
    }
    Ok((lat, rec))
}

/// The same chain in one process: 150×150 image → policy Q-values, recognizer probabilities,
/// the machine's step (ms per decision).
fn baseline(ph: &Phantom, n: usize) -> anyhow::Result<Vec<f64>> {
    let stem = rl_policy::dqn::shipped(StdView::Psl, true);
    let policy = rl_policy::dqn::Policy::load(&stem, tch::Device::Cpu).map_err(anyhow::Error::msg)?;
    let net = view_recognizer::model::Net::load(
        &view_recognizer::train::shipped(view_recognizer::train::DEFAULT_WEIGHTS),
        tch::Device::Cpu,
    )
    .map_err(anyhow::Error::msg)?;
    let mut rec = view_recognizer::node::Recognizer::new(net, 150);
    let slicer = Slicer::new(&ph.volume);
    let params = ImagingParams::default();
    let patient = coordinator::patient::SkinPatient::new(sim_probe::ProbeKinematics::new(ph.skin.clone()), None);
    let mut m = Machine::new(
        CoreConfig {
            step: scan_model::StepConfig { max_steps: 10_000, ..Default::default() },
            ..CoreConfig::default()
        },
        patient,
    )
    .map_err(anyhow::Error::msg)?;
    let mut pose = ph.view(StdView::Psl);
    let mut now: i64 = 1_000_000_000;
    m.handle(now, Event::Pose { stamp: now, pose });
    m.handle(now, Event::Image { stamp: now });
    m.handle(now, Event::Goal { view: StdView::Psl, max_steps: 0 });
    let size = policy.meta.net.input;
    let mut out = vec![];
    for _ in 0..n + 5 {
        now += 33_000_000;
        m.handle(now, Event::Pose { stamp: now, pose });
        let img = slicer.slice(&pose, &params);
        let t = Instant::now();
        let mut f = rl_policy::env::box_downsample(&img, 150, 150, size);
        if policy.meta.net.heading {
            f.push(rl_policy::env::heading_byte(&pose, 0.0));
        }
        let obs: Vec<u8> = std::iter::repeat_n(f.as_slice(), rl_policy::env::FRAMES).flatten().copied().collect();
        let (action, _) = policy.act(&obs);
        let p = rec.probabilities(&img, 150, 150);
        let mut outs = m.handle(now, Event::Image { stamp: now });
        outs.extend(m.handle(now, Event::Decision { stamp: now, action }));
        outs.extend(m.handle(now, Event::Recognition { stamp: now, probabilities: p.map(f64::from) }));
        out.push(t.elapsed().as_secs_f64() * 1e3);
        for o in outs {
            if let Output::Target(p) = o {
                pose = p;
            }
        }
    }
    // The first few include libtorch's warm-up.
    Ok(out.split_off(5))
}
