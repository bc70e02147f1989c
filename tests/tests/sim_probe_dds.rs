//! The sim_probe node over loopback DDS: loads a phantom volume file, streams stamped images
//! and poses, moves to a target pose, refuses a NaN target without stopping, and exits
//! cleanly on SIGINT.

use sim_probe::node::{from_msg, to_msg};
use sim_probe::phantom::{Phantom, PhantomSize, PhantomSpec};
use sim_probe::{ImagingParams, Slicer, StdView};
use sononav_integration_tests::{loopback_env, workspace_bin};
use sononav_msgs::geometry_msgs::PoseStamped;
use sononav_msgs::sensor_msgs::Image;
use sononav_msgs::std_msgs::Header;
use sononav_runtime::{DiscoveryConfig, RosArgs, RosNode, qos};
use std::process::{Command, Stdio};
use std::time::Duration;

const DOMAIN: u16 = 66;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sim_probe_streams_and_follows_target_poses() {
    let ph = Phantom::generate(&PhantomSpec { size: PhantomSize::Small, subject: 2, ..Default::default() }).unwrap();
    let dir = std::env::temp_dir().join(format!("sim_probe_dds_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let vol = dir.join("patient.nrrd");
    sim_probe::io::write_volume(&vol, &ph.volume, true).unwrap();

    let child = Command::new(workspace_bin("sim_probe"))
        .envs(loopback_env(DOMAIN))
        .args(["--ros-args", "-p", &format!("volume:={}", vol.display()), "-p", "rate_hz:=30.0"])
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let disc = DiscoveryConfig { domain_id: DOMAIN, localhost_only: true };
    let (mut me, _) = RosNode::start_in(&disc, "sim_probe_check", RosArgs::default(), &()).unwrap();
    let images = me.subscription::<Image>("/us/image_raw", qos::sensor_data()).unwrap();
    let poses = me.subscription::<PoseStamped>("/probe/pose", qos::reliable()).unwrap();
    let target = me.publisher::<PoseStamped>("/probe/target_pose", qos::reliable()).unwrap();

    let tsp = ph.view(StdView::Tsp);
    let want = Slicer::new(&ph.volume).slice(&tsp, &ImagingParams::default());
    let mut nan = PoseStamped { header: Header::new(me.now(), "lbr_link_0"), pose: to_msg(&tsp) };
    nan.pose.orientation.w = f64::NAN;
    let res = tokio::time::timeout(Duration::from_secs(60), async {
        // The stream runs before any target: an image and a pose share each tick's stamp.
        let first = poses.recv().await;
        assert_eq!(first.header.frame_id, "lbr_link_0");
        let mut sent_at = None;
        let mut arrived_stamp = None;
        let mut matched = false;
        let mut seen_images = 0;
        while !matched {
            tokio::select! {
                p = poses.recv() => {
                    if sent_at.is_none() {
                        target.publish(PoseStamped { header: Header::new(me.now(), "lbr_link_0"), pose: to_msg(&tsp) }).unwrap();
                        target.publish(nan.clone()).unwrap();
                        sent_at = Some(p.header.stamp.to_nanos());
                    }
                    let (d, th) = from_msg(&p.pose).unwrap().distance(&tsp);
                    if arrived_stamp.is_none() && d < 1e-9 && th < 1e-6 {
                        arrived_stamp = Some(p.header.stamp.to_nanos());
                    }
                }
                img = images.recv() => {
                    seen_images += 1;
                    assert_eq!((img.width, img.height, img.encoding.as_str(), img.header.frame_id.as_str()), (150, 150, "mono8", "probe"));
                    if let Some(t) = arrived_stamp
                        && img.header.stamp.to_nanos() >= t
                    {
                        assert_eq!(img.data, want, "the image at the target pose is the TSP view");
                        matched = true;
                    }
                }
            }
        }
        // The NaN target was refused: the probe stays at the TSP pose.
        for _ in 0..10 {
            let p = poses.recv().await;
            let (d, _) = from_msg(&p.pose).unwrap().distance(&tsp);
            assert!(d < 1e-9, "moved after a NaN target");
        }
        seen_images
    })
    .await;
    assert!(Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap().success());
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    let seen = res.unwrap_or_else(|_| panic!("timed out; node stderr:\n{stderr}"));
    assert!(seen > 0);
    assert!(out.status.success(), "exit {:?}: {stderr}", out.status);
    assert!(stderr.contains("target pose rejected"), "the NaN target is reported: {stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
}
