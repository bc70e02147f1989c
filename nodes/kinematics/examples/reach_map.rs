//! Where the iiwa 7 R800 with the probe can stand the probe upright (pointing down), from
//! the simulated robot's seed configuration, and how far the probe turns about its axis from
//! one configuration before joint A7 meets its limit.
//!
//! `cargo run --release -p sononav-kinematics --example reach_map`
//!
//! Prints a map per skin height (x 0.30–0.70 m from the base, y −0.15…0.15 m; `#` reachable,
//! `-` not) and the turn limits at (0.45, 0, 0.115) m. The v2 patients lie at x 0.35–0.525 m
//! (`sim_probe::v2::ORIGIN_MM`): their strip nearest the base is out of reach.

use sononav_kinematics::geom::cross;
use sononav_kinematics::{Chain, IkParams, Mat3, Pose};

/// The seed of `sim_probe::robot::PROBE_DOWN_SEED` (that crate is not a dependency here).
const SEED: [f64; 7] = [0.0, 0.7, 0.0, -1.5, 0.0, 0.95, 0.0];

fn upright(x: f64, y: f64, z: f64, yaw: f64) -> Pose {
    let (s, c) = yaw.sin_cos();
    let (py, pz) = ([-s, c, 0.0], [0.0, 0.0, -1.0]);
    Pose::new(Mat3::from_columns(cross(py, pz), py, pz), [x, y, z])
}

fn main() {
    let chain = Chain::iiwa7_probe();
    let ik = IkParams::default();
    for z in [0.09, 0.115, 0.14] {
        println!("skin height {z} m: rows x = 0.30…0.70 m, columns y = −0.15…0.15 m (# reachable upright, yaw 0)");
        for i in 0..=16 {
            let x = 0.30 + i as f64 * 0.025;
            let row: String = (0..=12)
                .map(|j| {
                    if chain.ik(&upright(x, -0.15 + j as f64 * 0.025, z, 0.0), &SEED, &ik).is_ok() { '#' } else { '-' }
                })
                .collect();
            println!("  x {x:.3}: {row}");
        }
    }
    let (x, y, z) = (0.45, 0.0, 0.115);
    let q0 = chain.ik(&upright(x, y, z, 0.0), &SEED, &ik).expect("the patient's centre is reachable");
    for dir in [1.0, -1.0] {
        let mut q = q0;
        for k in 1..=36 {
            let yaw = dir * (k as f64 * 10.0).to_radians();
            match chain.ik(&upright(x, y, z, yaw), &q, &ik) {
                Ok(s) => q = s,
                Err(e) => {
                    println!(
                        "turning {}: fails at {:.0}° ({e}); A7 at {:.1}°",
                        if dir > 0.0 { "left" } else { "right" },
                        yaw.to_degrees(),
                        q[6].to_degrees()
                    );
                    break;
                }
            }
        }
    }
}
