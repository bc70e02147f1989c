//! Record → play → record over loopback DDS with `sononav bag record` / `sononav bag play`:
//! a known stream comes back with the same messages, order and stamps, and `bag info`
//! counts agree.

use sononav_bag::BagMessage;
use sononav_integration_tests::{loopback_env, test_image, verify_image, workspace_bin};
use sononav_msgs::builtin_interfaces::Time;
use sononav_msgs::geometry_msgs::{Point, Pose, PoseStamped, Quaternion};
use sononav_msgs::sensor_msgs::Image;
use sononav_msgs::std_msgs::Header;
use sononav_runtime::{DiscoveryConfig, RosArgs, RosNode, qos};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

const DOMAIN: u16 = 67;
const N: usize = 40;

fn recorder(out: &Path) -> Child {
    Command::new(workspace_bin("sononav"))
        .envs(loopback_env(DOMAIN))
        .args(["bag", "record", "-o", out.to_str().unwrap(), "/us/image", "/probe/pose"])
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn stop(child: Child) -> String {
    assert!(Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap().success());
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(out.status.success(), "recorder failed: {err}");
    err
}

fn pose(i: usize) -> PoseStamped {
    PoseStamped {
        header: Header::new(Time { sec: 100 + i as i32, nanosec: 7 }, "lbr_link_0"),
        pose: Pose {
            position: Point { x: i as f64 * 0.001, y: -0.5, z: 0.25 },
            orientation: Quaternion { x: 0.0, y: 1.0, z: 0.0, w: 0.0 },
        },
    }
}

fn by_topic<'a>(msgs: &'a [BagMessage], topic: &str) -> Vec<&'a BagMessage> {
    msgs.iter().filter(|m| m.topic == topic).collect()
}

fn info_counts(path: &Path) -> Vec<String> {
    let o = Command::new(workspace_bin("sononav")).args(["bag", "info", path.to_str().unwrap()]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout)
        .lines()
        .filter(|l| l.contains("Count:"))
        .map(|l| l.split("| Frequency").next().unwrap().to_string())
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn record_play_record_keeps_messages_order_and_stamps() {
    let dir = std::env::temp_dir().join(format!("bag_round_trip_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (a, b) = (dir.join("a.mcap"), dir.join("b.mcap"));

    // 1. A known stream, recorded.
    let rec = recorder(&a);
    let disc = DiscoveryConfig { domain_id: DOMAIN, localhost_only: true };
    let (mut me, _) = RosNode::start_in(&disc, "bag_talker", RosArgs::default(), &()).unwrap();
    let images = me.publisher::<Image>("/us/image", qos::sensor_data()).unwrap();
    let poses = me.publisher::<PoseStamped>("/probe/pose", qos::reliable()).unwrap();
    let t0 = std::time::Instant::now();
    while (images.subscription_count(&me) == 0 || poses.subscription_count(&me) == 0)
        && t0.elapsed() < Duration::from_secs(20)
    {
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    tokio::time::sleep(Duration::from_millis(500)).await;
    for i in 0..N {
        images.publish(test_image(i as u32, 150, 150, Time { sec: 100 + i as i32, nanosec: 7 })).unwrap();
        poses.publish(pose(i)).unwrap();
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    tokio::time::sleep(Duration::from_millis(800)).await;
    stop(rec);
    let ra = sononav_bag::read(&a).unwrap();
    assert!(ra.damage.is_none(), "{:?}", ra.damage);
    let (ia, pa) = (by_topic(&ra.messages, "/us/image"), by_topic(&ra.messages, "/probe/pose"));
    assert_eq!((ia.len(), pa.len()), (N, N), "recorded every message");
    for (i, (im, pm)) in ia.iter().zip(&pa).enumerate() {
        let img: Image = im.decode().unwrap();
        assert_eq!(verify_image(&img), Ok(i as u32), "image {i} intact and in order");
        assert_eq!(pm.decode::<PoseStamped>().unwrap(), pose(i));
    }

    // 2. Played back and recorded again.
    let rec = recorder(&b);
    tokio::time::sleep(Duration::from_millis(1500)).await;
    let play = Command::new(workspace_bin("sononav"))
        .envs(loopback_env(DOMAIN))
        .args(["bag", "play", a.to_str().unwrap(), "--delay", "2"])
        .output()
        .unwrap();
    assert!(play.status.success(), "play: {}", String::from_utf8_lossy(&play.stderr));
    tokio::time::sleep(Duration::from_millis(800)).await;
    stop(rec);
    let rb = sononav_bag::read(&b).unwrap();
    for topic in ["/us/image", "/probe/pose"] {
        let (x, y) = (by_topic(&ra.messages, topic), by_topic(&rb.messages, topic));
        assert_eq!(x.len(), y.len(), "{topic}: count");
        for (p, q) in x.iter().zip(&y) {
            assert_eq!(p.data, q.data, "{topic}: same payload (and so the same header stamp), in order");
        }
        // Original timing: the gaps between messages are kept (within scheduling jitter).
        let span = |v: &[&BagMessage]| (v.last().unwrap().log_time_ns - v[0].log_time_ns) as f64 / 1e9;
        assert!((span(&x) - span(&y)).abs() < 0.5, "{topic}: {} s vs {} s", span(&x), span(&y));
    }
    assert_eq!(info_counts(&a), info_counts(&b));
    assert_eq!(info_counts(&a).len(), 2);

    // 3. Play options: only the poses, remapped, from 1 s in, at twice the speed. The
    // subscriber takes samples as they arrive while play runs (a reader drained only after
    // the writer's process has gone saw nothing here), so play runs on a blocking thread.
    let replayed = me.subscription::<PoseStamped>("/replayed", qos::reliable_depth(N)).unwrap();
    let t_play = std::time::Instant::now();
    let bag_a = a.to_str().unwrap().to_string();
    let play = tokio::task::spawn_blocking(move || {
        Command::new(workspace_bin("sononav"))
            .envs(loopback_env(DOMAIN))
            .args([
                "bag",
                "play",
                &bag_a,
                "--topics",
                "/probe/pose",
                "--remap",
                "/probe/pose:=/replayed",
                "--start-offset",
                "1.0",
                "--rate",
                "2",
                "--delay",
                "6",
            ])
            .output()
            .unwrap()
    });
    tokio::pin!(play);
    let mut got = vec![];
    let mut elapsed = None;
    let linger = tokio::time::sleep(Duration::from_secs(3600));
    tokio::pin!(linger);
    loop {
        tokio::select! {
            p = replayed.recv() => got.push(p),
            out = &mut play, if elapsed.is_none() => {
                let out = out.unwrap();
                assert!(out.status.success(), "play: {}", String::from_utf8_lossy(&out.stderr));
                elapsed = Some(t_play.elapsed().as_secs_f64());
                linger.as_mut().reset(tokio::time::Instant::now() + Duration::from_millis(500));
            }
            _ = &mut linger => break,
        }
    }
    let elapsed = elapsed.unwrap();
    let first = pa[0].log_time_ns;
    let want: Vec<PoseStamped> =
        pa.iter().filter(|m| m.log_time_ns >= first + 1_000_000_000).map(|m| m.decode().unwrap()).collect();
    assert!(!want.is_empty() && want.len() < N);
    assert_eq!(got, want, "the poses after the offset, in order, with their stamps");
    // Recorded span ≈ 2 s at 50 ms; from 1 s in at rate 2 it plays in about 0.5 s (+ the 6 s
    // delay that gives discovery time to match the new topic, + process start-up).
    let span = (pa.last().unwrap().log_time_ns - first) as f64 / 1e9;
    assert!(elapsed < 6.0 + (span - 1.0) / 2.0 + 3.0, "took {elapsed} s for a {span} s bag");
}
