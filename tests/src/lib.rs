//! sononav-integration-tests: helpers for the multi-process tests over loopback DDS.
//!
//! The `loopback_talker` / `loopback_listener` binaries stream test images; the pure
//! functions here define the image of frame `seq` so the receiver can check every byte.

use sononav_msgs::builtin_interfaces::Time;
use sononav_msgs::sensor_msgs::Image;
use sononav_msgs::std_msgs::Header;

/// The deterministic mono8 image of frame `seq`.
pub fn test_image(seq: u32, width: u32, height: u32, stamp: Time) -> Image {
    let data =
        (0..width * height).map(|i| (i.wrapping_mul(7).wrapping_add(seq.wrapping_mul(13)) % 251) as u8).collect();
    Image::mono8(Header::new(stamp, format!("probe_{seq}")), width, height, data)
}

/// FNV-1a over the pixels, to compare frames across processes in one line.
pub fn checksum(data: &[u8]) -> u64 {
    data.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, b| (h ^ *b as u64).wrapping_mul(0x0100_0000_01b3))
}

/// Checks a received image against the one frame `seq` must be; returns `seq`.
pub fn verify_image(img: &Image) -> Result<u32, String> {
    let seq: u32 = img
        .header
        .frame_id
        .strip_prefix("probe_")
        .and_then(|s| s.parse().ok())
        .ok_or_else(|| format!("frame_id {:?} is not probe_<seq>", img.header.frame_id))?;
    let expected = test_image(seq, img.width, img.height, img.header.stamp);
    if *img != expected {
        return Err(format!("frame {seq}: pixels or fields differ from what was sent"));
    }
    Ok(seq)
}

/// sim_probe's arguments for robot mode on `volume`, starting at `position` (m) and
/// orientation `quat` (x, y, z, w).
pub fn robot_sim_args(volume: &std::path::Path, position: [f64; 3], quat: [f64; 4]) -> Vec<String> {
    let [x, y, z] = position;
    let [qx, qy, qz, qw] = quat;
    vec![
        "--ros-args".into(),
        "-p".into(),
        "mode:=robot".into(),
        "-p".into(),
        format!("volume:={}", volume.display()),
        "-p".into(),
        format!("initial_pose:=[{x}, {y}, {z}, {qx}, {qy}, {qz}, {qw}]"),
    ]
}

/// The Fast DDS peer (`tests/peers/fastdds`), built into `out` by its `build.sh` unless a
/// build newer than its sources is there; `Err` says why it cannot be built here.
pub fn fastdds_peer(out: &std::path::Path) -> Result<std::path::PathBuf, String> {
    let src = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("peers/fastdds");
    let built = out.join("fastdds_peer");
    let modified = |p: &std::path::Path| std::fs::metadata(p).and_then(|m| m.modified()).ok();
    let newest_src = ["peer.cpp", "ros.idl", "build.sh"].iter().filter_map(|f| modified(&src.join(f))).max();
    let fresh = modified(&built);
    if fresh.is_none() || fresh < newest_src {
        let res = std::process::Command::new("bash")
            .arg(src.join("build.sh"))
            .arg(out)
            .output()
            .map_err(|e| format!("cannot run tests/peers/fastdds/build.sh: {e}"))?;
        if !res.status.success() {
            return Err(format!("build.sh failed: {}", String::from_utf8_lossy(&res.stderr).trim()));
        }
    }
    Ok(built)
}

/// A test peer that cannot run here: says SKIPPED and why, or panics when `CI` is set, so CI
/// never passes by skipping (as `sononav_msgs::testdata::shared` does for reference data).
pub fn skip_unless_ci(what: &str, why: &str) {
    if std::env::var_os("CI").is_some() {
        panic!("{what} unavailable: {why}; CI is set, so this is a failure, not a skip");
    }
    eprintln!("SKIPPED: {what}: {why}");
}

/// `sononav foxglove ARGS --port 0` on `domain`, once it serves: the process, its port, and
/// its stderr as it comes (one line a message).
pub fn start_foxglove(domain_id: u16, args: &[&str]) -> (Reap, u16, std::sync::mpsc::Receiver<String>) {
    use std::io::BufRead;
    let mut child = std::process::Command::new(workspace_bin("sononav"))
        .arg("foxglove")
        .args(args)
        .args(["--port", "0"])
        .envs(loopback_env(domain_id))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("start sononav foxglove");
    let (tx, rx) = std::sync::mpsc::channel();
    let err = child.stderr.take().unwrap();
    std::thread::spawn(move || {
        for line in std::io::BufReader::new(err).lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    let proc = Reap(child);
    let mut said = String::new();
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(20);
    while let Ok(line) = rx.recv_timeout(deadline.saturating_duration_since(std::time::Instant::now())) {
        // "foxglove: serving ws://127.0.0.1:PORT (…)"
        if let Some(port) = line.split("ws://127.0.0.1:").nth(1).and_then(|r| r.split(' ').next()) {
            return (proc, port.parse().expect("a port number"), rx);
        }
        said += &line;
        said.push('\n');
    }
    panic!("sononav foxglove did not start serving within 20 s:\n{said}");
}

/// The independent Foxglove WebSocket client (`tests/peers/foxglove/client.py`, Python
/// `websockets` + `mcap-ros2-support`) as a command, or why it cannot run here.
pub fn foxglove_client(port: u16, args: &[&str]) -> Result<std::process::Command, String> {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let py = root.join(".venv/bin/python");
    let ok = std::process::Command::new(&py)
        .args(["-c", "import websockets, mcap_ros2.decoder"])
        .stderr(std::process::Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !ok {
        return Err(format!("{} cannot import websockets and mcap_ros2 (launch_scripts/setup.sh)", py.display()));
    }
    let mut cmd = std::process::Command::new(py);
    cmd.arg(root.join("tests/peers/foxglove/client.py")).arg(format!("ws://127.0.0.1:{port}")).args(args);
    Ok(cmd)
}

/// The `{"event": "summary", …}` line a Foxglove client printed.
pub fn foxglove_summary(out: &std::process::Output) -> serde_json::Value {
    let text = String::from_utf8_lossy(&out.stdout);
    text.lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .find(|v| v["event"] == "summary")
        .unwrap_or_else(|| panic!("no summary from the client:\n{text}\n{}", String::from_utf8_lossy(&out.stderr)))
}

/// Kills and reaps a node process when dropped, so a failing test leaves no process behind.
pub struct Reap(pub std::process::Child);

impl Drop for Reap {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Environment for a child process: loopback-only DDS on a test-unique domain.
pub fn loopback_env(domain_id: u16) -> Vec<(&'static str, String)> {
    vec![
        ("ROS_DOMAIN_ID", domain_id.to_string()),
        ("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST".into()),
        ("ROS_LOCALHOST_ONLY", "1".into()),
        ("ROS_DISTRO", "jazzy".into()),
    ]
}

/// Path of a workspace binary built next to the running test (`cargo test --workspace`
/// builds every package's binaries into the same target directory), or in
/// `$SONONAV_BIN_DIR` when set (e.g. `target/release` to test optimised nodes).
pub fn workspace_bin(name: &str) -> std::path::PathBuf {
    if let Some(dir) = std::env::var_os("SONONAV_BIN_DIR") {
        return std::path::PathBuf::from(dir).join(name);
    }
    let exe = std::env::current_exe().expect("test executable path");
    // target/<profile>/deps/<test> → target/<profile>/<name>
    let dir = exe.parent().and_then(|d| d.parent()).expect("target/<profile>");
    let path = dir.join(name);
    assert!(
        path.exists(),
        "{} not built: `cargo test --workspace` (test.sh) or `cargo build --workspace --bins` builds it",
        path.display()
    );
    path
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn verify_accepts_the_sent_frame_and_rejects_a_changed_one() {
        let img = test_image(42, 150, 150, Time { sec: 3, nanosec: 4 });
        assert_eq!(verify_image(&img), Ok(42));
        let mut bad = img.clone();
        bad.data[1000] ^= 1;
        assert!(verify_image(&bad).is_err());
        let mut renamed = img;
        renamed.header.frame_id = "x".into();
        assert!(verify_image(&renamed).is_err());
    }
}
