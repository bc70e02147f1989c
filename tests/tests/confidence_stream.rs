//! The confidence_map node on a 30 Hz stream of 150×150 images for 60 s over loopback DDS:
//! every map and ROI message that comes back carries the stamp of a sent frame, in order,
//! none twice, maps and ROI means pair up, and the node keeps pace with the stream.
//!
//! Keeping pace means at least `MIN_FRACTION` of the frames: images are best effort (keep
//! last 5), so a frame is dropped, never queued, whenever the exact map takes longer than the
//! 33 ms frame period. On this 2-core VM the map takes 13–21 ms, and 29–40 ms when the shared
//! host is slow. So the test also times the node's own per-frame work in process, before and
//! after the stream: when that is slower than the frame period, no node could keep 30 Hz on
//! this host today, and the bar becomes `NODE_SHARE` of the frames the measured map time
//! allows (the node must still not lose frames to anything but the map). The test prints
//! both. `sononav bench confidence` is the performance measurement.

use sononav_integration_tests::{loopback_env, test_image, workspace_bin};
use sononav_msgs::builtin_interfaces::Time;
use sononav_msgs::sensor_msgs::Image;
use sononav_msgs::sononav_msgs::RoiConfidence;
use sononav_runtime::{DiscoveryConfig, RosArgs, RosNode, qos};
use std::process::{Command, Stdio};
use std::time::Duration;

const DOMAIN: u16 = 64;
const FRAMES: usize = 1800; // 60 s at 30 Hz
const MIN_FRACTION: f64 = 0.66;
const NODE_SHARE: f64 = 0.75;

/// Median ms of the node's per-frame work (the exact map of the talker's image, in process).
fn map_ms() -> f64 {
    let mut node = confidence_map::node::ConfidenceNode::new(confidence_map::Params::default()).unwrap();
    let mut t: Vec<f64> = (0..15u32)
        .map(|seq| {
            let img = test_image(seq, 150, 150, Time::ZERO);
            let t0 = std::time::Instant::now();
            node.process(&img).unwrap();
            t0.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[t.len() / 2]
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn confidence_node_keeps_up_with_30hz_for_60s() {
    let before_ms = map_ms();
    let mut node_proc = Command::new(workspace_bin("confidence_map"))
        .envs(loopback_env(DOMAIN))
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let disc = DiscoveryConfig { domain_id: DOMAIN, localhost_only: true };
    let (mut me, _) = RosNode::start_in(&disc, "confidence_check", RosArgs::default(), &()).unwrap();
    let conf = me.subscription::<Image>("/us/confidence", qos::sensor_data()).unwrap();
    let roi = me.subscription::<RoiConfidence>("/us/confidence_roi", qos::sensor_data()).unwrap();

    let (done_tx, mut done_rx) = tokio::sync::oneshot::channel();
    let talker = std::thread::spawn(move || {
        let out = Command::new(env!("CARGO_BIN_EXE_loopback_talker"))
            .envs(loopback_env(DOMAIN))
            .args(["--ros-args", "-p", "topic:=/us/image", "-p", &format!("count:={FRAMES}"), "-p", "rate_hz:=30.0"])
            .output()
            .unwrap();
        let _ = done_tx.send(());
        out
    });

    let mut maps = Vec::with_capacity(FRAMES);
    let mut rois = Vec::with_capacity(FRAMES);
    let mut talker_done = false;
    // Collect until the talker has finished and 3 s have passed without a message.
    let res = tokio::time::timeout(Duration::from_secs(150), async {
        loop {
            let quiet = tokio::time::sleep(Duration::from_secs(3));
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
                _ = &mut done_rx, if !talker_done => talker_done = true,
                _ = quiet, if talker_done => break,
            }
        }
    })
    .await;
    let talker = talker.join().unwrap();
    let _ = node_proc.kill();
    let node_out = node_proc.wait_with_output().unwrap();
    assert!(talker.status.success(), "talker: {}", String::from_utf8_lossy(&talker.stderr));
    assert!(res.is_ok(), "the stream stalled; node stderr:\n{}", String::from_utf8_lossy(&node_out.stderr));
    let sent: Vec<(i64, String)> = String::from_utf8_lossy(&talker.stdout)
        .lines()
        .filter_map(|l| l.strip_prefix("sent "))
        .map(|l| {
            let mut it = l.split(' ');
            let seq = it.next().unwrap();
            (it.next().unwrap().parse().unwrap(), format!("probe_{seq}"))
        })
        .collect();
    assert_eq!(sent.len(), FRAMES);
    // Every map and every ROI message is one of the sent frames, in the order sent, none twice.
    for (what, got) in [("map", &maps), ("ROI means", &rois)] {
        let mut next = 0;
        for m in got {
            let at = sent[next..]
                .iter()
                .position(|s| s == m)
                .unwrap_or_else(|| panic!("{what} {m:?} out of order or unknown"));
            next += at + 1;
        }
    }
    // The node publishes both for each frame it processes.
    assert!(maps.len().abs_diff(rois.len()) <= FRAMES / 100, "{} maps but {} ROI messages", maps.len(), rois.len());
    let fraction = maps.len() as f64 / FRAMES as f64;
    let slowest_ms = before_ms.max(map_ms());
    let allowed = (1000.0 / 30.0 / slowest_ms).min(1.0);
    let bar = MIN_FRACTION.min(NODE_SHARE * allowed);
    eprintln!(
        "confidence maps for {} of {FRAMES} frames at 30 Hz ({:.1} %); map {slowest_ms:.1} ms in process \
         (allows {:.1} %), bar {:.1} %",
        maps.len(),
        100.0 * fraction,
        100.0 * allowed,
        100.0 * bar
    );
    assert!(fraction >= bar, "only {} of {FRAMES} frames came back (bar {:.1} %)", maps.len(), 100.0 * bar);
}
