//! Synthetic B-mode images for the sweep tests of `levels` and `midline`: an upright probe
//! over flat skin (z = 0) and a bone surface whose depth is given per point of the table.

use scan_model::Pose;
use scan_model::geom::{Mat3, cross};

/// Image side (pixels) and pixel size (m), as the simulated probe's.
pub const W: usize = 150;
pub const PX: f64 = 0.0005;

/// The probe upright at (x, y) m with its array turned `yaw` rad from world +y.
pub fn probe(x: f64, y: f64, yaw: f64) -> Pose {
    let (s, c) = yaw.sin_cos();
    let py = [-s, c, 0.0];
    let pz = [0.0, 0.0, -1.0];
    Pose::new(Mat3::from_columns(cross(py, pz), py, pz), [x, y, 0.0])
}

/// The image of probe `p` over a bone at `depth(x, y)` mm (world mm; None: no bone): tissue
/// with a fixed texture, a bright echo at the bone and a shadow under it.
pub fn image_over(p: &Pose, depth: impl Fn(f64, f64) -> Option<f64>) -> Vec<u8> {
    let mut img = vec![0u8; W * W];
    for c in 0..W {
        let w = p.transform_point([0.0, (c as f64 - (W as f64 - 1.0) / 2.0) * PX, 0.0]);
        let bone = depth(w[0] * 1000.0, w[1] * 1000.0).map(|d| (d / (PX * 1000.0)) as usize);
        for r in 0..W {
            let tex = ((r * 7919 + c * 104_729) % 41) as u8;
            img[r * W + c] = match bone {
                Some(b) if r >= b && r < b + 3 => 230,
                Some(b) if r >= b + 3 => 10 + tex / 4,
                _ => 70 + tex,
            };
        }
    }
    img
}

/// A spine along world +y with its midline at x = 0 (mm): spinous processes 6 mm wide and 18
/// mm deep, laminae 40 mm deep to 30 mm either side (no sacrum, so no level map).
pub fn spine_depth(x: f64, y: f64) -> Option<f64> {
    if x.abs() <= 3.0 && y.rem_euclid(35.0) < 20.0 {
        Some(18.0)
    } else if x.abs() <= 30.0 {
        Some(40.0)
    } else {
        None
    }
}

/// A curved back, 20 × 30 cm: z = 0.1 + 0.02·cos(x / 6 cm) (metres).
pub fn curved_back() -> scan_model::ProbeKinematics {
    let (nx, ny, dx) = (101, 151, 0.002);
    let heights = (0..ny).flat_map(|_| (0..nx).map(move |i| 0.1 + 0.02 * ((i as f64 * dx - 0.1) / 0.06).cos()));
    scan_model::ProbeKinematics::new(scan_model::SkinMap {
        x0: 0.0,
        y0: 0.0,
        dx,
        dy: dx,
        nx,
        ny,
        heights: heights.collect(),
    })
}
