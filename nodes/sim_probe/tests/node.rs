//! The sim_probe node logic over channels: ticks publish stamped images and poses; targets
//! move the probe onto the skin; bad targets are refused and reported, and the probe stays.

use sim_probe::node::{Event, Io, Output, SimProbe, TargetError, run, to_msg};
use sim_probe::phantom::{Phantom, PhantomSize, PhantomSpec};
use sim_probe::{ImagingParams, Mat3, Pose, ProbeKinematics, Slicer, StdView};
use sononav_msgs::builtin_interfaces::Time;
use sononav_msgs::geometry_msgs::PoseStamped;
use sononav_msgs::std_msgs::Header;

struct ChannelIo {
    events: std::vec::IntoIter<Event>,
    out: Vec<Output>,
    rejected: Vec<TargetError>,
}

impl Io for ChannelIo {
    async fn next(&mut self) -> Option<Event> {
        self.events.next()
    }
    fn publish(&mut self, out: Output) {
        self.out.push(out);
    }
    fn rejected(&mut self, err: &TargetError) {
        self.rejected.push(err.clone());
    }
}

fn target(p: &Pose, frame: &str) -> PoseStamped {
    PoseStamped { header: Header { stamp: Time::from_nanos(5), frame_id: frame.into() }, pose: to_msg(p) }
}

#[tokio::test]
async fn ticks_targets_and_refusals() {
    let ph = Phantom::generate(&PhantomSpec { size: PhantomSize::Small, ..Default::default() }).unwrap();
    let kin = ProbeKinematics::new(ph.skin.clone());
    let params = ImagingParams::default();
    let reference = Slicer::new(&ph.volume);
    let mut sim = SimProbe::new(Slicer::new(&ph.volume), kin.clone(), params, None);
    let tsp = ph.view(StdView::Tsp);
    // A target above the skin is put on it.
    let mut above = tsp;
    above.translation[2] += 0.05;
    let mut nan = target(&tsp, "lbr_link_0");
    nan.pose.position.x = f64::NAN;
    let tilted =
        Pose::new(Mat3::from_axis_angle([1.0, 0.0, 0.0], 40f64.to_radians()).mul(&tsp.rotation), tsp.translation);
    let events = vec![
        Event::Tick(Time::from_nanos(1_000)),
        Event::Target(target(&above, "lbr_link_0")),
        Event::Tick(Time::from_nanos(2_000)),
        Event::Target(nan),
        Event::Target(target(&tilted, "")),
        Event::Target(target(&ph.view(StdView::Psl), "camera")),
        Event::Tick(Time::from_nanos(3_000)),
    ];
    let mut io = ChannelIo { events: events.into_iter(), out: vec![], rejected: vec![] };
    run(&mut io, &mut sim).await;
    assert_eq!(io.out.len(), 3);
    for (o, t) in io.out.iter().zip([1_000, 2_000, 3_000]) {
        assert_eq!(o.image.header.stamp.to_nanos(), t);
        assert_eq!(o.pose.header.stamp.to_nanos(), t);
        assert_eq!(o.pose.header.frame_id, "lbr_link_0");
        assert_eq!((o.image.width, o.image.height, o.image.encoding.as_str()), (150, 150, "mono8"));
        o.image.validate().unwrap();
    }
    // After the target: exactly the TSP pose (z on the skin) and its image.
    let p = sim_probe::node::from_msg(&io.out[1].pose.pose).unwrap();
    let (d, th) = p.distance(&tsp);
    assert!(d < 1e-9 && th < 1e-6, "{d} {th}");
    assert_eq!(io.out[1].image.data, reference.slice(&tsp, &params));
    // The three bad targets were refused, each for its reason; the probe stayed.
    assert!(matches!(io.rejected[0], TargetError::Pose(_)));
    assert!(matches!(io.rejected[1], TargetError::Tilt(..)));
    assert!(matches!(io.rejected[2], TargetError::Frame(..)));
    assert_eq!(io.out[2].pose.pose, io.out[1].pose.pose);
    assert_eq!(io.out[2].image.data, io.out[1].image.data);
}
