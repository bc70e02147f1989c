//! The us_image node over loopback DDS: an OpenIGTLink server written here streams IMAGE
//! messages (300 × 240 uint8 at 0.25 mm, header versions 1 and 2), corrupts one and drops the
//! connection; the node publishes each good frame as /us/image (150 × 150 mono8 at 0.5 mm, the
//! message's timestamp), skips the bad one and reconnects. Relay mode turns a bgr8 topic into
//! the same image.

use sononav_integration_tests::{Reap, loopback_env, workspace_bin};
use sononav_msgs::builtin_interfaces::Time;
use sononav_msgs::sensor_msgs::Image;
use sononav_msgs::std_msgs::Header;
use sononav_runtime::{DiscoveryConfig, RosArgs, RosNode, qos};
use std::io::Write;
use std::net::TcpListener;
use std::process::{Command, Stdio};
use std::time::Duration;
use us_image::igtl::{Header as IgtlHeader, Image as IgtlImage, Scalar, encode_image};
use us_image::process::{Frame, Params, process};

const DOMAIN: u16 = 72;
const RELAY_DOMAIN: u16 = 73;

fn frame(k: u8) -> IgtlImage {
    let (w, h) = (300u16, 240u16);
    let data = (0..w as usize * h as usize).map(|i| ((i % 300) as u8 / 2).wrapping_add(k.wrapping_mul(10))).collect();
    IgtlImage {
        components: 1,
        scalar: Scalar::U8,
        big_endian: true,
        ras: true,
        size: [w, h, 1],
        matrix: [0.25, 0.0, 0.0, 0.0, 0.25, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
        sub_offset: [0; 3],
        sub_size: [w, h, 1],
        data,
        metadata: vec![("Frame".into(), k.to_string())],
    }
}

fn stamp_of(k: u8) -> u64 {
    IgtlHeader::timestamp_from_ns(1_800_000_000_000_000_000 + k as u64 * 50_000_000)
}

async fn collect(sub: &sononav_runtime::Subscription<Image>, n: usize, within: Duration) -> Vec<Image> {
    let mut got = vec![];
    let _ = tokio::time::timeout(within, async {
        while got.len() < n {
            got.push(sub.recv().await);
        }
    })
    .await;
    got
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn igtl_images_arrive_as_the_policys_image_and_a_dropped_server_is_retried() {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let port = listener.local_addr().unwrap().port();
    let disc = DiscoveryConfig { domain_id: DOMAIN, localhost_only: true };
    let (mut me, _) = RosNode::start_in(&disc, "us_image_check", RosArgs::default(), &()).unwrap();
    let sub = me.subscription::<Image>("/us/image", qos::sensor_data()).unwrap();
    let mut node = Reap(
        Command::new(workspace_bin("us_image"))
            .envs(loopback_env(DOMAIN))
            .args(["--ros-args", "-p", &format!("igtl_port:={port}")])
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let go = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let go_server = go.clone();
    // Server: the first connection streams frames until the node's subscription matched and
    // frames 0…9 went out (10 corrupted), then cuts frame 11 in half; the second sends 12…14.
    let server = std::thread::spawn(move || {
        let (mut s, _) = listener.accept().unwrap();
        // Warm-up frames (k = 200) until the test has seen one (discovery done), 30 s at most.
        for _ in 0..600 {
            if go_server.load(std::sync::atomic::Ordering::SeqCst) {
                break;
            }
            s.write_all(&encode_image(&frame(200), 1, "Image", stamp_of(200))).unwrap();
            std::thread::sleep(Duration::from_millis(50));
        }
        for k in 0..12u8 {
            let mut b = encode_image(&frame(k), 1 + (k % 2) as u16, "Image", stamp_of(k));
            if k == 10 {
                let n = b.len();
                b[n - 5] ^= 0xff;
            }
            if k == 11 {
                b.truncate(b.len() / 2);
            }
            s.write_all(&b).unwrap();
            std::thread::sleep(Duration::from_millis(50));
        }
        drop(s);
        let (mut s, _) = listener.accept().unwrap();
        for k in 12..15u8 {
            s.write_all(&encode_image(&frame(k), 2, "Image", stamp_of(k))).unwrap();
            std::thread::sleep(Duration::from_millis(50));
        }
        std::thread::sleep(Duration::from_millis(500));
    });
    // Warm-up: wait for the first frame, then let the server start the real sequence.
    let first = collect(&sub, 1, Duration::from_secs(30)).await;
    assert_eq!(first.len(), 1, "no /us/image within 30 s");
    go.store(true, std::sync::atomic::Ordering::SeqCst);
    let got = collect(&sub, 400, Duration::from_secs(12)).await;
    server.join().unwrap();
    let real: Vec<&Image> = got.iter().filter(|m| m.header.stamp.to_nanos() as u64 != stamp_ns(200)).collect();
    let ks: Vec<u8> =
        real.iter().map(|m| ((m.header.stamp.to_nanos() as u64 - stamp_ns(0)) / 50_000_000) as u8).collect();
    // Best-effort delivery (sensor-data QoS) may lose a frame on a loaded host; order, the
    // two bad frames' absence and the frames after the reconnect may not be lost.
    assert!(ks.windows(2).all(|w| w[0] < w[1]), "in order: {ks:?}");
    assert!(!ks.contains(&10) && !ks.contains(&11), "10 (bad CRC) and 11 (cut) dropped: {ks:?}");
    assert!(ks.iter().any(|k| *k >= 12), "frames after the reconnect: {ks:?}");
    assert!(ks.len() >= 11, "13 good frames sent, {} received: {ks:?}", ks.len());
    for (m, k) in real.iter().zip(&ks) {
        assert_eq!((m.width, m.height, m.encoding.as_str(), m.header.frame_id.as_str()), (150, 150, "mono8", "probe"));
        let want = process(&Frame::from_igtl(&frame(*k)), &Params::default()).unwrap();
        assert_eq!(m.data, want, "frame {k}: the processed pixels");
    }
    Command::new("kill").args(["-INT", &node.0.id().to_string()]).status().unwrap();
    let status = node.0.wait().unwrap();
    let mut err = String::new();
    std::io::Read::read_to_string(node.0.stderr.as_mut().unwrap(), &mut err).unwrap();
    assert!(status.success(), "{err}");
    assert!(err.contains("CRC mismatch") && err.contains("truncated body"), "diagnostics: {err}");
}

fn stamp_ns(k: u8) -> u64 {
    IgtlHeader { version: 1, kind: String::new(), device: String::new(), timestamp: stamp_of(k), body_size: 0, crc: 0 }
        .stamp_ns()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn relay_mode_turns_a_colour_topic_into_the_policys_image() {
    let disc = DiscoveryConfig { domain_id: RELAY_DOMAIN, localhost_only: true };
    let (mut me, _) = RosNode::start_in(&disc, "relay_check", RosArgs::default(), &()).unwrap();
    let sub = me.subscription::<Image>("/us/image", qos::sensor_data()).unwrap();
    let pub_ = me.publisher::<Image>("/grabber/image", qos::sensor_data()).unwrap();
    let mut node = Reap(
        Command::new(workspace_bin("us_image"))
            .envs(loopback_env(RELAY_DOMAIN))
            .args([
                "--ros-args",
                "-p",
                "source:=relay",
                "-p",
                "relay_topic:=/grabber/image",
                "-p",
                "relay_spacing_mm:=[0.25, 0.25]",
            ])
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let grey: Vec<u8> = (0..300 * 300).map(|i| ((i % 300) / 2) as u8).collect();
    let mut img = Image::mono8(Header::new(Time { sec: 9, nanosec: 5 }, "grabber"), 300, 300, grey.clone());
    img.encoding = "bgr8".into();
    img.step = 900;
    img.data = grey.iter().flat_map(|&v| [v, v, v]).collect();
    let got = tokio::time::timeout(Duration::from_secs(30), async {
        loop {
            pub_.publish(img.clone()).unwrap();
            if let Ok(m) = tokio::time::timeout(Duration::from_millis(300), sub.recv()).await {
                return m;
            }
        }
    })
    .await
    .expect("a relayed image within 30 s");
    let want = process(&Frame::from_mono8(&grey, 300, 300, [0.25, 0.25]).unwrap(), &Params::default()).unwrap();
    assert_eq!((got.header.stamp, got.width, got.data.len()), (Time { sec: 9, nanosec: 5 }, 150, 150 * 150));
    let diff = got.data.iter().zip(&want).map(|(a, b)| (*a as i32 - *b as i32).abs()).max().unwrap();
    assert!(diff <= 1, "grey from bgr8 within one level: {diff}");
    Command::new("kill").args(["-INT", &node.0.id().to_string()]).status().unwrap();
    assert!(node.0.wait().unwrap().success());
}
