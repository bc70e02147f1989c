//! The view_recognizer node over loopback DDS with the shipped weights: images of the default
//! v2 patient's standard views come back as `/view/recognition` with their own stamps and the
//! right class; wrong sizes and encodings are dropped (a diagnostic, no message, no crash).

use sim_probe::{ImagingParams, Phantom, PhantomModel, PhantomSpec, Slicer, StdView};
use sononav_integration_tests::{loopback_env, workspace_bin};
use sononav_msgs::builtin_interfaces::Time;
use sononav_msgs::sensor_msgs::Image;
use sononav_msgs::sononav_msgs::ViewRecognition;
use sononav_msgs::std_msgs::Header;
use sononav_runtime::{DiscoveryConfig, RosArgs, RosNode, qos};
use std::process::{Command, Stdio};
use std::time::Duration;

const DOMAIN: u16 = 71;

fn image(ns: i64, w: u32, h: u32, data: Vec<u8>) -> Image {
    Image::mono8(Header { stamp: Time::from_nanos(ns), frame_id: "probe".into() }, w, h, data)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn recognizer_node_classifies_views_and_drops_bad_images() {
    let ph = Phantom::generate(&PhantomSpec { model: PhantomModel::V2, ..Default::default() }).unwrap();
    let slicer = Slicer::new(&ph.volume);
    let params = ImagingParams::default();
    let views: Vec<(StdView, Vec<u8>)> = ph.views.iter().map(|(v, p)| (*v, slicer.slice(p, &params))).collect();
    let mut node_proc = Command::new(workspace_bin("view_recognizer"))
        .envs(loopback_env(DOMAIN))
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let disc = DiscoveryConfig { domain_id: DOMAIN, localhost_only: true };
    let (mut me, _) = RosNode::start_in(&disc, "recognizer_check", RosArgs::default(), &()).unwrap();
    let out = me.subscription::<ViewRecognition>("/view/recognition", qos::reliable()).unwrap();
    let pub_ = me.publisher::<Image>("/us/image", qos::sensor_data()).unwrap();

    // Discovery: repeat a warm-up image until its answer arrives.
    let warm = tokio::time::timeout(Duration::from_secs(30), async {
        loop {
            pub_.publish(image(1, 150, 150, views[0].1.clone())).unwrap();
            if let Ok(r) = tokio::time::timeout(Duration::from_millis(300), out.recv()).await {
                return r;
            }
        }
    })
    .await
    .expect("the recognizer answers within 30 s");
    assert_eq!(warm.header.stamp.to_nanos(), 1);
    while tokio::time::timeout(Duration::from_millis(300), out.recv()).await.is_ok() {}

    // The sequence: the three views interleaved with bad images.
    let mut rgb = image(1_000, 150, 150, vec![0; 150 * 150]);
    rgb.encoding = "rgb8".into();
    rgb.step = 450;
    rgb.data = vec![0; 150 * 450];
    let seq = vec![
        image(100, 150, 150, views[0].1.clone()),
        image(200, 100, 150, vec![0; 100 * 150]),
        image(300, 150, 150, views[1].1.clone()),
        rgb,
        image(400, 150, 150, views[2].1.clone()),
    ];
    for m in seq {
        pub_.publish(m).unwrap();
        tokio::time::sleep(Duration::from_millis(150)).await;
    }
    let mut got = vec![];
    while let Ok(r) = tokio::time::timeout(Duration::from_secs(2), out.recv()).await {
        got.push(r);
    }
    let stamps: Vec<i64> = got.iter().map(|r| r.header.stamp.to_nanos()).collect();
    assert_eq!(stamps, [100, 300, 400], "good images answered in order; bad ones dropped");
    for (r, (v, _)) in got.iter().zip(&views) {
        let s: f32 = r.probabilities.iter().sum();
        assert!((s - 1.0).abs() < 1e-4, "{:?}", r.probabilities);
        assert_eq!(r.predicted as usize, *v as usize, "{} view: {:?}", v.name(), r.probabilities);
    }
    assert!(node_proc.try_wait().unwrap().is_none(), "bad input must not stop the node");
    node_proc.kill().unwrap();
    let stderr = std::io::read_to_string(node_proc.stderr.take().unwrap()).unwrap();
    assert!(stderr.contains("100×150") && stderr.contains("rgb8"), "diagnostics name the faults:\n{stderr}");
    let _ = node_proc.wait();
}
