//! The confidence_map node keeps up with a 30 Hz stream of 150×150 images for 60 s over
//! loopback DDS: every frame's map and ROI means come back, in order, with the same stamp.

use sononav_integration_tests::{loopback_env, workspace_bin};
use sononav_msgs::sensor_msgs::Image;
use sononav_msgs::sononav_msgs::RoiConfidence;
use sononav_runtime::{DiscoveryConfig, RosArgs, RosNode, qos};
use std::process::{Command, Stdio};
use std::time::Duration;

const DOMAIN: u16 = 64;
const FRAMES: usize = 1800; // 60 s at 30 Hz

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn confidence_node_keeps_up_with_30hz_for_60s() {
    let mut node_proc = Command::new(workspace_bin("confidence_map"))
        .envs(loopback_env(DOMAIN))
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let disc = DiscoveryConfig { domain_id: DOMAIN, localhost_only: true };
    let (mut me, _) = RosNode::start_in(&disc, "confidence_check", RosArgs::default(), &()).unwrap();
    let conf = me.subscription::<Image>("/us/confidence", qos::sensor_data()).unwrap();
    let roi = me.subscription::<RoiConfidence>("/us/confidence_roi", qos::sensor_data()).unwrap();

    let talker = std::thread::spawn(|| {
        Command::new(env!("CARGO_BIN_EXE_loopback_talker"))
            .envs(loopback_env(DOMAIN))
            .args(["--ros-args", "-p", "topic:=/us/image", "-p", &format!("count:={FRAMES}"), "-p", "rate_hz:=30.0"])
            .output()
            .unwrap()
    });

    let mut maps = Vec::with_capacity(FRAMES);
    let mut rois = Vec::with_capacity(FRAMES);
    let res = tokio::time::timeout(Duration::from_secs(150), async {
        while maps.len() < FRAMES || rois.len() < FRAMES {
            tokio::select! {
                m = conf.recv() => {
                    // Spot checks: 32FC1, boundary rows, range.
                    if maps.len() % 300 == 0 {
                        assert_eq!((m.encoding.as_str(), m.width, m.height), ("32FC1", 150, 150));
                        let v: Vec<f32> = m.data.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect();
                        assert!(v[..150].iter().all(|x| *x == 1.0) && v[149 * 150..].iter().all(|x| *x == 0.0));
                        assert!(v.iter().all(|x| (0.0..=1.0).contains(x)));
                    }
                    maps.push((m.header.stamp.to_nanos(), m.header.frame_id));
                }
                r = roi.recv() => rois.push((r.header.stamp.to_nanos(), r.header.frame_id)),
            }
        }
    })
    .await;
    let talker = talker.join().unwrap();
    let _ = node_proc.kill();
    let node_out = node_proc.wait_with_output().unwrap();
    assert!(talker.status.success(), "talker: {}", String::from_utf8_lossy(&talker.stderr));
    let sent: Vec<(i64, String)> = String::from_utf8_lossy(&talker.stdout)
        .lines()
        .filter_map(|l| l.strip_prefix("sent "))
        .map(|l| {
            let mut it = l.split(' ');
            let seq = it.next().unwrap();
            (it.next().unwrap().parse().unwrap(), format!("probe_{seq}"))
        })
        .collect();
    assert!(
        res.is_ok(),
        "timed out: {} maps and {} ROI messages of {FRAMES}; node stderr:\n{}",
        maps.len(),
        rois.len(),
        String::from_utf8_lossy(&node_out.stderr)
    );
    assert_eq!(sent.len(), FRAMES);
    assert_eq!(maps, sent, "every frame's map, in order, with its stamp");
    assert_eq!(rois, sent, "every frame's ROI means, in order, with its stamp");
}
