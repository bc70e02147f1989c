//! `sononav acquire`: the operator's side of the autonomous scan. Sends `/scan/acquire_view`
//! goals (one view after another), follows their feedback, and reports per view the steps,
//! outcome, final position and orientation error against the phantom's ground truth, and the
//! SSIM of the final image to the reference image; writes `results.yaml` and a figure per view
//! (top-view trajectory with start, goal, RL stop and final pose; final image beside the
//! reference, like the paper's Fig. 10). `--from-bag` rebuilds the same table from a
//! recording of the scan alone (the coordinator's end statuses and the images).

use crate::plot::Canvas;
use anyhow::{Context, bail};
use futures::StreamExt;
use serde::{Deserialize, Serialize};
use sim_probe::node::from_msg;
use sim_probe::phantom::ViewsFile;
use sim_probe::{ImagingParams, Pose, Slicer, StdView};
use sononav_msgs::sensor_msgs::Image;
use sononav_msgs::sononav_msgs::{AcquireViewFeedback, AcquireViewGoal, AcquireViewResult, ScanStatus};
use sononav_runtime::action::{GoalClient, GoalId, GoalStatus};
use sononav_runtime::{RosArgs, RosNode, Subscription, qos};
use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::time::Duration;

#[derive(clap::Args)]
pub struct AcquireArgs {
    /// Views to acquire in turn.
    #[arg(default_values_t = ["psl".to_string(), "psap".to_string(), "tsp".to_string()])]
    views: Vec<String>,
    /// Step budget per view (0 = the coordinator's).
    #[arg(long, default_value_t = 0)]
    max_steps: u32,
    /// The phantom folder (`sononav phantom --out`): ground truth for errors, SSIM and figures.
    #[arg(long)]
    phantom: Option<PathBuf>,
    /// Where results.yaml and the figures go.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Give up on a view after this many seconds (the goal is canceled).
    #[arg(long, default_value_t = 600.0)]
    timeout: f64,
    /// Wait this long for the coordinator's action server.
    #[arg(long, default_value_t = 60.0)]
    wait: f64,
    /// Instead of acquiring: the table from a recorded bag of a scan.
    #[arg(long)]
    from_bag: Option<PathBuf>,
    /// With --from-bag: fail unless the bag's table equals this results.yaml.
    #[arg(long, requires = "from_bag")]
    expect: Option<PathBuf>,
    /// Before each goal, move the probe (through /probe/target_pose, as an operator would) to
    /// a random start at least MM and DEG from the view's true pose (needs --phantom); at the
    /// end, back to where it was.
    #[arg(long, value_name = "MM,DEG", requires = "phantom")]
    start_away: Option<String>,
    /// Acquire the views this many times over (each from a new start with --start-away) and
    /// report the share that reached each view (≤ 5 mm and ≤ 5°).
    #[arg(long, default_value_t = 1)]
    repeat: usize,
    /// Seed of the random starts.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

/// `30,30` → (0.030 m, 30° in radians): `--start-away` of `acquire` and `evaluate`.
pub fn parse_away(s: &str) -> anyhow::Result<(f64, f64)> {
    let (a, b) = s.split_once(',').with_context(|| format!("--start-away {s:?}: MM,DEG"))?;
    let (mm, deg): (f64, f64) = (a.trim().parse()?, b.trim().parse()?);
    if !(mm >= 0.0 && mm.is_finite() && (0.0..180.0).contains(&deg)) {
        bail!("--start-away {s:?}: MM ≥ 0 and 0 ≤ DEG < 180");
    }
    Ok((mm / 1000.0, deg.to_radians()))
}

/// One view's result, as printed and written.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Row {
    pub view: String,
    pub outcome: String,
    pub steps: u32,
    /// Final pose: position (m), quaternion x, y, z, w.
    pub final_position: [f64; 3],
    pub final_orientation: [f64; 4],
    /// Stamp of the final image (ns; 0 when none).
    pub image_stamp_ns: i64,
    pub position_error_mm: Option<f64>,
    pub orientation_error_deg: Option<f64>,
    pub ssim: Option<f64>,
    pub message: String,
    /// With --start-away: how far the start was from the view (mm, degrees).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start_error: Option<(f64, f64)>,
}

impl Row {
    /// ≤ 5 mm and ≤ 5° from the view's true pose (the paper's success).
    fn reached(&self) -> bool {
        self.position_error_mm.is_some_and(|d| d <= 5.0) && self.orientation_error_deg.is_some_and(|t| t <= 5.0)
    }
}

fn outcome_name(o: u8) -> &'static str {
    match o {
        AcquireViewResult::OUTCOME_SUCCEEDED => "succeeded",
        AcquireViewResult::OUTCOME_NO_CANDIDATE => "no candidate",
        AcquireViewResult::OUTCOME_ABORTED => "aborted",
        AcquireViewResult::OUTCOME_CANCELED => "canceled",
        _ => "unknown",
    }
}

/// The phantom's ground truth: views, and the volume to slice reference images from.
struct Truth {
    views: ViewsFile,
    slicer: Slicer,
    kin: sim_probe::ProbeKinematics,
}

impl Truth {
    fn load(dir: &Path) -> anyhow::Result<Truth> {
        let vf = dir.join("views.yaml");
        let text = std::fs::read_to_string(&vf).with_context(|| format!("reading {}", vf.display()))?;
        let views: ViewsFile = serde_yaml::from_str(&text).with_context(|| format!("parsing {}", vf.display()))?;
        let vol = sim_probe::io::read_volume(&dir.join(&views.volume))?;
        let skin = sim_probe::skin::extract(&vol, sim_probe::phantom::SKIN_THRESHOLD, 0.002)
            .with_context(|| format!("the skin of {}", views.volume))?;
        Ok(Truth { views, slicer: Slicer::new(&vol), kin: sim_probe::ProbeKinematics::new(skin) })
    }

    fn goal(&self, v: StdView) -> anyhow::Result<Pose> {
        let e = self.views.views.get(&v).with_context(|| format!("views.yaml has no {}", v.name()))?;
        Ok(e.to_pose()?)
    }

    fn reference(&self, v: StdView) -> anyhow::Result<Vec<u8>> {
        Ok(self.slicer.slice(&self.goal(v)?, &ImagingParams::default()))
    }

    /// Errors and SSIM of a final pose and image.
    fn score(&self, row: &mut Row, v: StdView, image: Option<&[u8]>) -> anyhow::Result<()> {
        let goal = self.goal(v)?;
        let [x, y, z, w] = row.final_orientation;
        let fin = Pose::from_position_quat(row.final_position, sim_probe::Quat { w, x, y, z })?;
        let (d, t) = fin.distance(&goal);
        row.position_error_mm = Some(d * 1000.0);
        row.orientation_error_deg = Some(t.to_degrees());
        if let Some(img) = image {
            let p = ImagingParams::default();
            row.ssim = Some(sim_probe::ssim::ssim(img, &self.reference(v)?, p.width, p.height));
        }
        Ok(())
    }
}

/// Same views, outcomes, steps, image stamps; poses, errors and SSIM within 1e-9.
fn compare(got: &[Row], want: &[Row]) -> anyhow::Result<()> {
    if got.len() != want.len() {
        bail!("{} rows, expected {}", got.len(), want.len());
    }
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-9;
    let close_opt = |a: Option<f64>, b: Option<f64>| match (a, b) {
        (Some(a), Some(b)) => close(a, b),
        (None, None) => true,
        _ => false,
    };
    for (g, w) in got.iter().zip(want) {
        let same = g.view == w.view
            && g.outcome == w.outcome
            && g.steps == w.steps
            && g.image_stamp_ns == w.image_stamp_ns
            && g.final_position.iter().zip(&w.final_position).all(|(a, b)| close(*a, *b))
            && g.final_orientation.iter().zip(&w.final_orientation).all(|(a, b)| close(*a, *b))
            && close_opt(g.position_error_mm, w.position_error_mm)
            && close_opt(g.orientation_error_deg, w.orientation_error_deg)
            && close_opt(g.ssim, w.ssim);
        if !same {
            bail!("row {} differs:\n  bag:     {g:?}\n  results: {w:?}", w.view);
        }
    }
    Ok(())
}

fn pose_entry(p: &Pose) -> ([f64; 3], [f64; 4]) {
    let q = p.quat();
    (p.translation, [q.x, q.y, q.z, q.w])
}

fn print_table(rows: &[Row]) {
    let f = |v: Option<f64>, d: usize| v.map_or("–".to_string(), |x| format!("{x:.d$}"));
    println!("| view | outcome | steps | position error (mm) | orientation error (°) | SSIM |");
    println!("|---|---|---|---|---|---|");
    for r in rows {
        println!(
            "| {} | {} | {} | {} | {} | {} |",
            r.view.to_uppercase(),
            r.outcome,
            r.steps,
            f(r.position_error_mm, 2),
            f(r.orientation_error_deg, 2),
            f(r.ssim, 3)
        );
    }
}

/// Per view: how many acquisitions reached it, and the mean SSIM of their final images.
fn print_summary(rows: &[Row], views: &[StdView]) {
    println!("\n| view | reached (≤ 5 mm and ≤ 5°) | SSIM of the final image | start (mm, °) |\n|---|---|---|---|");
    for v in views {
        let name = v.name().to_ascii_lowercase();
        let r: Vec<&Row> = rows.iter().filter(|r| r.view == name).collect();
        let n = r.len();
        let ok = r.iter().filter(|r| r.reached()).count();
        let ssim: Vec<f64> = r.iter().filter_map(|r| r.ssim).collect();
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
        let starts: Vec<(f64, f64)> = r.iter().filter_map(|r| r.start_error).collect();
        let start = if starts.is_empty() {
            "where the last goal ended".to_string()
        } else {
            let (d, t): (Vec<f64>, Vec<f64>) = starts.into_iter().unzip();
            format!("{:.0}, {:.0} on average", mean(&d), mean(&t))
        };
        println!(
            "| {} | {ok} of {n} ({:.0} %) | {:.3} | {start} |",
            v.name(),
            100.0 * ok as f64 / n.max(1) as f64,
            mean(&ssim)
        );
    }
}

/// Moves the probe to `start` through /probe/target_pose in moves of at most 25 mm / 10°
/// (well within impedance_command's guard), each held until /probe/pose is within 2 mm / 2°.
/// Where the arm cannot turn the short way round (a wrist joint at its limit: no IK
/// solution, the probe stays put), it turns the long way round.
async fn place(
    kin: &sim_probe::ProbeKinematics,
    target: &sononav_runtime::Publisher<sononav_msgs::geometry_msgs::PoseStamped>,
    poses: &sononav_runtime::Subscription<sononav_msgs::geometry_msgs::PoseStamped>,
    node: &RosNode,
    start: &Pose,
) -> anyhow::Result<()> {
    // The newest pose: the reader keeps older ones while no one reads.
    let current = || async {
        let mut m =
            tokio::time::timeout(Duration::from_secs(5), poses.recv()).await.context("no /probe/pose for 5 s")?;
        while let Some(newer) = poses.try_recv() {
            m = newer;
        }
        anyhow::Ok((from_msg(&m.pose)?, m.header.frame_id))
    };
    let yaw = |p: &Pose| {
        let a = p.rotation.col(1);
        (-a[0]).atan2(a[1])
    };
    let mut last_err = String::new();
    for long_way in [false, true] {
        // Targets in the frame the robot reports its pose in.
        let (from, frame) = current().await?;
        let mut dyaw =
            (yaw(start) - yaw(&from) + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
        if long_way {
            dyaw -= dyaw.signum() * std::f64::consts::TAU;
        }
        let (p0, p1) = (from.translation, start.translation);
        let d = ((p1[0] - p0[0]).powi(2) + (p1[1] - p0[1]).powi(2)).sqrt();
        let n = ((d / 0.025).max(dyaw.abs() / 10f64.to_radians())).ceil().max(1.0) as usize;
        let mut stuck = false;
        for k in 1..=n {
            let s = k as f64 / n as f64;
            let way = if k == n {
                *start
            } else {
                kin.upright(p0[0] + s * (p1[0] - p0[0]), p0[1] + s * (p1[1] - p0[1]), yaw(&from) + s * dyaw)
            };
            let msg = sononav_msgs::geometry_msgs::PoseStamped {
                header: sononav_msgs::std_msgs::Header::new(node.now(), frame.clone()),
                pose: sim_probe::node::to_msg(&way),
            };
            let deadline = tokio::time::Instant::now() + Duration::from_secs(6);
            loop {
                target.publish(msg.clone()).map_err(|e| anyhow::anyhow!("/probe/target_pose: {e:?}"))?;
                tokio::time::sleep(Duration::from_millis(200)).await;
                let (d, t) = current().await?.0.distance(&way);
                if d <= 0.002 && t <= 2f64.to_radians() {
                    break;
                }
                if tokio::time::Instant::now() > deadline {
                    last_err = format!("{:.1} mm, {:.1}° from a waypoint after 6 s", d * 1000.0, t.to_degrees());
                    stuck = true;
                    break;
                }
            }
            if stuck {
                break;
            }
        }
        if !stuck {
            return Ok(());
        }
        eprintln!("[acquire] the probe is stuck ({last_err}); turning the other way round");
    }
    bail!("the probe did not reach its start either way round ({last_err}; see impedance_command's log)")
}

/// What one goal went through, for the figure.
struct Track {
    start: Option<Pose>,
    trajectory: Vec<Pose>,
    rl_stop: Option<Pose>,
    final_image: Option<Vec<u8>>,
}

pub fn run(a: AcquireArgs) -> anyhow::Result<()> {
    let truth = a.phantom.as_deref().map(Truth::load).transpose().context("--phantom")?;
    let views: Vec<StdView> = a.views.iter().map(|v| v.parse()).collect::<Result<_, _>>()?;
    if let Some(bag) = &a.from_bag {
        let rows = rows_from_bag(bag, truth.as_ref())?;
        print_table(&rows);
        if let Some(e) = &a.expect {
            let text = std::fs::read_to_string(e).with_context(|| format!("reading {}", e.display()))?;
            let want: Vec<Row> = serde_yaml::from_str(&text).with_context(|| format!("parsing {}", e.display()))?;
            compare(&rows, &want).with_context(|| format!("{} against {}", bag.display(), e.display()))?;
            println!("the bag's table matches {}", e.display());
        }
        return Ok(());
    }
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    let (rows, tracks) = rt.block_on(acquire_all(&a, &views, truth.as_ref()))?;
    print_table(&rows);
    if truth.is_some() {
        print_summary(&rows, &views);
    }
    if let Some(out) = &a.out {
        std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
        std::fs::write(out.join("results.yaml"), serde_yaml::to_string(&rows)?)?;
        if let Some(t) = &truth {
            // The first round's figures (a repeat's rounds look alike).
            for (row, (v, track)) in rows.iter().zip(views.iter().zip(&tracks)) {
                let path = out.join(format!("{}.png", v.name().to_ascii_lowercase()));
                figure(&path, t, *v, row, track)?;
            }
        }
        println!("wrote {}/results.yaml and a figure per view", out.display());
    }
    if rows.iter().any(|r| r.outcome == "aborted" || r.outcome == "canceled") {
        bail!("not every view was acquired (see the table)");
    }
    Ok(())
}

async fn acquire_all(
    a: &AcquireArgs,
    views: &[StdView],
    truth: Option<&Truth>,
) -> anyhow::Result<(Vec<Row>, Vec<Track>)> {
    let (mut node, ()) = RosNode::start("sononav_acquire", RosArgs::from_env()?, &())?;
    let client = node.action_client::<AcquireViewGoal, AcquireViewResult, AcquireViewFeedback>(
        "/scan/acquire_view",
        "sononav_msgs/action/AcquireView",
    )?;
    let images = node.subscription::<Image>("/us/image", qos::sensor_data())?;
    let statuses = node.subscription::<ScanStatus>("/scan/status", qos::reliable())?;
    let server_wait = a.wait.min(15.0);
    let found = tokio::time::timeout(Duration::from_secs_f64(server_wait), client.wait_for_server(&mut node)).await;
    if found.is_err() {
        // A match that discovery reported before the wait began can be missed; the goal
        // requests below are retried, so carry on and let them find the server.
        eprintln!("[acquire] the action server was not reported within {server_wait} s; trying the goal anyway");
    }
    // The robot side must be up too: a goal without a fresh pose and image is refused.
    let poses = node.subscription::<sononav_msgs::geometry_msgs::PoseStamped>("/probe/pose", qos::reliable())?;
    let up = tokio::time::timeout(Duration::from_secs_f64(a.wait), async {
        poses.recv().await;
        images.recv().await;
    })
    .await;
    if up.is_err() {
        bail!("no /probe/pose and /us/image within {} s (is the robot side running?)", a.wait);
    }
    let target = node.publisher::<sononav_msgs::geometry_msgs::PoseStamped>("/probe/target_pose", qos::reliable())?;
    let away = a.start_away.as_deref().map(parse_away).transpose()?;
    // Where the probe was before the first placement: it goes back there at the end.
    let home = match away {
        Some(_) => Some(from_msg(&poses.recv().await.pose)?),
        None => None,
    };
    let mut rng = sim_probe::noise::Rng::new(a.seed ^ 0x57a7);
    // Give discovery of the feedback topic a moment too.
    tokio::time::sleep(Duration::from_millis(1000)).await;
    let mut ring: Ring = VecDeque::new();
    let mut last_pose: Option<Pose> = None;
    let mut rows = vec![];
    let mut tracks = vec![];
    let mut shutdown = sononav_runtime::Shutdown::new()?;
    let rounds = views.iter().cycle().take(views.len() * a.repeat.max(1));
    for (k, &view) in rounds.enumerate() {
        let name = view.name().to_ascii_lowercase();
        let mut start_error = None;
        if let (Some((mm, rad)), Some(t)) = (away, truth) {
            let goal_pose = t.goal(view)?;
            let start =
                t.kin.random_upright_away(t.kin.skin.bounds(), &goal_pose, mm, rad, &mut rng).with_context(|| {
                    format!("no start {} mm / {}° from {name} on this patient", mm * 1000.0, rad.to_degrees())
                })?;
            place(&t.kin, &target, &poses, &node, &start)
                .await
                .with_context(|| format!("placing the probe for {name}"))?;
            let (d, th) = start.distance(&goal_pose);
            start_error = Some((d * 1000.0, th.to_degrees()));
            last_pose = Some(start);
            eprintln!(
                "[acquire] {name} (round {}): start {:.0} mm / {:.0}° from the view",
                k / views.len() + 1,
                d * 1000.0,
                th.to_degrees()
            );
        }
        let goal = AcquireViewGoal { view: view as u8, max_steps: a.max_steps };
        let id = send_goal(&client, goal, &name, a.wait).await?;
        eprintln!("[acquire] {name}: goal accepted");
        let mut track = Track { start: last_pose, trajectory: vec![], rl_stop: None, final_image: None };
        let watch = Watch { images: &images, statuses: &statuses, timeout_s: a.timeout };
        let (status, res, canceled) = follow(&client, id, &name, &watch, &mut ring, &mut track, &mut shutdown).await?;
        let stamp = res.image_stamp.to_nanos();
        // The result and the image it names travel on different topics: the image can arrive
        // just after the result, so wait briefly for it before scoring without an SSIM.
        let _ = tokio::time::timeout(Duration::from_secs(2), async {
            while stamp != 0 && !ring.iter().any(|(s, _)| *s == stamp) {
                keep(&mut ring, images.recv().await);
            }
        })
        .await;
        track.final_image = ring.iter().rev().find(|(s, _)| *s == stamp).map(|(_, d)| d.clone());
        let fin = from_msg(&res.final_pose.pose).ok();
        last_pose = fin.or(last_pose);
        let (final_position, final_orientation) = fin.map(|p| pose_entry(&p)).unwrap_or_default();
        let mut row = Row {
            view: name.clone(),
            outcome: outcome_name(res.outcome).into(),
            steps: res.steps,
            final_position,
            final_orientation,
            image_stamp_ns: stamp,
            position_error_mm: None,
            orientation_error_deg: None,
            ssim: None,
            message: res.message.clone(),
            start_error,
        };
        if let Some(t) = truth
            && fin.is_some()
        {
            t.score(&mut row, view, track.final_image.as_deref())?;
        }
        eprintln!("[acquire] {name}: {} ({status:?}) after {} steps: {}", row.outcome, row.steps, res.message);
        rows.push(row);
        tracks.push(track);
        if canceled {
            break;
        }
    }
    if let (Some(home), Some(t)) = (home, truth) {
        eprintln!("[acquire] moving the probe back to where it was");
        place(&t.kin, &target, &poses, &node, &home).await.context("moving the probe back")?;
    }
    Ok((rows, tracks))
}

type Client = GoalClient<AcquireViewGoal, AcquireViewResult, AcquireViewFeedback>;

/// Sends the goal until the coordinator accepts it: a goal refused (inputs not fresh yet, or
/// the coordinator still holding) or lost (sent before the server was matched) is sent again.
async fn send_goal(client: &Client, goal: AcquireViewGoal, name: &str, wait_s: f64) -> anyhow::Result<GoalId> {
    let mut tries = 0;
    loop {
        let sent = tokio::time::timeout(Duration::from_secs(5), client.send_goal(goal.clone())).await;
        tries += 1;
        match sent {
            Ok(Ok((id, true))) => return Ok(id),
            Ok(Ok(_)) => eprintln!("[acquire] {name}: goal rejected, retrying in 2 s"),
            Ok(Err(e)) => eprintln!("[acquire] {name}: {e}, retrying"),
            Err(_) => eprintln!("[acquire] {name}: no answer to the goal within 5 s, retrying"),
        }
        if tries as f64 * 7.0 > wait_s.max(35.0) {
            bail!("the {name} goal was not accepted after {tries} tries (is the coordinator running? see its log)");
        }
        tokio::time::sleep(Duration::from_secs(2)).await;
    }
}

/// The last 120 images with their stamps (the result names its final image by stamp).
type Ring = VecDeque<(i64, Vec<u8>)>;

fn keep(ring: &mut Ring, img: Image) {
    if ring.len() == 120 {
        ring.pop_front();
    }
    ring.push_back((img.header.stamp.to_nanos(), img.data));
}

/// What a goal is followed on.
struct Watch<'a> {
    images: &'a Subscription<Image>,
    statuses: &'a Subscription<ScanStatus>,
    timeout_s: f64,
}

/// Follows a goal to its result: the trajectory from its feedback, the RL agent's own stop
/// from `/scan/status`, the images; a goal past its timeout, or interrupted, is canceled (and
/// its result still awaited). Returns the end status, the result and whether it was canceled.
async fn follow(
    client: &Client,
    id: GoalId,
    name: &str,
    w: &Watch<'_>,
    ring: &mut Ring,
    track: &mut Track,
    shutdown: &mut sononav_runtime::Shutdown,
) -> anyhow::Result<(GoalStatus, AcquireViewResult, bool)> {
    let mut feedback = Box::pin(client.feedback(id));
    let result = client.result(id);
    tokio::pin!(result);
    let deadline = tokio::time::sleep(Duration::from_secs_f64(w.timeout_s));
    tokio::pin!(deadline);
    let mut canceled = false;
    loop {
        tokio::select! {
            r = &mut result => {
                let (status, res) = r.with_context(|| format!("the result of the {name} goal"))?;
                return Ok((status, res, canceled));
            }
            Some(fb) = feedback.next() => {
                if let Ok(p) = from_msg(&fb.pose.pose) {
                    if track.start.is_none() {
                        track.start = Some(p);
                    }
                    track.trajectory.push(p);
                    eprintln!("[acquire] {name}: step {} candidates {}", fb.step, fb.candidates.len());
                }
            }
            img = w.images.recv() => keep(ring, img),
            s = w.statuses.recv() => {
                let first_stop = matches!(s.state, ScanStatus::STATE_REPOSITIONING | ScanStatus::STATE_GOING_TO_CANDIDATE);
                if s.view == name && first_stop && track.rl_stop.is_none() && let Ok(p) = from_msg(&s.probe_pose) {
                    track.rl_stop = Some(p);
                }
            }
            _ = &mut deadline, if !canceled => {
                eprintln!("[acquire] {name}: no result within {} s, canceling", w.timeout_s);
                let _ = client.cancel(id).await;
                canceled = true;
            }
            _ = shutdown.recv(), if !canceled => {
                eprintln!("[acquire] interrupted, canceling the {name} goal");
                let _ = client.cancel(id).await;
                canceled = true;
            }
        }
    }
}

/// The table of a recorded scan: each coordinator end status (succeeded / failed) gives the
/// view, steps and final pose; its stamp names the final image, looked up among the images.
fn rows_from_bag(bag: &Path, truth: Option<&Truth>) -> anyhow::Result<Vec<Row>> {
    let read = sononav_bag::read(bag)?;
    if let Some(d) = &read.damage {
        eprintln!("warning: {} is damaged after its intact messages: {d}", bag.display());
    }
    let mut rows = vec![];
    for m in read.messages.iter().filter(|m| m.topic == "/scan/status") {
        let s: ScanStatus = m.decode()?;
        let end = matches!(s.state, ScanStatus::STATE_SUCCEEDED | ScanStatus::STATE_FAILED);
        if !end || !s.detail.starts_with("coordinator: ") {
            continue;
        }
        let view: StdView = s.view.parse()?;
        let pose = from_msg(&s.probe_pose)?;
        let (final_position, final_orientation) = pose_entry(&pose);
        let stamp = s.header.stamp.to_nanos();
        let image = read.messages.iter().filter(|m| m.topic == "/us/image").find_map(|m| {
            let img: Image = m.decode().ok()?;
            (img.header.stamp.to_nanos() == stamp).then_some(img.data)
        });
        let message = s.detail.trim_start_matches("coordinator: ").to_string();
        let outcome = if s.state == ScanStatus::STATE_SUCCEEDED {
            "succeeded"
        } else if message.starts_with("no ") {
            "no candidate"
        } else {
            "aborted"
        };
        let mut row = Row {
            view: s.view.clone(),
            outcome: outcome.into(),
            steps: s.step,
            final_position,
            final_orientation,
            image_stamp_ns: if image.is_some() { stamp } else { 0 },
            position_error_mm: None,
            orientation_error_deg: None,
            ssim: None,
            message,
            start_error: None,
        };
        if let Some(t) = truth {
            t.score(&mut row, view, image.as_deref())?;
        }
        rows.push(row);
    }
    if rows.is_empty() {
        bail!("{} holds no coordinator end status on /scan/status", bag.display());
    }
    Ok(rows)
}

// ---- the figure: top view (x, y) of the trajectory | final image | reference image ----

const PANEL: usize = 300;

const START: [u8; 3] = [0, 160, 0];
const GOAL: [u8; 3] = [220, 0, 0];
const RL_STOP: [u8; 3] = [230, 140, 0];
const FINAL: [u8; 3] = [0, 90, 230];

/// Writes the Fig. 10-like figure: trajectory (grey path; start green, goal red, RL stop
/// orange, final blue, each probe's array direction as a tick) | final image | reference.
fn figure(path: &Path, t: &Truth, v: StdView, row: &Row, track: &Track) -> anyhow::Result<()> {
    let mut c = Canvas::new(3 * PANEL, PANEL);
    let [x, y, z, w] = row.final_orientation;
    let fin = Pose::from_position_quat(row.final_position, sim_probe::Quat { w, x, y, z }).ok();
    let goal = t.goal(v)?;
    let mut pts: Vec<Pose> = track.start.iter().copied().collect();
    pts.extend(track.trajectory.iter().copied());
    // The scan's neighbourhood: its poses and the goal, 10 mm around, at least 40 mm wide,
    // inside the patient.
    let all: Vec<&Pose> = pts.iter().chain([&goal]).chain(fin.iter()).collect();
    let lo = |a: usize| all.iter().map(|p| p.translation[a]).fold(f64::MAX, f64::min);
    let hi = |a: usize| all.iter().map(|p| p.translation[a]).fold(f64::MIN, f64::max);
    let span = (hi(0) - lo(0)).max(hi(1) - lo(1)).max(0.02) + 0.02;
    let centre = [(lo(0) + hi(0)) / 2.0, (lo(1) + hi(1)) / 2.0];
    let (x0, y0) = (centre[0] - span / 2.0, centre[1] - span / 2.0);
    let s = (PANEL as f64 - 20.0) / span;
    // Image y grows down; world y up.
    let px = |p: &Pose| (10.0 + (p.translation[0] - x0) * s, PANEL as f64 - 10.0 - (p.translation[1] - y0) * s);
    // A 5 mm grid.
    let n = (span / 0.005).floor() as usize;
    for k in 0..=n {
        let f = 10.0 + k as f64 * 0.005 * s;
        c.line((f, 10.0), (f, PANEL as f64 - 10.0), [235; 3]);
        c.line((10.0, f), (PANEL as f64 - 10.0, f), [235; 3]);
    }
    for w in pts.windows(2) {
        c.line(px(&w[0]), px(&w[1]), [90; 3]);
    }
    let marks = [(track.start, START), (Some(goal), GOAL), (track.rl_stop, RL_STOP), (fin, FINAL)];
    for (p, col) in marks {
        if let Some(p) = p {
            let a = px(&p);
            c.dot(a, 5, col);
            // The probe array (+y of the probe) as a 12 px tick.
            let d = p.rotation.apply([0.0, 1.0, 0.0]);
            let n = (d[0] * d[0] + d[1] * d[1]).sqrt().max(1e-9);
            c.line(a, (a.0 + 12.0 * d[0] / n, a.1 - 12.0 * d[1] / n), col);
        }
    }
    let params = ImagingParams::default();
    let blank = vec![0u8; params.width * params.height];
    c.gray(PANEL, PANEL, track.final_image.as_deref().unwrap_or(&blank), params.width, params.height);
    c.gray(2 * PANEL, PANEL, &t.reference(v)?, params.width, params.height);
    for y in 0..PANEL {
        c.set(PANEL as i64, y as i64, [255; 3]);
        c.set(2 * PANEL as i64, y as i64, [255; 3]);
    }
    c.write_png(path)
}

#[cfg(test)]
mod tests {
    #[test]
    fn start_away_parses_and_refuses_nonsense() {
        let (m, r) = super::parse_away("30, 30").unwrap();
        assert!((m - 0.03).abs() < 1e-12 && (r - 30f64.to_radians()).abs() < 1e-12);
        assert_eq!(super::parse_away("0,0").unwrap(), (0.0, 0.0));
        for bad in ["30", "30,", "a,b", "-1,30", "30,180", "30,-1", "nan,30", "inf,30"] {
            assert!(super::parse_away(bad).is_err(), "{bad}");
        }
    }
}
