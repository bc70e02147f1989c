//! The node logic over channels (no DDS): good frames come out with the same stamp, bad
//! frames are dropped with a reason and never stop the node.

use confidence_map::node::{ConfidenceNode, Output};
use confidence_map::{Params, confidence_map};
use sononav_msgs::builtin_interfaces::Time;
use sononav_msgs::node::{Channel, run_map};
use sononav_msgs::sensor_msgs::Image;
use sononav_msgs::std_msgs::Header;
use std::collections::VecDeque;

type ChannelIo = Channel<Image, Output>;

fn frame(ns: i64, w: u32, h: u32) -> Image {
    let data = (0..w * h).map(|i| ((i * 37 + ns as u32) % 256) as u8).collect();
    Image::mono8(Header::new(Time::from_nanos(ns), "probe"), w, h, data)
}

#[tokio::test(flavor = "current_thread")]
async fn good_frames_pass_bad_frames_are_dropped_with_a_reason() {
    let mut bad_encoding = frame(2, 20, 20);
    bad_encoding.encoding = "rgb8".into();
    let mut short = frame(3, 20, 20);
    short.data.truncate(100);
    let one_row = frame(4, 20, 1);
    let empty =
        Image { header: Header::new(Time::from_nanos(5), "probe"), encoding: "mono8".into(), ..Default::default() };
    let mut mono16 = frame(7, 10, 12);
    mono16.encoding = "mono16".into();
    mono16.step = 20;
    mono16.data = (0..120u16).flat_map(|v| (v * 300).to_le_bytes()).collect();
    let input = VecDeque::from(vec![frame(1, 20, 20), bad_encoding, short, one_row, empty, frame(6, 30, 24), mono16]);
    let mut io = ChannelIo::new(input);
    let mut node = ConfidenceNode::new(Params::default()).unwrap();
    run_map(&mut io, |img| node.process(img)).await;

    let stamps: Vec<i64> = io.out.iter().map(|o| o.confidence.header.stamp.to_nanos()).collect();
    assert_eq!(stamps, [1, 6, 7]);
    let dropped: Vec<i64> = io.drops.iter().map(|d| d.0).collect();
    assert_eq!(dropped, [2, 3, 4, 5]);
    assert!(io.drops[0].1.contains("rgb8"), "{}", io.drops[0].1);
    assert!(io.drops[1].1.contains("needs 400"), "{}", io.drops[1].1);
    assert!(io.drops[2].1.contains("at least 2 rows"), "{}", io.drops[2].1);
    assert!(io.drops[3].1.contains("empty"), "{}", io.drops[3].1);

    // The published map is the core's map of the same pixels, as 32FC1.
    let o = &io.out[1];
    assert_eq!((o.confidence.encoding.as_str(), o.confidence.width, o.confidence.height), ("32FC1", 30, 24));
    let src = frame(6, 30, 24);
    let expected = confidence_map(&src.data, 24, 30, &Params::default()).unwrap();
    let got: Vec<f32> =
        o.confidence.data.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect();
    assert!(got.iter().zip(&expected).all(|(a, b)| (*a as f64 - b).abs() < 1e-6));
    assert_eq!(o.roi.header, src.header);
}

#[test]
fn invalid_parameters_are_rejected_up_front() {
    assert!(ConfidenceNode::new(Params { alpha: f64::NAN, ..Params::default() }).is_err());
    assert!(ConfidenceNode::new(Params { gamma: -1.0, ..Params::default() }).is_err());
}

#[tokio::test(flavor = "current_thread")]
async fn fast_mode_and_size_changes() {
    let input = VecDeque::from(vec![frame(1, 40, 30), frame(2, 24, 20), frame(3, 40, 30)]);
    let mut io = ChannelIo::new(input);
    let mut node = ConfidenceNode::with_downsample(Params::default(), 2).unwrap();
    run_map(&mut io, |img| node.process(img)).await;
    assert!(io.drops.is_empty(), "{:?}", io.drops);
    let sizes: Vec<(u32, u32)> = io.out.iter().map(|o| (o.confidence.width, o.confidence.height)).collect();
    assert_eq!(sizes, [(40, 30), (24, 20), (40, 30)]);
    assert!(ConfidenceNode::with_downsample(Params::default(), 0).is_err());
}
