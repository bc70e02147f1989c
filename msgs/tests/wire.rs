//! Wire invariants over random inputs, big-endian payloads and malformed bytes.

use proptest::prelude::*;
use sononav_msgs::builtin_interfaces::Time;
use sononav_msgs::geometry_msgs::*;
use sononav_msgs::lbr_fri_idl::*;
use sononav_msgs::sensor_msgs::{Image, JointState};
use sononav_msgs::sononav_msgs::*;
use sononav_msgs::std_msgs::Header;
use sononav_msgs::{CdrError, RosMessage, decode, encode, schema};

fn header_strategy() -> impl Strategy<Value = Header> {
    (any::<i32>(), 0u32..1_000_000_000, "[a-z_/]{0,12}")
        .prop_map(|(sec, nanosec, f)| Header::new(Time { sec, nanosec }, f))
}

proptest! {
    #[test]
    fn image_round_trips(h in header_strategy(), w in 1u32..40, hgt in 1u32..40, seed in any::<u8>()) {
        let data: Vec<u8> = (0..w * hgt).map(|i| (i as u8).wrapping_mul(31).wrapping_add(seed)).collect();
        let img = Image::mono8(h, w, hgt, data);
        let bytes = encode(&img).unwrap();
        // Header (4) + stamp (8) + string + dims + encoding + flags + data: data is the tail.
        prop_assert_eq!(&bytes[bytes.len() - img.data.len()..], &img.data[..]);
        prop_assert_eq!(decode::<Image>(&bytes).unwrap(), img);
    }

    #[test]
    fn joint_state_and_lbr_round_trip(h in header_strategy(), q in proptest::array::uniform7(-3.0f64..3.0), v in proptest::collection::vec(-1e3f64..1e3, 0..8)) {
        let js = JointState { header: h, name: (0..7).map(|i| format!("lbr_A{}", i + 1)).collect(), position: q.to_vec(), velocity: v, effort: vec![] };
        prop_assert_eq!(decode::<JointState>(&encode(&js).unwrap()).unwrap(), js);
        let st = LBRState { sample_time: 0.002, measured_joint_position: q, ipo_joint_position: q, time_stamp_sec: 7, ..Default::default() };
        prop_assert_eq!(decode::<LBRState>(&encode(&st).unwrap()).unwrap(), st);
        let cmd = LBRWrenchCommand { joint_position: q, wrench: [0.0, 0.0, 5.0, 0.0, 0.0, 0.0] };
        let bytes = encode(&cmd).unwrap();
        prop_assert_eq!(bytes.len(), 4 + 13 * 8); // fixed arrays: no length prefixes
        prop_assert_eq!(decode::<LBRWrenchCommand>(&bytes).unwrap(), cmd);
    }

    #[test]
    fn tf_messages_round_trip(h in header_strategy(), n in 0usize..9, x in -2.0f64..2.0) {
        let t = |k: usize| TransformStamped {
            header: h.clone(),
            child_frame_id: format!("lbr_link_{k}"),
            transform: Transform { translation: Vector3 { x, y: k as f64, z: -x }, rotation: Quaternion { x: 0.0, y: 0.0, z: 0.6, w: 0.8 } },
        };
        let m = sononav_msgs::tf2_msgs::TFMessage { transforms: (0..n).map(t).collect() };
        prop_assert_eq!(decode::<sononav_msgs::tf2_msgs::TFMessage>(&encode(&m).unwrap()).unwrap(), m);
    }

    #[test]
    fn marker_arrays_round_trip(h in header_strategy(), n in 0usize..5, k in 0usize..6) {
        use sononav_msgs::visualization_msgs::{Marker, MarkerArray};
        let m = |i: usize| Marker {
            header: h.clone(),
            ns: "scan".into(),
            id: i as i32,
            r#type: Marker::LINE_STRIP,
            points: (0..k).map(|j| Point { x: j as f64, y: 0.5, z: -1.0 }).collect(),
            text: "x".repeat(i),
            ..Default::default()
        };
        let a = MarkerArray { markers: (0..n).map(m).collect() };
        prop_assert_eq!(decode::<MarkerArray>(&encode(&a).unwrap()).unwrap(), a);
    }

    #[test]
    fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..200)) {
        let _ = decode::<Image>(&bytes);
        let _ = decode::<JointState>(&bytes);
        let _ = decode::<ScanStatus>(&bytes);
        let _ = decode::<AcquireViewFeedback>(&bytes);
        let _ = decode::<sononav_msgs::tf2_msgs::TFMessage>(&bytes);
        let _ = decode::<sononav_msgs::visualization_msgs::MarkerArray>(&bytes);
    }
}

#[test]
fn big_endian_payload_decodes() {
    // Header{stamp 1 s + 2 ns, "probe"} hand-encoded big endian.
    let be = [0, 0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 2, 0, 0, 0, 6, b'p', b'r', b'o', b'b', b'e', 0];
    let h: Header = decode(&be).unwrap();
    assert_eq!(h, Header::new(Time { sec: 1, nanosec: 2 }, "probe"));
}

#[test]
fn malformed_payloads_give_clear_errors() {
    assert!(matches!(decode::<Header>(&[0, 1]), Err(CdrError::TooShort(2))));
    let pl = [0, 3, 0, 0, 0, 0, 0, 0];
    assert!(matches!(decode::<Header>(&pl), Err(CdrError::Encapsulation(3))));
    // A PoseStamped payload read as a Header leaves many bytes: flagged, not silently accepted.
    let ps = encode(&PoseStamped::default()).unwrap();
    let err = decode::<Header>(&ps).unwrap_err();
    assert!(matches!(err, CdrError::TrailingBytes { .. }), "{err}");
    assert!(err.to_string().contains("wrong type"), "{err}");
    // A string length running past the end.
    let mut bad = encode(&Header::new(Time::ZERO, "probe")).unwrap();
    bad[12] = 0xff;
    assert!(decode::<Header>(&bad).unwrap_err().to_string().contains("malformed CDR body"));
}

#[test]
fn type_names_follow_ros2_conventions() {
    assert_eq!(Image::type_name(), "sensor_msgs/msg/Image");
    assert_eq!(Image::dds_type_name(), "sensor_msgs::msg::dds_::Image_");
    assert_eq!(LBRWrenchCommand::dds_type_name(), "lbr_fri_idl::msg::dds_::LBRWrenchCommand_");
    assert_eq!(AcquireViewGoal::type_name(), "sononav_msgs/action/AcquireView_Goal");
    assert_eq!(AcquireViewGoal::dds_type_name(), "sononav_msgs::action::dds_::AcquireView_Goal_");
}

#[test]
fn every_known_type_has_a_complete_schema() {
    for name in schema::known_types() {
        let text = schema::ros2msg_schema(&name).unwrap_or_else(|e| panic!("{name}: {e}"));
        // Every dependency named anywhere in the text has its own section.
        let parsed = schema::parse_ros2msg_schema(&name, &text).unwrap();
        for (owner, def) in &parsed {
            for dep in schema::dependencies(owner, def).unwrap() {
                assert!(parsed.contains_key(&dep), "{name}: {owner} needs {dep}, which has no section");
            }
        }
    }
    let ss = ScanStatus::schema_text();
    assert!(ss.starts_with("# State of the dual-agent coordinator."));
    assert!(ss.contains("\nMSG: geometry_msgs/Pose\n") && ss.contains("\nMSG: builtin_interfaces/Time\n"));
    let fb = AcquireViewFeedback::schema_text();
    assert!(fb.starts_with("uint32 step\n"), "{fb}");
    assert!(fb.contains("MSG: geometry_msgs/PoseStamped"));
}

#[test]
fn schema_errors_are_clear() {
    assert!(matches!(schema::ros2msg_schema("nope/Missing"), Err(schema::SchemaError::Unknown(_))));
    assert!(schema::ros2msg_schema("not a type").is_err());
    let deps = schema::dependencies("pkg/T", "Foo[] a\nother_pkg/msg/Bar b # c\nstring<=5 s\nuint8 X=3\n").unwrap();
    assert_eq!(deps.into_iter().collect::<Vec<_>>(), ["other_pkg/Bar", "pkg/Foo"]);
    assert!(schema::parse_ros2msg_schema("a/B", "x\n====\nnot a header\n").is_err());
}

#[test]
fn image_validation() {
    let ok = Image::mono8(Header::default(), 4, 3, vec![0; 12]);
    assert!(ok.validate().is_ok());
    assert_eq!(ok.mono8_pixels().unwrap().len(), 12);
    let mut short = ok.clone();
    short.data.truncate(11);
    assert!(short.validate().unwrap_err().to_string().contains("needs 12"));
    let f = Image::float32(Header::default(), 2, 2, &[0.0, 1.0, 0.5, 0.25]);
    assert!(f.validate().is_ok());
    assert!(f.mono8_pixels().unwrap_err().to_string().contains("32FC1"));
    let empty = Image::mono8(Header::default(), 0, 0, vec![]);
    assert!(empty.validate().is_err());
}
