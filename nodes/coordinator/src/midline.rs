//! Finding the spine's midline across a search's end, as a sonographer does before a
//! paramedian view: slide across the back with the probe sagittal; the spinous processes are
//! the shallowest bone (laminae and articular processes lie 15–25 mm deeper, and lateral of
//! them the image shows little bone at all). Beyond the paper (`sononav evaluate --method
//! rl+asr+dl+ml`): a search that ended off its view's line, one side of the spine or off it
//! altogether, is moved back to it and searches once more.
//!
//! Inputs: B-mode images (u8, row = depth) with each probe pose (metres, `world_from_probe`),
//! the patient's cranial direction (world x, y) and which side of the body each view lies
//! on. Output: the midline's lateral offset from the probe (mm, the patient's left positive)
//! and the move (world x, y, m) to the view's line. Everything comes from the images and the
//! robot's own kinematics; the views' offsets from the midline are medians of the training
//! volumes (`cargo run --release -p rl_policy --example midline_probe -- train`).

use crate::levels::{BoneParams, LevelError, LevelPlan, bone_rows, survey_line};
use scan_model::{Pose, StdView};

/// How the lateral sweep runs and where each view lies from the midline.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MidlinePlan {
    /// The sweep covers this far (mm) to either side of the probe …
    pub half_width_mm: f64,
    /// … in steps of this (mm), with the probe sagittal, at these offsets along the spine.
    pub step_mm: f64,
    pub along_mm: [f64; 3],
    /// An offset counts when at least this share of its image columns shows bone …
    pub min_bone_share: f64,
    /// … and its depth is the `depth_quantile` of those columns' bone depths: the tips of
    /// the spinous processes are a few columns of each image.
    pub depth_quantile: f64,
    /// Offsets whose depth is within this (mm) of the shallowest, next to it, make the midline.
    pub plateau_mm: f64,
    /// Each view's line (PSL, PSAP, TSP): mm from the midline towards the view's side.
    pub goal_lateral_mm: [f64; 3],
    /// Which side each view lies on: +1 the patient's left, −1 the right.
    pub side: [f64; 3],
    /// A probe within this (mm) of its view's line is left where it is.
    pub tolerance_mm: f64,
    /// The sweep runs square to the probe's own axis along the spine (its array for PSL /
    /// PSAP, the array's normal for TSP) when that is within this (°) of the patient's cranial
    /// direction, else square to the cranial direction.
    pub max_axis_turn_deg: f64,
    pub bone: BoneParams,
}

impl Default for MidlinePlan {
    fn default() -> Self {
        MidlinePlan {
            half_width_mm: 80.0,
            step_mm: 2.0,
            along_mm: [-10.0, 0.0, 10.0],
            min_bone_share: 0.5,
            depth_quantile: 0.1,
            plateau_mm: 1.5,
            goal_lateral_mm: [9.0, 14.0, 0.0],
            side: [1.0, 1.0, 1.0],
            tolerance_mm: 8.0,
            max_axis_turn_deg: 20.0,
            bone: BoneParams::default(),
        }
    }
}

/// What the sweep found, and the move it asks for.
#[derive(Debug, Clone, PartialEq)]
pub struct MidlineFix {
    /// The midline's offset from the probe (mm, the patient's left positive).
    pub midline_mm: f64,
    /// The probe's offset from its view's line (mm, the patient's left positive).
    pub off_mm: f64,
    /// The move onto the view's line (world x, y, m); zero within `tolerance_mm`.
    pub shift_m: [f64; 2],
    /// Per offset (mm): the share of columns with bone and, where it counts, the depth (mm).
    pub profile: Vec<(f64, f64, Option<f64>)>,
}

/// Sweeps across the spine through the probe's position (`pose`, a search's end for `view`)
/// and finds the midline. `image_at(x, y, yaw)` places the probe upright on the skin there
/// (world m, rad) and returns its pose and a `width × height` image; images of another size,
/// and those whose pose is not where the probe was sent (past the patient's edge), are left
/// out. Errors on a pose that is not finite, or when no offset showed enough bone.
pub fn find_midline(
    view: StdView,
    pose: &Pose,
    cranial: [f64; 2],
    plan: &MidlinePlan,
    (width, height, pixel_m): (usize, usize, f64),
    mut image_at: impl FnMut(f64, f64, f64) -> (Pose, Vec<u8>),
) -> Result<MidlineFix, LevelError> {
    let cn = cranial[0].hypot(cranial[1]);
    if !(pose.is_finite() && cn.is_finite() && cn > 1e-9) {
        return Err(LevelError::BadAxis);
    }
    // The spine's axis at the probe (sagittal for PSL / PSAP, the array's normal for TSP).
    let line = LevelPlan { tsp_lateral_mm: 0.0, ..LevelPlan::default() };
    let (mut axis, origin, mut yaw) = survey_line(view, pose, cranial, &line);
    // A probe turned away from its view (a search that got lost) does not show the spine's
    // axis: then the patient's own cranial direction stands in.
    let c = [cranial[0] / cn, cranial[1] / cn];
    if (axis[0] * c[0] + axis[1] * c[1]).clamp(-1.0, 1.0).acos() > plan.max_axis_turn_deg.to_radians() {
        axis = c;
        yaw = (-c[0]).atan2(c[1]);
    }
    let left = [axis[1], -axis[0]];
    let n = (plan.half_width_mm / plan.step_mm).floor().max(0.0) as i64;
    let mut profile = Vec::with_capacity(2 * n as usize + 1);
    for k in -n..=n {
        let o = k as f64 * plan.step_mm;
        let (mut depths, mut cols) = (Vec::new(), 0usize);
        for a in plan.along_mm {
            let x = origin[0] + (o * left[0] + a * axis[0]) * 1e-3;
            let y = origin[1] + (o * left[1] + a * axis[1]) * 1e-3;
            let (at, img) = image_at(x, y, yaw);
            // Where the probe could not go (the patient's edge), its image is not of (x, y).
            if (at.translation[0] - x).hypot(at.translation[1] - y) > 0.5 * plan.step_mm * 1e-3 {
                continue;
            }
            let Ok(rows) = bone_rows(&img, width, height, pixel_m, &plan.bone) else { continue };
            cols += rows.len();
            depths.extend(rows.iter().flatten().map(|&r| r as f64 * pixel_m * 1e3));
        }
        let share = if cols == 0 { 0.0 } else { depths.len() as f64 / cols as f64 };
        let depth = (share >= plan.min_bone_share).then(|| {
            depths.sort_by(f64::total_cmp);
            depths[((depths.len() - 1) as f64 * plan.depth_quantile).round() as usize]
        });
        profile.push((o, share, depth));
    }
    let (best, shallowest) = profile
        .iter()
        .enumerate()
        .filter_map(|(i, p)| p.2.map(|d| (i, d)))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .ok_or(LevelError::NoMidline)?;
    // The plateau around the shallowest offset: the spinous processes are several mm wide.
    let near = |i: usize| profile[i].2.is_some_and(|d| d <= shallowest + plan.plateau_mm);
    let (mut lo, mut hi) = (best, best);
    while lo > 0 && near(lo - 1) {
        lo -= 1;
    }
    while hi + 1 < profile.len() && near(hi + 1) {
        hi += 1;
    }
    let midline_mm = 0.5 * (profile[lo].0 + profile[hi].0);
    let vi = StdView::ALL.iter().position(|v| *v == view).unwrap_or(0);
    let target = midline_mm + plan.side[vi] * plan.goal_lateral_mm[vi];
    let off_mm = -target;
    let s = if off_mm.abs() > plan.tolerance_mm { target * 1e-3 } else { 0.0 };
    Ok(MidlineFix { midline_mm, off_mm, shift_m: [s * left[0], s * left[1]], profile })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_images::{PX, W, image_over, probe};

    /// A spine along world +y with its midline at x = `mid` (mm): spinous processes 6 mm wide
    /// with their tips 18 mm deep, 20 mm long in every 35; laminae and facets 40 mm deep to
    /// 30 mm either side; beyond, muscle (no bone).
    fn depth_mm(mid: f64, x: f64, y: f64) -> Option<f64> {
        let u = (x - mid).abs();
        if u <= 3.0 && y.rem_euclid(35.0) < 20.0 {
            Some(18.0)
        } else if u <= 30.0 {
            Some(40.0)
        } else {
            None
        }
    }

    fn image(p: &Pose, mid: f64) -> Vec<u8> {
        image_over(p, |x, y| depth_mm(mid, x, y))
    }

    #[test]
    fn the_sweep_finds_the_midline_from_either_side_and_off_the_spine() {
        let plan = MidlinePlan::default();
        let mid = 7.0;
        let at = |x: f64, y: f64, yaw: f64| {
            let p = probe(x, y, yaw);
            (p, image(&p, mid))
        };
        // PSAP lies 14 mm left (+x) of the midline: at 21 mm.
        for x in [21.0, 25.0, 14.0, -6.5, -40.0, 70.0] {
            // Sagittal, facing cranially or caudally: the cranial direction fixes the sides.
            for yaw in [0.0, std::f64::consts::PI] {
                let p = probe(x / 1000.0, 0.004, yaw);
                let f = find_midline(StdView::Psap, &p, [0.0, 1.0], &plan, (W, W, PX), at).unwrap();
                assert!((f.midline_mm - (mid - x)).abs() <= 1.0, "probe at {x} mm: {f:?}");
                assert!((f.off_mm - (x - 21.0)).abs() <= 1.0);
                let moved = x + f.shift_m[0] * 1000.0;
                if (x - 21.0).abs() > plan.tolerance_mm + 1.0 {
                    assert!((moved - 21.0).abs() <= 1.0 && f.shift_m[1].abs() < 1e-12, "{x} → {moved}");
                } else if (x - 21.0).abs() < plan.tolerance_mm - 1.0 {
                    assert_eq!(f.shift_m, [0.0, 0.0], "{x} is within tolerance");
                }
            }
        }
        // A probe turned 60° off the spine sweeps square to the patient's cranial direction.
        let p = probe(0.050, 0.0, 60f64.to_radians());
        let f = find_midline(StdView::Psap, &p, [0.0, 1.0], &plan, (W, W, PX), at).unwrap();
        assert!((f.midline_mm - (mid - 50.0)).abs() <= 1.0 && (f.shift_m[0] * 1000.0 + 29.0).abs() <= 1.0, "{f:?}");
        assert!(f.shift_m[1].abs() < 1e-12);
        // TSP ends transverse (array across the spine): it sweeps along its normal, and its
        // line is the midline itself.
        let p = probe(0.030, 0.0, -std::f64::consts::FRAC_PI_2);
        let f = find_midline(StdView::Tsp, &p, [0.0, 1.0], &plan, (W, W, PX), at).unwrap();
        assert!((f.midline_mm - (mid - 30.0)).abs() <= 1.0 && (f.shift_m[0] * 1000.0 + 23.0).abs() <= 1.0, "{f:?}");
    }

    #[test]
    fn no_bone_wrong_sizes_and_nan_poses_are_errors() {
        let plan = MidlinePlan::default();
        let p = probe(0.0, 0.0, 0.0);
        let flat = |x: f64, y: f64, yaw: f64| (probe(x, y, yaw), (0..W * W).map(|i| 70 + (i % 41) as u8).collect());
        assert_eq!(find_midline(StdView::Psl, &p, [0.0, 1.0], &plan, (W, W, PX), flat), Err(LevelError::NoMidline));
        let short = |x: f64, y: f64, yaw: f64| (probe(x, y, yaw), vec![0u8; W * W - 1]);
        assert_eq!(find_midline(StdView::Psl, &p, [0.0, 1.0], &plan, (W, W, PX), short), Err(LevelError::NoMidline));
        let mut nan = p;
        nan.translation[0] = f64::NAN;
        let at = |x: f64, y: f64, yaw: f64| {
            let q = probe(x, y, yaw);
            (q, image(&q, 0.0))
        };
        assert_eq!(find_midline(StdView::Psl, &nan, [0.0, 1.0], &plan, (W, W, PX), at), Err(LevelError::BadAxis));
        assert_eq!(find_midline(StdView::Psl, &p, [0.0, 0.0], &plan, (W, W, PX), at), Err(LevelError::BadAxis));
    }
}
