//! The nodes against DDS implementations that are not ours, each in its own process over
//! loopback, speaking ROS 2's wire names and QoS: a C++ Fast DDS 2.9 peer (Debian's
//! libfastrtps, types from fastddsgen; `tests/peers/fastdds`) and a Python Cyclone DDS peer
//! (`cyclonedds` from PyPI; `tests/peers/cyclonedds`).
//!
//! Each peer
//! 1. takes sim_probe's `/us/image_raw` and `/probe/pose` and checks every field and the rate,
//!    sends a `/probe/target_pose` that sim_probe must reach, and sees sim_probe's writers go
//!    within 5 s of its stop; the Fast DDS peer also reads sim_probe's parameters through its
//!    `rcl_interfaces/srv/GetParameters` service, as `ros2 param get` on rmw_fastrtps does;
//! 2. publishes `/us/image_raw` at 30 Hz at 150 × 150 (22.5 kB) and at a scanner's 820 × 616
//!    (505 kB): a sononav subscriber checks every pixel and times each frame against a second
//!    peer of the same middleware taking the same frames; at full size `us_image` relays the
//!    frames and `confidence_map` maps them.
//!
//! The latency table is printed (`cargo test -p sononav-integration-tests --test dds_peers --
//! --nocapture`) and recorded in BENCHMARKS.md. A peer that cannot be built or loaded is
//! SKIPPED, and fails the test when `CI` is set (launch_scripts/setup.sh installs both).

use serde_json::Value;
use sim_probe::StdView;
use sim_probe::node::to_msg;
use sim_probe::phantom::{Phantom, PhantomSize, PhantomSpec};
use sononav_integration_tests::{Reap, fastdds_peer, loopback_env, skip_unless_ci, verify_image, workspace_bin};
use sononav_msgs::sensor_msgs::Image;
use sononav_runtime::{DiscoveryConfig, RosArgs, RosNode, qos};
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

const FASTDDS_DOMAIN: u16 = 77;
const CYCLONE_DOMAIN: u16 = 78;
/// Large fragmented frames need more than the kernel's default 208 kB receive buffer
/// (README, "Large images over DDS").
const PEER_SOCKET_BUFFER: &str = "4194304";

#[derive(Clone, Copy, Debug)]
enum Kind {
    FastDds,
    Cyclone,
}

impl Kind {
    fn name(self) -> &'static str {
        match self {
            Kind::FastDds => "Fast DDS 2.9",
            Kind::Cyclone => "Cyclone DDS (Python)",
        }
    }
}

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

/// The peer's command line, or why it cannot run here.
fn peer_program(kind: Kind) -> Result<Vec<String>, String> {
    match kind {
        Kind::FastDds => {
            let out = Path::new(env!("CARGO_TARGET_TMPDIR")).join("fastdds_peer");
            Ok(vec![fastdds_peer(&out)?.display().to_string()])
        }
        Kind::Cyclone => {
            let py = root().join(".venv/bin/python");
            let ok = Command::new(&py)
                .args(["-c", "import cyclonedds.domain, numpy"])
                .stderr(Stdio::null())
                .status()
                .map(|s| s.success())
                .unwrap_or(false);
            if !ok {
                return Err(format!("{} cannot import cyclonedds (pip install cyclonedds)", py.display()));
            }
            Ok(vec![py.display().to_string(), root().join("tests/peers/cyclonedds/peer.py").display().to_string()])
        }
    }
}

/// A running peer and the JSON lines it prints.
struct Peer {
    _proc: Reap,
    events: mpsc::Receiver<Value>,
}

impl Peer {
    fn spawn(program: &[String], domain: u16, args: &[String], socket_buffer: bool) -> Peer {
        let mut cmd = Command::new(&program[0]);
        cmd.args(&program[1..]).arg(domain.to_string()).args(args).envs(loopback_env(domain));
        if socket_buffer {
            cmd.env("PEER_SOCKET_BUFFER", PEER_SOCKET_BUFFER);
        }
        let mut child = cmd.stdout(Stdio::piped()).stderr(Stdio::inherit()).spawn().expect("peer starts");
        let stdout = child.stdout.take().unwrap();
        let (tx, events) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                match serde_json::from_str::<Value>(&line) {
                    Ok(v) => {
                        if tx.send(v).is_err() {
                            break;
                        }
                    }
                    Err(_) => eprintln!("peer: {line}"),
                }
            }
        });
        Peer { _proc: Reap(child), events }
    }

    /// Every event up to and including the first `event == name`.
    fn until(&self, name: &str, timeout: Duration) -> Vec<Value> {
        let deadline = Instant::now() + timeout;
        let mut seen = Vec::new();
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.events.recv_timeout(left) {
                Ok(v) => {
                    assert_ne!(v["event"], "error", "the peer failed: {v}");
                    let done = v["event"] == name;
                    seen.push(v);
                    if done {
                        return seen;
                    }
                }
                Err(_) => panic!("no {name:?} from the peer within {timeout:?}; saw {seen:?}"),
            }
        }
    }
}

fn now_ns() -> i64 {
    SystemTime::now().duration_since(UNIX_EPOCH).unwrap().as_nanos() as i64
}

/// How long ago the image was stamped (ms): its one-way latency, on one machine's clock.
fn age_ms(m: &Image) -> f64 {
    (now_ns() - m.header.stamp.to_nanos()) as f64 / 1e6
}

fn node(name: &str, domain: u16, args: &[&str]) -> Reap {
    Reap(
        Command::new(workspace_bin(name))
            .envs(loopback_env(domain))
            .arg("--ros-args")
            .args(args.iter().flat_map(|a| ["-p", a]))
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    )
}

fn stop(node: &mut Reap) {
    Command::new("kill").args(["-TERM", &node.0.id().to_string()]).status().unwrap();
    assert!(node.0.wait().unwrap().success(), "the node exits cleanly on SIGTERM");
}

fn percentile(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((p * (v.len() - 1) as f64).round() as usize).min(v.len() - 1)]
}

/// One row of the latency table.
struct Row {
    from: String,
    to: String,
    size: (u32, u32),
    got: usize,
    sent: usize,
    p50: f64,
    p99: f64,
}

fn row_of_peer(from: &str, to: &str, size: (u32, u32), sent: usize, summary: &Value) -> Row {
    let lat = &summary["latency_ms"];
    Row {
        from: from.into(),
        to: to.into(),
        size,
        got: summary["images"].as_u64().unwrap() as usize,
        sent,
        p50: lat["p50"].as_f64().unwrap_or(f64::NAN),
        p99: lat["p99"].as_f64().unwrap_or(f64::NAN),
    }
}

/// Part 1: sim_probe → peer, the peer's target → sim_probe, and sim_probe's stop seen.
fn sim_probe_to_peer(kind: Kind, program: &[String], domain: u16, rows: &mut Vec<Row>) {
    let ph = Phantom::generate(&PhantomSpec { size: PhantomSize::Small, subject: 2, ..Default::default() }).unwrap();
    let dir = std::env::temp_dir().join(format!("dds_peers_{domain}_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let vol = dir.join("patient.nrrd");
    sim_probe::io::write_volume(&vol, &ph.volume, true).unwrap();
    let mut sim = node("sim_probe", domain, &[&format!("volume:={}", vol.display()), "rate_hz:=30.0"]);

    let p = to_msg(&ph.view(StdView::Tsp));
    let target =
        [p.position.x, p.position.y, p.position.z, p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w];
    let mut args = vec!["watch".to_string(), "4".into()];
    args.extend(target.iter().map(|v| format!("{v:.17}")));
    let peer = Peer::spawn(program, domain, &args, true);
    let summary = peer.until("summary", Duration::from_secs(60)).pop().unwrap();
    eprintln!("{}: sim_probe → peer: {summary}", kind.name());
    // The peer waits up to 30 s for both streams before its window opens.
    let flowing = summary["flowing_after_s"].as_f64().unwrap();
    assert!(flowing < 30.0, "{}: images and poses did not both arrive within 30 s: {summary}", kind.name());
    assert_eq!(summary["image_error_count"], 0, "{}: image fields: {summary}", kind.name());
    assert_eq!(summary["pose_error_count"], 0, "{}: pose fields: {summary}", kind.name());
    let rate = summary["rate_hz"].as_f64().unwrap();
    assert!((27.0..=33.0).contains(&rate), "{}: image rate {rate} Hz, want 30", kind.name());
    assert!(summary["images"].as_u64().unwrap() >= 60, "{}: too few images: {summary}", kind.name());
    assert_eq!(summary["target_sent"], true, "{}", kind.name());
    assert_eq!(summary["reached_target"], true, "{}: sim_probe did not follow the peer's target", kind.name());
    rows.push(row_of_peer("sim_probe (RustDDS)", kind.name(), (150, 150), 0, &summary));
    if let Kind::FastDds = kind {
        read_parameters(program, domain, &vol);
    }

    // A stopped node must leave the peer's graph within seconds, not after its 50 s lease.
    let stopped = now_ns();
    stop(&mut sim);
    let events = peer.until("done", Duration::from_secs(70));
    for topic in ["/us/image_raw", "/probe/pose"] {
        let gone = events
            .iter()
            .find(|e| e["event"] == "unmatched" && e["topic"] == topic)
            .and_then(|e| e["t_ns"].as_i64())
            .unwrap_or_else(|| panic!("{}: {topic}'s writer never went: {events:?}", kind.name()));
        let after = (gone - stopped) as f64 / 1e9;
        eprintln!("{}: {topic}'s writer gone {after:.2} s after the stop", kind.name());
        assert!(after < 5.0, "{}: {topic}'s writer went {after:.1} s after the stop (lease, not dispose)", kind.name());
    }
    if let Kind::FastDds = kind {
        let removed = events.iter().find(|e| e["event"] == "participant" && e["status"] != "discovered");
        let status = removed.map(|e| e["status"].as_str().unwrap_or("?")).unwrap_or("none");
        assert_eq!(status, "removed", "Fast DDS takes the participant's dispose: {events:?}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// `ros2 param get` as rmw_fastrtps does it: sim_probe's GetParameters service answers the
/// Fast DDS client's request, named by the client's reply reader.
fn read_parameters(program: &[String], domain: u16, volume: &Path) {
    let args = ["params", "/sim_probe", "rate_hz", "volume", "no_such_parameter"].map(String::from);
    let peer = Peer::spawn(program, domain, &args, false);
    let got = peer.until("params", Duration::from_secs(40)).pop().unwrap();
    assert_eq!(got["answered"], true, "GetParameters unanswered: {got}");
    let v = got["values"].as_array().unwrap();
    assert_eq!(v.len(), 3, "{got}");
    // rcl_interfaces/msg/ParameterType: 3 double, 4 string, 0 not set.
    assert_eq!((v[0]["type"].as_u64(), v[0]["double"].as_f64()), (Some(3), Some(30.0)), "{got}");
    assert_eq!((v[1]["type"].as_u64(), v[1]["string"].as_str()), (Some(4), volume.to_str()), "{got}");
    assert_eq!(v[2]["type"].as_u64(), Some(0), "{got}");
}

/// Part 2: the peer publishes images of `size`; sononav and a second peer take them.
async fn peer_to_nodes(kind: Kind, program: &[String], domain: u16, size: (u32, u32), rows: &mut Vec<Row>) {
    const FRAMES: usize = 90;
    let full = size.0 > 150;
    let disc = DiscoveryConfig { domain_id: domain, localhost_only: true };
    let (mut me, _) = RosNode::start_in(&disc, "peer_check", RosArgs::default(), &()).unwrap();
    let raw = me.subscription::<Image>("/us/image_raw", qos::sensor_data()).unwrap();
    let image = me.subscription::<Image>("/us/image", qos::sensor_data()).unwrap();
    let conf = me.subscription::<Image>("/us/confidence", qos::sensor_data()).unwrap();
    let mut relay = full.then(|| {
        node("us_image", domain, &["source:=relay", "relay_topic:=/us/image_raw", "relay_spacing_mm:=[0.1, 0.1]"])
    });
    let mut mapper = full.then(|| node("confidence_map", domain, &[]));
    let listener = Peer::spawn(program, domain, &["listen".into(), "/us/image_raw".into(), "9".into()], true);
    listener.until("ready", Duration::from_secs(30));
    let readers = if full { 3 } else { 2 };
    let (w, h) = size;
    let args = ["talk", "/us/image_raw", &w.to_string(), &h.to_string(), "30", "3", &readers.to_string()];
    let talker = Peer::spawn(program, domain, &args.map(String::from), false);

    let (mut lat, mut errors, mut relayed, mut mapped) = (Vec::new(), Vec::new(), 0usize, 0usize);
    let end = tokio::time::Instant::now() + Duration::from_secs(40);
    let sent = loop {
        tokio::select! {
            m = raw.recv() => {
                lat.push(age_ms(&m));
                if (m.width, m.height) != size {
                    errors.push(format!("size {}x{}", m.width, m.height));
                } else if let Err(e) = verify_image(&m) {
                    errors.push(e);
                }
            }
            m = image.recv() => { assert_eq!((m.width, m.height, m.encoding.as_str()), (150, 150, "mono8")); relayed += 1; }
            m = conf.recv() => { assert_eq!((m.width, m.height, m.encoding.as_str()), (150, 150, "32FC1")); mapped += 1; }
            _ = tokio::time::sleep(Duration::from_millis(50)) => {
                // The talker reports participants it discovers, then what it sent.
                if let Some(v) = talker.events.try_iter().find(|v| v["event"] != "participant") {
                    assert_eq!(v["event"], "sent", "{v}");
                    break v["frames"].as_u64().unwrap() as usize;
                }
                assert!(tokio::time::Instant::now() < end, "{}: the talker did not finish", kind.name());
            }
        }
    };
    // Frames still in flight when the talker reported.
    let drain = tokio::time::Instant::now() + Duration::from_millis(500);
    while let Ok(m) = tokio::time::timeout_at(drain, raw.recv()).await {
        lat.push(age_ms(&m));
        if verify_image(&m).is_err() {
            errors.push("late frame".into());
        }
    }
    assert_eq!(sent, FRAMES);
    let peer_summary = listener.until("summary", Duration::from_secs(30)).pop().unwrap();
    let who = format!("{} {w}x{h}", kind.name());
    assert!(errors.is_empty(), "{who}: frames differ from what was sent: {errors:?}");
    assert!(lat.len() * 10 >= FRAMES * 9, "{who}: sononav took {} of {FRAMES}", lat.len());
    assert_eq!(peer_summary["image_error_count"], 0, "{who}: {peer_summary}");
    assert!(peer_summary["images"].as_u64().unwrap() as usize * 10 >= FRAMES * 9, "{who}: peer: {peer_summary}");
    let p50 = percentile(&mut lat, 0.5);
    let p99 = percentile(&mut lat, 0.99);
    rows.push(Row { from: kind.name().into(), to: "sononav (RustDDS)".into(), size, got: lat.len(), sent, p50, p99 });
    rows.push(row_of_peer(kind.name(), kind.name(), size, sent, &peer_summary));
    if let (Some(r), Some(c)) = (relay.as_mut(), mapper.as_mut()) {
        eprintln!("{who}: us_image relayed {relayed}, confidence_map mapped {mapped} of {sent}");
        assert!(relayed * 10 >= sent * 8, "{who}: us_image relayed {relayed} of {sent}");
        assert!(mapped * 2 >= sent, "{who}: confidence_map mapped {mapped} of {sent}");
        stop(r);
        stop(c);
    }
}

fn table(rows: &[Row]) -> String {
    let mut s = String::from("| from | to | image | frames | p50 ms | p99 ms |\n|---|---|---|---|---|---|\n");
    for r in rows {
        let kb = (r.size.0 * r.size.1) as f64 / 1000.0;
        let frames = if r.sent > 0 { format!("{} / {}", r.got, r.sent) } else { format!("{}", r.got) };
        s += &format!(
            "| {} | {} | {}×{} ({kb:.1} kB) | {frames} | {:.2} | {:.2} |\n",
            r.from, r.to, r.size.0, r.size.1, r.p50, r.p99
        );
    }
    s
}

async fn exchange(kind: Kind, domain: u16) {
    let program = match peer_program(kind) {
        Ok(p) => p,
        Err(why) => {
            skip_unless_ci(&format!("the {} peer", kind.name()), &why);
            return;
        }
    };
    let mut rows = Vec::new();
    sim_probe_to_peer(kind, &program, domain, &mut rows);
    peer_to_nodes(kind, &program, domain, (150, 150), &mut rows).await;
    peer_to_nodes(kind, &program, domain, (820, 616), &mut rows).await;
    println!("\n{} over loopback, one-way latency stamp → arrival:\n{}", kind.name(), table(&rows));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn fastdds_peer_exchanges_images_and_poses_with_the_nodes() {
    exchange(Kind::FastDds, FASTDDS_DOMAIN).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn cyclonedds_peer_exchanges_images_and_poses_with_the_nodes() {
    exchange(Kind::Cyclone, CYCLONE_DOMAIN).await;
}
