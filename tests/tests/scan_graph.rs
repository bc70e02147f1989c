//! The whole scan graph over loopback DDS on a small phantom: sim_probe (robot mode),
//! impedance_command, us_image (relay), confidence_map, rl_policy, view_recognizer and the
//! coordinator, each its own process.
//!
//! 1. `sononav acquire psl` completes an acquisition through `/scan/acquire_view` and writes
//!    its table and figure;
//!    Every topic and plotted path of the shipped Foxglove layout is advertised by this graph
//!    (the demo's nodes) with the type its panel draws; meanwhile `sononav foxglove` serves
//!    the live graph to an independent Foxglove WebSocket client (`tests/peers/foxglove`),
//!    which decodes `/us/image`, `/tf` and `/scan/status` with the schemas it advertised;
//! 2. a goal is canceled through the action and ends canceled; a Fast DDS client (the C++
//!    peer of `tests/peers/fastdds`, as `ros2 action send_goal` on rmw_fastrtps) runs a goal
//!    to its end and cancels another, with send_goal, feedback, cancel_goal and get_result;
//! 3. malformed and out-of-order inputs are dropped with a diagnostic, nothing panics;
//! 4. stopping sim_probe mid-scan for 2 s (SIGSTOP, SIGCONT) holds the probe, and the
//!    acquisition then completes;
//! 5. killing sim_probe mid-scan makes the coordinator hold and report it within 0.5 s, and
//!    the goal ends aborted once the inputs have not come back within the resume timeout.

use futures::StreamExt;
use sim_probe::node::to_msg;
use sim_probe::{Mat3, Pose};
use sononav_integration_tests::{
    Reap, fastdds_peer, foxglove_client, foxglove_summary, loopback_env, skip_unless_ci, start_foxglove, workspace_bin,
};
use sononav_msgs::builtin_interfaces::Time;
use sononav_msgs::geometry_msgs::PoseStamped;
use sononav_msgs::sensor_msgs::Image;
use sononav_msgs::sononav_msgs::{AcquireViewFeedback, AcquireViewGoal, AcquireViewResult, ScanStatus};

use sononav_msgs::std_msgs::Header;
use sononav_msgs::visualization_msgs::MarkerArray;
use sononav_runtime::action::{GoalClient, GoalId, GoalStatus};
use sononav_runtime::{DiscoveryConfig, RosArgs, RosNode, qos};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const DOMAIN: u16 = 74;

/// A node process; killed if the test ends early. Its log goes to a file.
struct Proc {
    name: &'static str,
    child: Option<Child>,
    log: std::path::PathBuf,
}

impl Proc {
    fn spawn(dir: &std::path::Path, name: &'static str, params: &[String]) -> Proc {
        let log = dir.join(format!("{name}.log"));
        let mut args = vec!["--ros-args".to_string()];
        for p in params {
            args.extend(["-p".to_string(), p.clone()]);
        }
        let child = Command::new(workspace_bin(name))
            .envs(loopback_env(DOMAIN))
            .env("OMP_NUM_THREADS", "1")
            .args(&args)
            .stdin(Stdio::null())
            .stdout(std::fs::File::create(&log).unwrap())
            .stderr(std::fs::File::create(dir.join(format!("{name}.err"))).unwrap())
            .spawn()
            .unwrap();
        Proc { name, child: Some(child), log }
    }

    /// SIGINT and the exit status; the node's log.
    fn stop(&mut self) -> (bool, String) {
        let mut c = self.child.take().expect("running");
        let _ = Command::new("kill").args(["-INT", &c.id().to_string()]).status();
        let deadline = Instant::now() + Duration::from_secs(10);
        let ok = loop {
            if let Some(s) = c.try_wait().unwrap() {
                break s.success();
            }
            if Instant::now() > deadline {
                let _ = c.kill();
                let _ = c.wait();
                break false;
            }
            std::thread::sleep(Duration::from_millis(50));
        };
        (ok, self.text())
    }

    fn text(&self) -> String {
        let err = self.log.with_extension("err");
        format!(
            "{}{}",
            std::fs::read_to_string(&self.log).unwrap_or_default(),
            std::fs::read_to_string(err).unwrap_or_default()
        )
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

type Client = GoalClient<AcquireViewGoal, AcquireViewResult, AcquireViewFeedback>;

async fn send(client: &Client, view: u8, max_steps: u32) -> GoalId {
    let (id, accepted) = client.send_goal(AcquireViewGoal { view, max_steps }).await.expect("goal sent");
    assert!(accepted, "goal for view {view} accepted");
    id
}

async fn first_feedback(client: &Client, id: GoalId, coord: &Proc) {
    let mut fb = Box::pin(client.feedback(id));
    let got = tokio::time::timeout(Duration::from_secs(30), fb.next()).await;
    assert!(got.is_ok(), "no feedback within 30 s; coordinator:\n{}", coord.text());
}

/// `launch_scripts/foxglove_layout.json` against the live graph's topics (`live`: ROS names
/// and types): every topic a panel names is advertised with a type that panel draws, and
/// every plotted path is a numeric field of its message, inside its fixed-size array.
fn check_foxglove_layout(layout: &serde_json::Value, live: &[(String, String)]) {
    let panels = layout["configById"].as_object().expect("a layout's panels are configById");
    let mut checked = 0;
    for (id, cfg) in panels {
        let mut want = |topic: &str, types: &[&str]| -> String {
            let ty = live.iter().find(|(n, _)| n == topic).map(|(_, t)| t.clone());
            let ty = ty.unwrap_or_else(|| panic!("layout panel {id}: {topic} is not advertised; live: {live:?}"));
            assert!(
                types.is_empty() || types.contains(&ty.as_str()),
                "panel {id}: {topic} is {ty}, it draws {types:?}"
            );
            checked += 1;
            ty
        };
        let str_at =
            |v: &serde_json::Value| v.as_str().unwrap_or_else(|| panic!("panel {id}: {v} is no topic")).to_string();
        match id.split('!').next().unwrap() {
            "3D" => {
                for topic in cfg["topics"].as_object().unwrap().keys() {
                    want(topic, &["visualization_msgs/msg/MarkerArray", "std_msgs/msg/String"]);
                }
                for layer in cfg["layers"].as_object().unwrap().values() {
                    if layer["layerId"] == "foxglove.Urdf" {
                        want(&str_at(&layer["topic"]), &["std_msgs/msg/String"]);
                    }
                }
                // It follows a tf frame, so the graph must send tf.
                assert!(cfg["followTf"].is_string());
                want("/tf", &["tf2_msgs/msg/TFMessage"]);
            }
            "Image" => {
                for topic in [&cfg["imageMode"]["imageTopic"], &cfg["cameraTopic"]] {
                    want(&str_at(topic), &["sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage"]);
                }
            }
            "Plot" => {
                for path in cfg["paths"].as_array().unwrap() {
                    let path = str_at(&path["value"]);
                    let (topic, field) = path.split_once('.').unwrap_or_else(|| panic!("{path}: no field"));
                    let ty = want(topic, &[]);
                    check_plot_field(&ty, field);
                }
            }
            "RawMessages" => {
                want(&str_at(&cfg["topicPath"]), &[]);
            }
            other => panic!("layout panel {id}: no check for {other} panels yet"),
        }
    }
    assert!(checked >= 10, "only {checked} topics checked");
}

fn shipped_layout() -> serde_json::Value {
    let file = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../launch_scripts/foxglove_layout.json");
    serde_json::from_str(&std::fs::read_to_string(&file).unwrap()).unwrap()
}

/// The topics the nodes publish, with their types (sononav_msgs' topic table, DESIGN.md §2).
fn table_topics() -> Vec<(String, String)> {
    sononav_msgs::topics::SONONAV_TOPICS.iter().map(|t| (t.name.to_string(), t.type_name.to_string())).collect()
}

#[test]
fn the_layout_check_passes_on_the_topic_table_and_finds_a_missing_or_mistyped_one() {
    check_foxglove_layout(&shipped_layout(), &table_topics());
    let missing: Vec<_> = table_topics().into_iter().filter(|(n, _)| n != "/us/confidence").collect();
    let r = std::panic::catch_unwind(|| check_foxglove_layout(&shipped_layout(), &missing));
    assert!(r.is_err(), "a panel's topic that nobody advertises is found");
    let mut mistyped = table_topics();
    mistyped.iter_mut().find(|(n, _)| n == "/us/image").unwrap().1 = "std_msgs/msg/String".into();
    let r = std::panic::catch_unwind(|| check_foxglove_layout(&shipped_layout(), &mistyped));
    assert!(r.is_err(), "an image panel on a String topic is found");
}

#[test]
fn plot_paths_past_an_array_or_to_a_non_number_are_refused() {
    check_plot_field("sononav_msgs/msg/NavigationQ", "q_values[9]");
    for field in ["q_values[10]", "header", "no_such_field", "q_values"] {
        let r = std::panic::catch_unwind(|| check_plot_field("sononav_msgs/msg/NavigationQ", field));
        assert!(r.is_err(), "{field} is refused");
    }
}

/// `field` (`name` or `name[i]`) is a number, or an element of a numeric array long enough.
fn check_plot_field(ty: &str, field: &str) {
    let def = sononav_msgs::schema::definition(ty).unwrap_or_else(|| panic!("no definition of {ty}"));
    let (name, index) = match field.split_once('[') {
        Some((n, i)) => (n, Some(i.trim_end_matches(']').parse::<usize>().expect("an index"))),
        None => (field, None),
    };
    let decl = def
        .lines()
        .map(|l| l.split('#').next().unwrap().split_whitespace().collect::<Vec<_>>())
        .find(|t| t.len() == 2 && t[1] == name)
        .unwrap_or_else(|| panic!("{ty} has no field {name}"));
    let (base, len) = match decl[0].split_once('[') {
        Some((b, l)) => (b, l.trim_end_matches(']').parse::<usize>().ok()),
        None => (decl[0], None),
    };
    let numeric = ["float32", "float64", "int8", "uint8", "int16", "uint16", "int32", "uint32", "int64", "uint64"];
    assert!(numeric.contains(&base), "{ty}.{name} is {base}, not a number to plot");
    match (index, len) {
        (Some(i), Some(n)) => assert!(i < n, "{ty}.{name}[{i}] is past its {n} elements"),
        (None, None) => {}
        (i, n) => panic!("{ty}.{field}: index {i:?} against array length {n:?}"),
    }
}

/// One goal by the Fast DDS peer (`tests/peers/fastdds`, `action` mode): its JSON report.
async fn fastdds_goal(peer: &std::path::Path, view: &str, max_steps: &str, mode: &str) -> serde_json::Value {
    let mut cmd = Command::new(peer);
    cmd.args([&DOMAIN.to_string(), "action", "/scan/acquire_view", view, max_steps, mode]).envs(loopback_env(DOMAIN));
    // The peer bounds each of its waits (at most 120 s for a result), so it always ends.
    let out = tokio::task::spawn_blocking(move || cmd.output())
        .await
        .expect("the Fast DDS client finishes")
        .expect("the Fast DDS client runs");
    let text = String::from_utf8_lossy(&out.stdout);
    let line = text.lines().rev().find(|l| l.contains("\"event\":\"action\"")).unwrap_or_else(|| {
        panic!("no report from the Fast DDS client: {text}\n{}", String::from_utf8_lossy(&out.stderr))
    });
    serde_json::from_str(line).unwrap()
}

async fn fastdds_action_client(coord: &Proc) {
    let peer = match fastdds_peer(&std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("fastdds_peer")) {
        Ok(p) => p,
        Err(why) => {
            skip_unless_ci("the Fast DDS action client", &why);
            return;
        }
    };
    // action_msgs/GoalStatus: 4 succeeded, 5 canceled, 6 aborted.
    let done = fastdds_goal(&peer, "2", "3", "complete").await;
    eprintln!("Fast DDS client, a 3-step TSP goal: {done}");
    assert_eq!(done["accepted"], true, "{done}\ncoordinator:\n{}", coord.text());
    let outcome = done["outcome"].as_u64().unwrap() as u8;
    let want = if outcome == AcquireViewResult::OUTCOME_SUCCEEDED { 4 } else { 6 };
    assert_eq!(done["status"].as_u64(), Some(want), "{done}");
    assert!(outcome != AcquireViewResult::OUTCOME_CANCELED, "{done}");
    assert!(done["feedback"].as_u64().unwrap() >= 1, "feedback reached the Fast DDS client: {done}");
    assert_eq!(done["final_frame"], "lbr_link_0", "{done}");

    let canceled = fastdds_goal(&peer, "1", "120", "cancel").await;
    eprintln!("Fast DDS client, a canceled PSAP goal: {canceled}");
    assert_eq!(canceled["accepted"], true, "{canceled}");
    assert_eq!(canceled["cancel_return_code"], 0, "ERROR_NONE: {canceled}");
    assert_eq!(canceled["canceling"], 1, "{canceled}");
    assert_eq!(canceled["status"], 5, "{canceled}");
    assert_eq!(canceled["outcome"].as_u64(), Some(AcquireViewResult::OUTCOME_CANCELED as u64), "{canceled}");
    // Every request of both kinds of client was named by its sample identity.
    assert!(!coord.text().contains("related_sample_identity missing"), "coordinator:\n{}", coord.text());
}

/// `sononav foxglove` on the live graph and a Foxglove client subscribed through it.
struct FoxgloveWatch {
    server: Reap,
    log: std::sync::mpsc::Receiver<String>,
    client: Option<Child>,
}

const WATCHED: [&str; 3] = ["/us/image", "/tf", "/scan/status"];

impl FoxgloveWatch {
    fn start() -> FoxgloveWatch {
        let (server, port, log) = start_foxglove(DOMAIN, &[]);
        let mut args = vec!["--topics"];
        args.extend(WATCHED);
        args.extend(["--count", "3", "--timeout", "120"]);
        let client = match foxglove_client(port, &args) {
            Ok(mut c) => Some(c.stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap()),
            Err(why) => {
                skip_unless_ci("the Foxglove client", &why);
                None
            }
        };
        FoxgloveWatch { server, log, client }
    }

    /// What the client decoded is what the nodes sent; every `live` topic of a known type
    /// was advertised with its type's schema; the server stops cleanly.
    fn check(mut self, live: &[(String, String)]) {
        let Some(client) = self.client.take() else { return };
        let summary = foxglove_summary(&client.wait_with_output().unwrap());
        let said = || self.log.try_iter().collect::<Vec<_>>().join("\n");
        for topic in WATCHED {
            let got = &summary["topics"][topic];
            assert_eq!(got["errors"], serde_json::json!([]), "{topic}: {got}");
            assert!(got["n"].as_u64().unwrap_or(0) >= 3, "{topic}: {got}\nserver:\n{}", said());
        }
        let image = &summary["topics"]["/us/image"]["last"];
        assert_eq!(
            (image["width"].as_u64(), image["height"].as_u64(), image["step"].as_u64()),
            (Some(150), Some(150), Some(150))
        );
        assert_eq!(
            (image["encoding"].as_str(), image["data"]["bytes"].as_u64()),
            (Some("mono8"), Some(22500)),
            "{image}"
        );
        let tf = summary["topics"]["/tf"]["last"]["transforms"].as_array().expect("transforms");
        assert!(!tf.is_empty());
        for t in tf {
            let q = &t["transform"]["rotation"];
            let norm = ["x", "y", "z", "w"].iter().map(|k| q[k].as_f64().unwrap().powi(2)).sum::<f64>().sqrt();
            assert!((norm - 1.0).abs() < 1e-6, "{t}");
            assert!(
                !t["child_frame_id"].as_str().unwrap().is_empty()
                    && !t["header"]["frame_id"].as_str().unwrap().is_empty(),
                "{t}"
            );
        }
        let status = &summary["topics"]["/scan/status"]["last"];
        assert!(status["state"].as_u64().unwrap() <= ScanStatus::STATE_HOLDING as u64, "{status}");
        assert!(status["header"]["stamp"]["sec"].as_i64().unwrap() > 0, "{status}");
        let advertised: std::collections::BTreeMap<&str, &serde_json::Value> =
            summary["advertised"].as_array().unwrap().iter().map(|c| (c["topic"].as_str().unwrap(), c)).collect();
        for (topic, ty) in live.iter().filter(|(_, ty)| sononav_msgs::schema::ros2msg_schema(ty).is_ok()) {
            let c = advertised
                .get(topic.as_str())
                .unwrap_or_else(|| panic!("{topic} ({ty}) not advertised: {advertised:?}"));
            assert_eq!((c["schemaName"].as_str(), c["encoding"].as_str()), (Some(ty.as_str()), Some("cdr")), "{c}");
            assert_eq!(c["schemaEncoding"], "ros2msg", "{c}");
        }
        eprintln!(
            "Foxglove client: {} topics advertised, decoded {}",
            advertised.len(),
            WATCHED.map(|t| format!("{t} ×{}", summary["topics"][t]["n"])).join(", ")
        );
        Command::new("kill").args(["-TERM", &self.server.0.id().to_string()]).status().unwrap();
        let st = self.server.0.wait().unwrap();
        assert!(st.success(), "sononav foxglove exits cleanly on SIGTERM:\n{}", said());
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_scan_graph_acquires_cancels_drops_bad_input_and_holds_when_the_robot_dies() {
    let dir = std::env::temp_dir().join(format!("scan_graph_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let ph_dir = dir.join("phantom");
    let st = Command::new(workspace_bin("sononav"))
        .args(["phantom", "--size", "small", "--out"])
        .arg(&ph_dir)
        .stdout(Stdio::null())
        .status()
        .unwrap();
    assert!(st.success(), "sononav phantom --size small");
    let vol = format!("volume:={}", ph_dir.join("phantom.mha").display());

    let mut sim = Proc::spawn(&dir, "sim_probe", &["mode:=robot".into(), vol.clone()]);
    let mut others = [
        Proc::spawn(&dir, "impedance_command", &["guard.max_step_m:=0.15".into()]),
        Proc::spawn(&dir, "us_image", &["source:=relay".into()]),
        Proc::spawn(&dir, "confidence_map", &["downsample:=2".into()]),
        Proc::spawn(&dir, "rl_policy", &[]),
        Proc::spawn(&dir, "view_recognizer", &[]),
    ];
    let mut coord = Proc::spawn(
        &dir,
        "coordinator",
        &[
            vol,
            format!("views:={}", ph_dir.join("views.yaml").display()),
            "scan.arrive_mm:=1.5".into(),
            "scan.arrive_deg:=1.0".into(),
            "scan.settle_s:=0.1".into(),
            "scan.arrive_timeout_s:=8.0".into(),
        ],
    );

    let disc = DiscoveryConfig { domain_id: DOMAIN, localhost_only: true };
    let (mut me, _) = RosNode::start_in(&disc, "scan_graph_check", RosArgs::default(), &()).unwrap();
    let client: Client = me.action_client("/scan/acquire_view", "sononav_msgs/action/AcquireView").unwrap();
    let status = me.subscription::<ScanStatus>("/scan/status", qos::reliable()).unwrap();
    let bad_pose = me.publisher::<PoseStamped>("/probe/pose", qos::reliable()).unwrap();
    let bad_image = me.publisher::<Image>("/us/image", qos::sensor_data()).unwrap();
    let markers = me.subscription::<MarkerArray>("/viz/markers", qos::reliable()).unwrap();
    let found = tokio::time::timeout(Duration::from_secs(60), client.wait_for_server(&mut me)).await;
    assert!(found.is_ok(), "no action server within 60 s; coordinator:\n{}", coord.text());

    // 1. A whole acquisition through the operator's command, watched live in Foxglove.
    let watch = FoxgloveWatch::start();
    let out = dir.join("acquire");
    let acq = Command::new(workspace_bin("sononav"))
        .envs(loopback_env(DOMAIN))
        .args(["acquire", "psl", "--max-steps", "12", "--timeout", "120", "--start-away", "30,30", "--phantom"])
        .arg(&ph_dir)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let said = format!("{}{}", String::from_utf8_lossy(&acq.stdout), String::from_utf8_lossy(&acq.stderr));
    assert!(acq.status.success(), "sononav acquire psl failed:\n{said}\ncoordinator:\n{}", coord.text());
    let rows: Vec<serde_yaml::Value> =
        serde_yaml::from_str(&std::fs::read_to_string(out.join("results.yaml")).unwrap()).unwrap();
    assert_eq!(rows.len(), 1);
    let outcome = rows[0]["outcome"].as_str().unwrap().to_string();
    assert!(outcome == "succeeded" || outcome == "no candidate", "{outcome}");
    assert!(rows[0]["steps"].as_u64().unwrap() >= 1);
    assert!(rows[0]["position_error_mm"].as_f64().unwrap().is_finite());
    // The operator's command placed the probe ≥ 30 mm and 30° from the view first.
    let start = rows[0]["start_error"].as_sequence().expect("a start error");
    assert!(start[0].as_f64().unwrap() >= 30.0 && start[1].as_f64().unwrap() >= 30.0, "{start:?}");
    assert!(said.contains("| PSL |"), "the table is printed:\n{said}");
    assert!(said.contains("reached (≤ 5 mm and ≤ 5°)"), "the summary is printed:\n{said}");
    assert!(std::fs::metadata(out.join("psl.png")).unwrap().len() > 1000, "the figure is written");

    // The scan as markers: the imaging plane, the trail, the candidates, the 3 true views.
    let mut seen = std::collections::BTreeMap::new();
    while let Some(a) = markers.try_recv() {
        for m in a.markers {
            *seen.entry(m.ns).or_insert(0) += 1;
        }
    }
    for ns in ["imaging_plane", "trajectory", "candidates", "ground_truth"] {
        assert!(seen.contains_key(ns), "no {ns} marker in {seen:?}");
    }
    // The shipped Foxglove layout names only what this graph (the demo's nodes) advertises.
    check_foxglove_layout(&shipped_layout(), &me.discovered_topics());
    watch.check(&me.discovered_topics());

    // 2. Cancel through the action.
    let id = send(&client, 1, 120).await;
    first_feedback(&client, id, &coord).await;
    assert!(client.cancel(id).await.expect("cancel"), "the goal is canceling");
    let (st, res) = tokio::time::timeout(Duration::from_secs(10), client.result(id))
        .await
        .expect("result within 10 s")
        .expect("result");
    assert_eq!(st, GoalStatus::Canceled);
    assert_eq!(res.outcome, AcquireViewResult::OUTCOME_CANCELED, "{res:?}");

    // 2b. The same through a Fast DDS client, as `ros2 action send_goal` drives it on
    // rmw_fastrtps: a short goal to its end, and a goal canceled after its first feedback.
    fastdds_action_client(&coord).await;

    // 3. Malformed and out-of-order inputs: dropped, logged.
    let nan = Pose::new(Mat3::from_columns([1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]), [f64::NAN, 0.0, 0.3]);
    let mut nan_msg = PoseStamped { header: Header::new(Time::from_nanos(1), "lbr_link_0"), pose: to_msg(&nan) };
    nan_msg.pose.position.x = f64::NAN;
    bad_pose.publish(nan_msg.clone()).unwrap();
    let mut old = nan_msg.clone();
    old.pose.position.x = 0.5;
    // Stamped at 1 ns: older than every pose impedance_command has sent.
    bad_pose.publish(old.clone()).unwrap();
    let mut elsewhere = old;
    elsewhere.header.frame_id = "camera".into();
    bad_pose.publish(elsewhere).unwrap();
    let mut rgb = Image::mono8(Header::new(Time::from_nanos(2), "probe"), 150, 150, vec![0; 150 * 150]);
    rgb.encoding = "rgb8".into();
    for _ in 0..5 {
        bad_image.publish(rgb.clone()).unwrap();
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    tokio::time::sleep(Duration::from_millis(500)).await;

    // 4. The robot stalls mid-scan (SIGSTOP for 2 s, then SIGCONT): the coordinator holds,
    //    then goes on when the inputs return, and the acquisition completes.
    let id = send(&client, 0, 12).await;
    first_feedback(&client, id, &coord).await;
    while status.try_recv().is_some() {}
    let pid = sim.child.as_ref().unwrap().id().to_string();
    assert!(Command::new("kill").args(["-STOP", &pid]).status().unwrap().success());
    let stopped = Instant::now();
    let held = tokio::time::timeout(Duration::from_secs(2), async {
        loop {
            let s = status.recv().await;
            if s.state == ScanStatus::STATE_HOLDING && s.detail.starts_with("coordinator: ") {
                return (stopped.elapsed(), s.detail);
            }
        }
    })
    .await;
    tokio::time::sleep(Duration::from_secs(2).saturating_sub(stopped.elapsed())).await;
    assert!(Command::new("kill").args(["-CONT", &pid]).status().unwrap().success());
    let (held_after, detail) =
        held.unwrap_or_else(|_| panic!("no hold while sim_probe was stopped:\n{}", coord.text()));
    assert!(held_after <= Duration::from_millis(500), "held after {held_after:?}: {detail}");
    let (st, res) = tokio::time::timeout(Duration::from_secs(120), client.result(id))
        .await
        .expect("result within 120 s")
        .expect("result");
    // The search ran to its end (a view found, or none among the candidates), not aborted.
    assert!(
        [AcquireViewResult::OUTCOME_SUCCEEDED, AcquireViewResult::OUTCOME_NO_CANDIDATE].contains(&res.outcome),
        "{st:?} {res:?}\ncoordinator:\n{}",
        coord.text()
    );
    assert!(coord.text().contains("resuming after"), "the coordinator says it resumed:\n{}", coord.text());
    eprintln!("stalled 2 s: held after {held_after:?}, then completed ({:?}, {} steps)", res.outcome, res.steps);

    // 5. The robot dies mid-scan: hold within 0.5 s, goal aborted (after the resume timeout).
    let id = send(&client, 2, 120).await;
    first_feedback(&client, id, &coord).await;
    while status.try_recv().is_some() {}
    let mut c = sim.child.take().unwrap();
    c.kill().unwrap();
    let killed = Instant::now();
    c.wait().unwrap();
    let hold = tokio::time::timeout(Duration::from_secs(5), async {
        loop {
            let s = status.recv().await;
            if s.state == ScanStatus::STATE_HOLDING && s.detail.starts_with("coordinator: ") {
                return (killed.elapsed(), s.detail);
            }
        }
    })
    .await
    .unwrap_or_else(|_| panic!("the coordinator did not hold after sim_probe died:\n{}", coord.text()));
    assert!(hold.0 <= Duration::from_millis(500), "held after {:?}: {}", hold.0, hold.1);
    assert!(hold.1.contains("stale") || hold.1.contains("old"), "the report names the stale input: {}", hold.1);
    let (st, res) = tokio::time::timeout(Duration::from_secs(10), client.result(id))
        .await
        .expect("result within 10 s")
        .expect("result");
    assert_eq!((st, res.outcome), (GoalStatus::Aborted, AcquireViewResult::OUTCOME_ABORTED), "{res:?}");

    let (ok, log) = coord.stop();
    assert!(ok, "the coordinator exits cleanly on SIGINT:\n{log}");
    for want in ["dropped probe pose", "older", "frame \"camera\"", "dropped image stamped 2 ns"] {
        assert!(log.contains(want), "the coordinator's log names {want:?}:\n{log}");
    }
    for p in others.iter_mut() {
        let (_, text) = p.stop();
        assert!(!text.contains("panicked"), "{} panicked:\n{text}", p.name);
    }
    assert!(!log.contains("panicked"));
    let _ = std::fs::remove_dir_all(&dir);
    eprintln!("held {:?} after sim_probe was killed: {}", hold.0, hold.1);
}
