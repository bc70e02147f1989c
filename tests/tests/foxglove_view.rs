//! `sononav foxglove --bag`: a rosbag2 MCAP file written by other tools, played through the
//! Foxglove WebSocket server to an independent client (`tests/peers/foxglove/client.py`) that
//! decodes every message with the schema the server advertised. The live graph through the
//! same server is checked in scan_graph.rs, during a scan.

use serde_json::Value;
use sononav_bag::BagMessage;
use sononav_integration_tests::{
    foxglove_client, foxglove_summary, loopback_env, skip_unless_ci, start_foxglove, workspace_bin,
};
use sononav_msgs::geometry_msgs::PoseStamped;
use sononav_msgs::sensor_msgs::Image;
use sononav_msgs::testdata;
use std::process::{Command, Stdio};

const DOMAIN: u16 = 79;

const BAG: &str = "ros2/spine_phantom_tracked_3frames_bag/spine_phantom_tracked_3frames_bag.mcap";

fn stamp_of(v: &Value) -> (i64, u64) {
    (v["header"]["stamp"]["sec"].as_i64().unwrap(), v["header"]["stamp"]["nanosec"].as_u64().unwrap())
}

/// A decoded message as the client saw it equals the bag's message decoded here.
fn same_as_in_the_bag(got: &Value, m: &BagMessage) {
    match m.type_name.as_str() {
        "sensor_msgs/msg/Image" => {
            let want: Image = sononav_msgs::cdr::decode(&m.data).unwrap();
            assert_eq!(stamp_of(got), (want.header.stamp.sec as i64, want.header.stamp.nanosec as u64), "{got}");
            assert_eq!(got["header"]["frame_id"], want.header.frame_id.as_str());
            assert_eq!(
                (got["width"].as_u64(), got["height"].as_u64()),
                (Some(want.width as u64), Some(want.height as u64))
            );
            assert_eq!(
                (got["encoding"].as_str(), got["step"].as_u64()),
                (Some(want.encoding.as_str()), Some(want.step as u64))
            );
            assert_eq!(got["data"]["bytes"].as_u64(), Some(want.data.len() as u64));
        }
        "geometry_msgs/msg/PoseStamped" => {
            let want: PoseStamped = sononav_msgs::cdr::decode(&m.data).unwrap();
            assert_eq!(stamp_of(got), (want.header.stamp.sec as i64, want.header.stamp.nanosec as u64), "{got}");
            let p = &got["pose"]["position"];
            let q = &got["pose"]["orientation"];
            let g = [&p["x"], &p["y"], &p["z"], &q["x"], &q["y"], &q["z"], &q["w"]].map(|v| v.as_f64().unwrap());
            let w = want.pose;
            let w = [
                w.position.x,
                w.position.y,
                w.position.z,
                w.orientation.x,
                w.orientation.y,
                w.orientation.z,
                w.orientation.w,
            ];
            assert_eq!(g, w, "{got}");
        }
        other => panic!("the bag holds an unexpected type {other}"),
    }
}

#[test]
fn a_bag_played_through_the_server_reaches_a_foxglove_client_decoded_by_its_schema() {
    let Some(path) = testdata::shared(BAG) else { return };
    let bag = sononav_bag::read(&path).unwrap();
    assert!(bag.damage.is_none());
    let (mut server, port, log) = start_foxglove(DOMAIN, &["--bag", path.to_str().unwrap()]);
    let total = bag.messages.len().to_string();
    let mut client = match foxglove_client(port, &["--all", "--total", &total, "--timeout", "30"]) {
        Ok(c) => c,
        Err(why) => return skip_unless_ci("the Foxglove client", &why),
    };
    let out = client.output().unwrap();
    let summary = foxglove_summary(&out);
    let status = server.0.wait().unwrap();
    let said: Vec<String> = log.try_iter().collect();
    assert!(status.success(), "sononav foxglove --bag failed:\n{}", said.join("\n"));
    assert!(said.iter().any(|l| l.contains(&format!("played {total} message(s)"))), "{said:?}");

    let topics: std::collections::BTreeSet<&str> = bag.messages.iter().map(|m| m.topic.as_str()).collect();
    let advertised = summary["advertised"].as_array().unwrap();
    assert_eq!(
        advertised.iter().map(|c| c["topic"].as_str().unwrap()).collect::<Vec<_>>(),
        topics.iter().copied().collect::<Vec<_>>()
    );
    for c in advertised {
        let m = bag.messages.iter().find(|m| m.topic == c["topic"]).unwrap();
        assert_eq!((c["encoding"].as_str(), c["schemaEncoding"].as_str()), (Some("cdr"), Some("ros2msg")), "{c}");
        assert_eq!(c["schemaName"], m.type_name.as_str(), "{c}");
    }
    for topic in topics {
        let of: Vec<&BagMessage> = bag.messages.iter().filter(|m| m.topic == topic).collect();
        let got = &summary["topics"][topic];
        assert_eq!(got["errors"], serde_json::json!([]), "{topic}: {got}");
        assert_eq!(got["n"].as_u64(), Some(of.len() as u64), "{topic}: every message, once: {got}");
        same_as_in_the_bag(&got["first"], of[0]);
        same_as_in_the_bag(&got["last"], of[of.len() - 1]);
        // Each message keeps its recorded log time.
        let times = [of[0].log_time_ns, of[of.len() - 1].log_time_ns];
        assert_eq!(got["log_time_ns"], serde_json::json!(times), "{topic}");
    }
    eprintln!("{} message(s) of {BAG} decoded by the client: {}", total, summary["topics"]);
}

fn foxglove(args: &[&str]) -> (bool, String) {
    let out = Command::new(workspace_bin("sononav"))
        .arg("foxglove")
        .args(args)
        .envs(loopback_env(DOMAIN))
        .stdin(Stdio::null())
        .output()
        .unwrap();
    (out.status.success(), String::from_utf8_lossy(&out.stderr).into_owned())
}

#[test]
fn bad_bags_a_taken_port_and_bad_options_are_clear_errors() {
    let dir = std::env::temp_dir().join(format!("foxglove_view_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let garbage = dir.join("garbage.mcap");
    std::fs::write(&garbage, b"this is not an MCAP file at all").unwrap();
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = taken.local_addr().unwrap().port().to_string();
    let cases: [(&[&str], &str); 4] = [
        (&["--bag", garbage.to_str().unwrap(), "--port", "0"], "garbage.mcap"),
        (&["--bag", "/no/such/bag.mcap", "--port", "0"], "/no/such/bag.mcap"),
        (&["--port", &port], &format!("cannot serve on 127.0.0.1:{port}")),
        (&["--rate", "0", "--port", "0"], "--rate 0 must be positive"),
    ];
    for (args, want) in cases {
        let (ok, said) = foxglove(args);
        assert!(!ok, "{args:?} succeeded:\n{said}");
        assert!(said.contains(want), "{args:?}: the error names {want:?}:\n{said}");
        assert!(!said.contains("panicked"), "{args:?}:\n{said}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
