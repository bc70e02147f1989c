//! Bags against a third-party writer's file, round trips, and damaged files.

use sononav_bag::{BagWriter, qos_yaml, read, read_bytes, summarize};
use sononav_msgs::builtin_interfaces::Time;
use sononav_msgs::geometry_msgs::PoseStamped;
use sononav_msgs::sensor_msgs::Image;
use sononav_msgs::std_msgs::Header;
use sononav_msgs::testdata;

#[test]
fn third_party_bag_reads_completely() {
    let Some(dir) = testdata::shared("ros2/spine_phantom_tracked_3frames_bag") else { return };
    let r = read(&dir).unwrap();
    assert!(r.damage.is_none(), "{:?}", r.damage);
    let images: Vec<Image> =
        r.messages.iter().filter(|m| m.topic == "/us/image").map(|m| m.decode().unwrap()).collect();
    let poses: Vec<PoseStamped> =
        r.messages.iter().filter(|m| m.topic == "/us/probe_to_tracker").map(|m| m.decode().unwrap()).collect();
    assert_eq!(images.len(), 3);
    assert_eq!(poses.len(), 3);
    for img in &images {
        assert_eq!((img.width, img.height, img.encoding.as_str()), (820, 616, "mono8"));
        assert!(img.validate().is_ok());
        assert!(img.data.iter().any(|&v| v > 0), "pixels intact (not all zero)");
    }
    for p in &poses {
        assert!(p.pose.is_valid(1e-6), "{p:?}");
    }
    let info = summarize(&r);
    assert_eq!(
        info.iter().map(|t| (t.topic.as_str(), t.count)).collect::<Vec<_>>(),
        [("/us/image", 3), ("/us/probe_to_tracker", 3)]
    );
    assert_eq!(info[0].type_name, "sensor_msgs/msg/Image");
    // The stored schema parses and names every dependency.
    let s = &r.schemas["sensor_msgs/msg/Image"];
    let parsed = sononav_msgs::schema::parse_ros2msg_schema("sensor_msgs/msg/Image", s).unwrap();
    assert!(parsed.contains_key("std_msgs/Header"));
}

fn sample_bag() -> Vec<u8> {
    let mut buf = std::io::Cursor::new(Vec::new());
    let mut w = BagWriter::new(&mut buf, "sample.mcap").unwrap();
    w.add_topic_for::<Image>("/us/image", &qos_yaml(false, 5)).unwrap();
    w.add_topic_for::<PoseStamped>("/probe/pose", &qos_yaml(true, 10)).unwrap();
    for i in 0..50u32 {
        let t = 1_700_000_000_000_000_000u64 + i as u64 * 33_333_333;
        let h = Header::new(Time::from_nanos(t as i64), "probe");
        let data = (0..150 * 150).map(|k| ((k + i * 7) % 256) as u8).collect();
        w.write("/us/image", t, &Image::mono8(h.clone(), 150, 150, data)).unwrap();
        w.write("/probe/pose", t + 1000, &PoseStamped { header: h, ..Default::default() }).unwrap();
    }
    w.finish().unwrap();
    buf.into_inner()
}

#[test]
fn written_bags_read_back_with_order_stamps_and_metadata() {
    let bytes = sample_bag();
    let r = read_bytes(&bytes).unwrap();
    assert!(r.damage.is_none());
    assert_eq!(r.messages.len(), 100);
    for (i, pair) in r.messages.chunks(2).enumerate() {
        let img: Image = pair[0].decode().unwrap();
        assert_eq!(img.data[0], ((i * 7) % 256) as u8);
        assert_eq!(pair[0].log_time_ns, img.header.stamp.to_nanos() as u64);
        assert_eq!(pair[1].topic, "/probe/pose");
    }
    let info = summarize(&r);
    assert!((info[1].frequency_hz() - 30.0).abs() < 0.01, "{}", info[1].frequency_hz());
    assert_eq!(r.schemas["sensor_msgs/msg/Image"], <Image as sononav_msgs::RosMessage>::schema_text());
    // The rosbag2 metadata record and profile are present.
    let text = String::from_utf8_lossy(&bytes);
    assert!(text.contains("rosbag2_bagfile_information") && text.contains("ros2"));
}

#[test]
fn truncated_and_corrupted_bags_deliver_the_intact_prefix_and_say_why() {
    let bytes = sample_bag();
    let full = read_bytes(&bytes).unwrap().messages;
    let mut x = 0x2545_f491_4f6c_dd1du64;
    for _ in 0..40 {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        let cut = 8 + (x % (bytes.len() as u64 - 8)) as usize;
        match read_bytes(&bytes[..cut]) {
            Ok(r) => {
                assert!(r.damage.is_some() || r.messages.len() == full.len(), "cut {cut}: damage not reported");
                assert_eq!(r.messages[..], full[..r.messages.len()], "cut {cut}: a delivered message differs");
            }
            Err(e) => assert!(!e.to_string().is_empty()),
        }
    }
    // Flip bytes in the middle of the data section (inside a compressed chunk).
    let mut bad = bytes.clone();
    let mid = bad.len() / 2;
    for b in &mut bad[mid..mid + 64] {
        *b ^= 0xa5;
    }
    let r = read_bytes(&bad).unwrap();
    assert!(r.damage.is_some(), "corruption must be reported");
    assert_eq!(r.messages[..], full[..r.messages.len()]);
    assert!(
        read(std::path::Path::new("/nonexistent/bag.mcap")).unwrap_err().to_string().contains("/nonexistent/bag.mcap")
    );
}

#[test]
fn a_third_party_mcap_reader_decodes_every_message_with_our_schemas() {
    let py = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../.venv/bin/python");
    let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../launch_scripts/mcap_peer_read.py");
    let has_peer = std::process::Command::new(&py)
        .args(["-c", "import mcap, mcap_ros2"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !has_peer {
        let msg = "python packages mcap + mcap-ros2-support not in .venv (launch_scripts/setup.sh installs them)";
        assert!(std::env::var_os("CI").is_none(), "{msg}");
        eprintln!("SKIPPED: {msg}");
        return;
    }
    let path = std::env::temp_dir().join(format!("sononav-peer-{}.mcap", std::process::id()));
    std::fs::write(&path, sample_bag()).unwrap();
    let out = std::process::Command::new(&py).arg(&script).arg(&path).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("profile ros2"), "{text}");
    assert!(text.contains("metadata rosbag2 ['serialized_metadata']"), "{text}");
    let msgs: Vec<&str> = text.lines().filter(|l| l.starts_with("msg ")).collect();
    assert_eq!(msgs.len(), 100, "{text}");
    let ours = read_bytes(&sample_bag()).unwrap().messages;
    for (line, m) in msgs.iter().zip(&ours) {
        let f: Vec<&str> = line.split(' ').collect();
        assert_eq!(f[1], m.topic);
        assert_eq!(f[3].parse::<u64>().unwrap(), m.log_time_ns);
        if m.topic == "/us/image" {
            let img: Image = m.decode().unwrap();
            assert_eq!(f[4].parse::<i64>().unwrap(), img.header.stamp.to_nanos());
            assert_eq!(f[6], "150x150");
            let sum: u64 = img.data.iter().map(|&v| v as u64).sum();
            assert_eq!(f[8].parse::<u64>().unwrap(), sum % 65536);
        }
    }
    let _ = std::fs::remove_file(path);
}
