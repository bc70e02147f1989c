//! The shipped iiwa7 + probe chain against the published numbers, FK against hand-computed
//! transforms, the Jacobian against finite differences, and IK round trips.

use sononav_kinematics::chain::rotation_error;
use sononav_kinematics::geom::{norm, sub};
use sononav_kinematics::{Chain, IkParams, Joints, Mat3, Pose};

fn chain() -> Chain {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../urdf/iiwa7_probe.urdf");
    Chain::from_urdf_file(&path, "lbr_link_0", "lbr_link_ee", "probe").unwrap()
}

#[test]
fn chain_matches_the_published_iiwa7_numbers() {
    let c = chain();
    assert_eq!(c, Chain::iiwa7_probe());
    let names: Vec<&str> = c.joints.iter().map(|j| j.name.as_str()).collect();
    assert_eq!(names, ["lbr_A1", "lbr_A2", "lbr_A3", "lbr_A4", "lbr_A5", "lbr_A6", "lbr_A7"]);
    let pos_deg = [170.0, 120.0, 170.0, 120.0, 170.0, 120.0, 175.0];
    let vel_deg = [98.0, 98.0, 100.0, 130.0, 140.0, 180.0, 180.0];
    for (j, (p, v)) in c.joints.iter().zip(pos_deg.iter().zip(vel_deg)) {
        assert!((j.upper.to_degrees() - p).abs() < 1e-3 && (j.lower.to_degrees() + p).abs() < 1e-3, "{}", j.name);
        assert!((j.velocity.to_degrees() - v).abs() < 1e-3, "{}", j.name);
    }
    // Flange 0.035 m past link 7; the default probe calibration 0.125 m along the flange axis.
    assert_eq!(c.flange.translation, [0.0, 0.0, 0.035]);
    assert_eq!(c.calibration, Pose::new(Mat3::IDENTITY, [0.0, 0.0, 0.125]));
    // Bad URDFs and chains are clear errors.
    assert!(Chain::from_urdf_str("<robot name='x'/>", "lbr_link_0", "lbr_link_ee", "probe").is_err());
    assert!(
        Chain::from_urdf_file(std::path::Path::new("/nonexistent.urdf"), "a", "b", "c")
            .unwrap_err()
            .to_string()
            .contains("/nonexistent.urdf")
    );
}

fn close(a: &Pose, b: &Pose, tol_m: f64, tol_rad: f64) -> bool {
    let (d, t) = a.distance(b);
    d <= tol_m && t <= tol_rad
}

#[test]
fn forward_kinematics_equals_hand_computed_transforms() {
    let c = chain();
    // All zeros: the arm stands straight up; link offsets in y cancel to −0.2 mm.
    let z = c.fk_flange(&[0.0; 7]);
    assert!(close(&z, &Pose::new(Mat3::IDENTITY, [0.0, -0.0002, 1.2664]), 1e-9, 1e-9), "{z:?}");
    assert!((z.translation[2] - 1.266).abs() < 1e-3);
    assert!(close(&c.fk(&[0.0; 7]), &Pose::new(Mat3::IDENTITY, [0.0, -0.0002, 1.3914]), 1e-9, 1e-9));
    // A2 = +90°: everything above the shoulder (0.3405 m) swings about +y onto +x.
    let r = Mat3::from_axis_angle([0.0, 1.0, 0.0], std::f64::consts::FRAC_PI_2);
    let q: Joints = [0.0, std::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0, 0.0, 0.0];
    let want = Pose::new(r, [1.2664 - 0.3405, -0.0002, 0.3405]);
    assert!(close(&c.fk_flange(&q), &want, 1e-9, 1e-9), "{:?}", c.fk_flange(&q));
    // A1 = +90°: the whole arm turns about z; A7 turns only the flange about its axis.
    let q: Joints = [std::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.3];
    let want =
        Pose::new(Mat3::from_axis_angle([0.0, 0.0, 1.0], std::f64::consts::FRAC_PI_2 + 0.3), [0.0002, 0.0, 1.2664]);
    assert!(close(&c.fk_flange(&q), &want, 1e-9, 1e-9), "{:?}", c.fk_flange(&q));
    // A4 = −90° (axis −y) folds the forearm towards +x at the elbow (0.3405 + 0.4 m).
    let q: Joints = [0.0, 0.0, 0.0, -std::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0];
    let elbow = 0.1475 + 0.193 + 0.1745 + 0.2255;
    let want = Pose::new(
        Mat3::from_axis_angle([0.0, 1.0, 0.0], std::f64::consts::FRAC_PI_2),
        [1.2664 - elbow, -0.0002, elbow],
    );
    assert!(close(&c.fk_flange(&q), &want, 1e-9, 1e-9), "{:?}", c.fk_flange(&q));
}

struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn joints(&mut self, c: &Chain, margin: f64) -> Joints {
        std::array::from_fn(|i| {
            let (lo, hi) = (c.joints[i].lower * margin, c.joints[i].upper * margin);
            lo + (hi - lo) * self.next()
        })
    }
}

#[test]
fn jacobian_matches_finite_differences() {
    let c = chain();
    let mut rng = Lcg(1);
    for _ in 0..50 {
        let q = rng.joints(&c, 0.9);
        let j = c.jacobian(&q);
        let p0 = c.fk(&q);
        for k in 0..7 {
            let mut dq = q;
            dq[k] += 1e-7;
            let p1 = c.fk(&dq);
            let v = sub(p1.translation, p0.translation);
            let w = rotation_error(&p1.rotation, &p0.rotation);
            for r in 0..3 {
                assert!((v[r] / 1e-7 - j[r][k]).abs() < 1e-5, "linear {r},{k}");
                assert!((w[r] / 1e-7 - j[r + 3][k]).abs() < 1e-5, "angular {r},{k}");
            }
        }
    }
}

#[test]
fn ik_round_trip_on_1000_random_reachable_poses() {
    let c = chain();
    let mut rng = Lcg(7);
    let p = IkParams::default();
    let (mut worst_m, mut worst_rad) = (0.0f64, 0.0f64);
    for _ in 0..1000 {
        let q = rng.joints(&c, 0.85);
        let target = c.fk(&q);
        // Seeded from "measured" joints near the answer, as the node does.
        let seed: Joints = std::array::from_fn(|i| q[i] + 0.3 * (rng.next() - 0.5));
        let sol = c.ik(&target, &seed, &p).unwrap_or_else(|e| panic!("{e} for q {q:?}"));
        assert!(c.within_limits(&sol));
        let (d, th) = c.fk(&sol).distance(&target);
        worst_m = worst_m.max(d);
        worst_rad = worst_rad.max(th);
    }
    assert!(worst_m <= 1e-4 && worst_rad <= 0.1f64.to_radians(), "worst {worst_m} m, {worst_rad} rad");
    // Unreachable and non-finite targets are errors, not panics.
    let far = Pose::new(Mat3::IDENTITY, [3.0, 0.0, 0.0]);
    assert!(c.ik(&far, &[0.0, 0.5, 0.0, -1.0, 0.0, 0.5, 0.0], &p).is_err());
    let nan = Pose::new(Mat3::IDENTITY, [f64::NAN, 0.0, 0.0]);
    assert!(c.ik(&nan, &[0.0; 7], &p).is_err());
    assert!(norm([worst_m, 0.0, 0.0]) < 1.0);
}

#[test]
fn the_tf_tree_composes_to_forward_kinematics() {
    let c = chain();
    let q = [0.3, -0.7, 0.2, 1.1, -0.4, 0.9, -1.3];
    let moving = c.joint_transforms(&q);
    let fixed = c.static_transforms();
    assert_eq!(moving[0].0, "lbr_link_0");
    assert_eq!(moving.last().unwrap().1, "lbr_link_7");
    assert_eq!((fixed[1].0.as_str(), fixed[1].1.as_str()), ("lbr_link_ee", "probe"));
    // Parent/child names chain up, and the product is the probe's FK.
    let all: Vec<_> = moving.iter().chain(&fixed).collect();
    for w in all.windows(2) {
        assert_eq!(w[0].1, w[1].0);
    }
    let p = all.iter().fold(sononav_kinematics::geom::Pose::IDENTITY, |t, (_, _, x)| t.compose(x));
    let (d, a) = p.distance(&c.fk(&q));
    assert!(d < 1e-12 && a < 1e-9, "{d} m, {a} rad");
}
