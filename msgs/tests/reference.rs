//! CDR bytes and schema texts against references written by third-party tools
//! (rosbags 0.11.9 for Jazzy; rosbag2's schema texts).

use sononav_msgs::builtin_interfaces::Time;
use sononav_msgs::geometry_msgs::*;
use sononav_msgs::sensor_msgs::{Image, JointState};
use sononav_msgs::std_msgs::Header;
use sononav_msgs::{RosMessage, decode, encode, testdata};
use std::collections::BTreeMap;

/// `Name(...): N bytes` followed by a line of hex bytes.
fn golden() -> Option<BTreeMap<String, Vec<u8>>> {
    let path = testdata::shared("ros2/cdr_golden_rosbags0.11.9_jazzy.txt")?;
    let text = std::fs::read_to_string(path).unwrap();
    let mut out = BTreeMap::new();
    let mut lines = text.lines();
    while let Some(title) = lines.next() {
        let name = title.split('(').next().unwrap().to_string();
        let n: usize = title.rsplit(':').next().unwrap().trim().trim_end_matches(" bytes").parse().unwrap();
        let bytes: Vec<u8> =
            lines.next().unwrap().split_whitespace().map(|h| u8::from_str_radix(h, 16).unwrap()).collect();
        assert_eq!(bytes.len(), n, "{title}");
        out.insert(name, bytes);
    }
    Some(out)
}

fn header() -> Header {
    Header::new(Time { sec: 1, nanosec: 2 }, "probe")
}

fn check<T: RosMessage + PartialEq>(golden: &BTreeMap<String, Vec<u8>>, key: &str, value: T) {
    let reference = &golden[key];
    assert_eq!(&encode(&value).unwrap(), reference, "{key}: encoding differs from the reference");
    assert_eq!(decode::<T>(reference).unwrap(), value, "{key}: decoding the reference");
    // Trailing alignment padding (up to 3 bytes) and non-zero encapsulation options.
    for pad in 1..=3 {
        let mut padded = reference.clone();
        padded.extend(std::iter::repeat_n(0u8, pad));
        padded[3] = pad as u8;
        assert_eq!(decode::<T>(&padded).unwrap(), value, "{key} with {pad} padding bytes");
    }
    let mut opts = reference.clone();
    opts[2] = 0x12;
    opts[3] = 0x34;
    assert_eq!(decode::<T>(&opts).unwrap(), value, "{key} with options 0x1234");
    // Every truncation is an error, never a panic.
    for cut in 0..reference.len() {
        assert!(decode::<T>(&reference[..cut]).is_err(), "{key} truncated to {cut} bytes decoded");
    }
}

#[test]
fn cdr_matches_rosbags_reference_bytes() {
    let Some(g) = golden() else { return };
    check(&g, "Header", header());
    let pose =
        Pose { position: Point { x: 1.0, y: 2.0, z: 3.0 }, orientation: Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 1.0 } };
    check(&g, "PoseStamped", PoseStamped { header: header(), pose });
    let wrench = Wrench { force: Vector3 { x: 0.0, y: 0.0, z: 5.0 }, torque: Vector3::default() };
    check(&g, "WrenchStamped", WrenchStamped { header: header(), wrench });
    check(&g, "Image", Image::mono8(header(), 3, 2, vec![0, 1, 2, 3, 4, 5]));
    let js = JointState { header: header(), name: vec!["A1".into()], position: vec![0.5], ..Default::default() };
    check(&g, "JointState", js);
}

fn schema_file(rel: &str) -> Option<String> {
    Some(std::fs::read_to_string(testdata::shared(&format!("ros2/ros2msg_schemas/{rel}"))?).unwrap())
}

#[test]
fn schema_texts_equal_rosbag2_reference_including_comments() {
    fn check<T: RosMessage>(file: &str) {
        let Some(reference) = schema_file(file) else {
            return;
        };
        let ours = T::schema_text();
        assert_eq!(ours, reference, "schema of {} differs from {file}", T::type_name());
    }
    check::<Image>("sensor_msgs__msg__Image.ros2msg");
    check::<JointState>("sensor_msgs__msg__JointState.ros2msg");
    check::<PoseStamped>("geometry_msgs__msg__PoseStamped.ros2msg");
    check::<WrenchStamped>("geometry_msgs__msg__WrenchStamped.ros2msg");
    check::<TwistStamped>("geometry_msgs__msg__TwistStamped.ros2msg");
    check::<Header>("std_msgs__msg__Header.ros2msg");
}

#[test]
fn schema_parser_reads_reference_texts() {
    let Some(text) = schema_file("geometry_msgs__msg__PoseStamped.ros2msg") else {
        return;
    };
    let map = sononav_msgs::schema::parse_ros2msg_schema("geometry_msgs/msg/PoseStamped", &text).unwrap();
    let keys: Vec<&str> = map.keys().map(String::as_str).collect();
    assert_eq!(
        keys,
        [
            "builtin_interfaces/Time",
            "geometry_msgs/Point",
            "geometry_msgs/Pose",
            "geometry_msgs/PoseStamped",
            "geometry_msgs/Quaternion",
            "std_msgs/Header"
        ]
    );
    for (name, def) in &map {
        assert_eq!(def.trim_end(), sononav_msgs::schema::definition(name).unwrap().trim_end(), "{name}");
    }
}
