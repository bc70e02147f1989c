//! `sononav topic list | echo | hz | pub` against a running sim_probe node over loopback DDS.

use sim_probe::phantom::{Phantom, PhantomSize, PhantomSpec};
use sononav_integration_tests::{loopback_env, workspace_bin};
use std::process::{Command, Output, Stdio};

const DOMAIN: u16 = 70;

fn sononav(args: &[&str]) -> Output {
    Command::new(workspace_bin("sononav")).envs(loopback_env(DOMAIN)).args(args).output().unwrap()
}

#[test]
fn topic_tools_list_echo_hz_and_pub() {
    let ph = Phantom::generate(&PhantomSpec { size: PhantomSize::Small, ..Default::default() }).unwrap();
    let dir = std::env::temp_dir().join(format!("topic_tools_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let vol = dir.join("patient.mha");
    sim_probe::io::write_volume(&vol, &ph.volume, true).unwrap();
    let mut sim = Command::new(workspace_bin("sim_probe"))
        .envs(loopback_env(DOMAIN))
        .args(["--ros-args", "-p", &format!("volume:={}", vol.display()), "-p", "rate_hz:=20.0"])
        .stderr(Stdio::null())
        .spawn()
        .unwrap();

    let run = || -> Result<(), String> {
        // hz: the node's 20 Hz within 5 %.
        let o = sononav(&["topic", "hz", "/us/image_raw", "--duration", "5"]);
        let out = String::from_utf8_lossy(&o.stdout).to_string();
        let last = out.lines().rev().find(|l| l.starts_with("average rate:")).ok_or(format!("hz printed {out}"))?;
        let rate: f64 = last.split_whitespace().nth(2).unwrap().parse().unwrap();
        if (rate - 20.0).abs() > 1.0 {
            return Err(format!("rate {rate} Hz, expected 20 ± 5 %"));
        }
        // list: discovery shows the node's topics with ROS types.
        let o = sononav(&["topic", "list"]);
        let out = String::from_utf8_lossy(&o.stdout).to_string();
        if !out.contains("/us/image_raw [sensor_msgs/msg/Image]")
            || !out.contains("/probe/pose [geometry_msgs/msg/PoseStamped]")
        {
            return Err(format!("list printed {out}"));
        }
        // pub a target, then echo shows the probe there (decoded fields).
        let target = ph.view(sim_probe::StdView::Tsp);
        let q = target.quat();
        let yaml = format!(
            "{{header: {{stamp: {{sec: 0, nanosec: 0}}, frame_id: lbr_link_0}}, pose: {{position: {{x: {}, y: {}, z: {}}}, orientation: {{x: {}, y: {}, z: {}, w: {}}}}}}}",
            target.translation[0], target.translation[1], target.translation[2], q.x, q.y, q.z, q.w
        );
        let o =
            sononav(&["topic", "pub", "/probe/target_pose", "geometry_msgs/msg/PoseStamped", &yaml, "--count", "3"]);
        if !o.status.success() {
            return Err(format!("pub: {}", String::from_utf8_lossy(&o.stderr)));
        }
        let o = sononav(&["topic", "echo", "/probe/pose", "--count", "2"]);
        let out = String::from_utf8_lossy(&o.stdout).to_string();
        let doc = out.split("---").next().unwrap();
        let v: serde_yaml::Value = serde_yaml::from_str(doc).map_err(|e| format!("{e}: {out}"))?;
        let x = v["pose"]["position"]["x"].as_f64().ok_or(format!("echo printed {out}"))?;
        if (x - target.translation[0]).abs() > 1e-9 || v["header"]["frame_id"].as_str() != Some("lbr_link_0") {
            return Err(format!("echo printed {out}"));
        }
        // Images echo with their array shortened.
        let o = sononav(&["topic", "echo", "/us/image_raw", "--count", "1"]);
        let out = String::from_utf8_lossy(&o.stdout).to_string();
        if !out.contains("data: <22500 values>") || !out.contains("encoding: mono8") {
            return Err(format!("image echo printed {out}"));
        }
        // Clear errors for unknown topics and types.
        let o = sononav(&["topic", "echo", "/nobody/here", "--count", "1"]);
        if o.status.success() || !String::from_utf8_lossy(&o.stderr).contains("unknown topic /nobody/here") {
            return Err(format!("unknown topic: {}", String::from_utf8_lossy(&o.stderr)));
        }
        let o = sononav(&["topic", "pub", "/x", "foo_msgs/msg/Bar", "{}"]);
        if o.status.success() || !String::from_utf8_lossy(&o.stderr).contains("foo_msgs/msg/Bar") {
            return Err(format!("unknown type: {}", String::from_utf8_lossy(&o.stderr)));
        }
        let o = sononav(&["topic", "pub", "/probe/target_pose", "geometry_msgs/msg/PoseStamped", "{pose: 3}"]);
        if o.status.success() || !String::from_utf8_lossy(&o.stderr).contains("is not a geometry_msgs/msg/PoseStamped")
        {
            return Err(format!("bad yaml: {}", String::from_utf8_lossy(&o.stderr)));
        }
        Ok(())
    };
    let result = run();
    let _ = Command::new("kill").args(["-INT", &sim.id().to_string()]).status();
    let _ = sim.wait();
    result.unwrap();
}
