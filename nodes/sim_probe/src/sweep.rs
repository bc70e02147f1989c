//! Sweep planning over a patient: a raster of upright probe poses to image it for a
//! reconstruction, and the small steps a robot takes between two poses (the command guard
//! refuses large jumps). Poses in metres (`world_from_probe`), on the skin.

use scan_model::{Pose, ProbeKinematics};

/// A raster of upright transverse poses (array along world x), lanes along y, boustrophedon.
pub fn plan(kin: &ProbeKinematics, x: [f64; 2], y: [f64; 2], lane_m: f64, step_m: f64) -> Vec<Pose> {
    // Lanes at most `lane_m` apart, the outer ones on the region's edges.
    let lanes = (((x[1] - x[0]) / lane_m).ceil() as usize) + 1;
    let n = (((y[1] - y[0]) / step_m).floor() as usize) + 1;
    let mut out = vec![];
    for l in 0..lanes {
        let xl = if lanes == 1 { (x[0] + x[1]) / 2.0 } else { x[0] + l as f64 * (x[1] - x[0]) / (lanes - 1) as f64 };
        for k in 0..n {
            let k = if l % 2 == 0 { k } else { n - 1 - k };
            out.push(kin.upright(xl, y[0] + k as f64 * step_m, -std::f64::consts::FRAC_PI_2));
        }
    }
    out
}

/// Upright poses from `from` to `to` in steps of at most 20 mm and 15° (the command guard
/// refuses large jumps); `to` itself excluded.
pub fn approach(kin: &ProbeKinematics, from: &Pose, to: &Pose) -> Vec<Pose> {
    let yaw = |p: &Pose| {
        let y = p.rotation.apply([0.0, 1.0, 0.0]);
        (-y[0]).atan2(y[1])
    };
    let (y0, y1) = (yaw(from), yaw(to));
    let dyaw = (y1 - y0 + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
    let (d, _) = from.distance(to);
    let n = ((d / 0.02).max(dyaw.abs() / 15f64.to_radians())).ceil() as usize;
    (1..n)
        .map(|k| {
            let t = k as f64 / n as f64;
            let p = [0, 1].map(|a| from.translation[a] + t * (to.translation[a] - from.translation[a]));
            kin.upright(p[0], p[1], y0 + t * dyaw)
        })
        .collect()
}
