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
//! and the move (world x, y, m) to the view's line; and, from two more sweeps cranial and
//! caudal of it ([`find_axis`]), the spine's local direction (a yaw, rad). Everything comes from the images and the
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
    imaging: (usize, usize, f64),
    mut image_at: impl FnMut(f64, f64, f64) -> (Pose, Vec<u8>),
) -> Result<MidlineFix, LevelError> {
    let (axis, origin, yaw) = sweep_axis(view, pose, cranial, plan.max_axis_turn_deg)?;
    let (midline_mm, profile) =
        sweep_across(origin, axis, yaw, 0.0, plan, plan.half_width_mm, &plan.along_mm, None, imaging, &mut image_at)?;
    let left = [axis[1], -axis[0]];
    let vi = StdView::ALL.iter().position(|v| *v == view).unwrap_or(0);
    let target = midline_mm + plan.side[vi] * plan.goal_lateral_mm[vi];
    let off_mm = -target;
    let s = if off_mm.abs() > plan.tolerance_mm { target * 1e-3 } else { 0.0 };
    Ok(MidlineFix { midline_mm, off_mm, shift_m: [s * left[0], s * left[1]], profile })
}

/// The spine's axis at a search's end (PSL / PSAP sagittal, TSP across): where the sweep's
/// axis lies as in [`find_midline`]. Returns the axis (world x, y, cranial positive), the
/// point on it (m) and the probe's yaw along it (rad).
fn sweep_axis(
    view: StdView,
    pose: &Pose,
    cranial: [f64; 2],
    max_turn_deg: f64,
) -> Result<([f64; 2], [f64; 2], f64), LevelError> {
    let cn = cranial[0].hypot(cranial[1]);
    if !(pose.is_finite() && cn.is_finite() && cn > 1e-9) {
        return Err(LevelError::BadAxis);
    }
    let line = LevelPlan { tsp_lateral_mm: 0.0, ..LevelPlan::default() };
    let (mut axis, origin, mut yaw) = survey_line(view, pose, cranial, &line);
    // A probe turned away from its view (a search that got lost) does not show the spine's
    // axis: then the patient's own cranial direction stands in.
    let c = [cranial[0] / cn, cranial[1] / cn];
    if (axis[0] * c[0] + axis[1] * c[1]).clamp(-1.0, 1.0).acos() > max_turn_deg.to_radians() {
        axis = c;
        yaw = (-c[0]).atan2(c[1]);
    }
    Ok((axis, origin, yaw))
}

/// Per offset across the spine (mm): the share of columns with bone and, where it counts, the depth (mm).
type Profile = Vec<(f64, f64, Option<f64>)>;

/// One lateral sweep: the probe sagittal (yaw `yaw`) at offsets `centre_mm` ± `half_width_mm`
/// (the patient's left positive) across `axis` through `origin`, at each of `along_mm` along
/// it. Returns the midline's offset from `origin` (mm) and the profile. With `columns_mm`,
/// only the columns within that (mm) of the array's centre count, each at its own offset
/// (where a probe turned off the spine images it): else every column at the probe's.
#[allow(clippy::too_many_arguments)]
fn sweep_across(
    origin: [f64; 2],
    axis: [f64; 2],
    yaw: f64,
    centre_mm: f64,
    plan: &MidlinePlan,
    half_width_mm: f64,
    along_mm: &[f64],
    columns_mm: Option<f64>,
    (width, height, pixel_m): (usize, usize, f64),
    image_at: &mut impl FnMut(f64, f64, f64) -> (Pose, Vec<u8>),
) -> Result<(f64, Profile), LevelError> {
    let left = [axis[1], -axis[0]];
    let n = (half_width_mm / plan.step_mm).floor().max(0.0) as i64;
    // Per offset: the columns seen and the bone depths (mm) among them.
    let mut bins: Vec<(usize, Vec<f64>)> = vec![(0, Vec::new()); 2 * n as usize + 1];
    for k in -n..=n {
        let o = centre_mm + k as f64 * plan.step_mm;
        for &a in along_mm {
            let x = origin[0] + (o * left[0] + a * axis[0]) * 1e-3;
            let y = origin[1] + (o * left[1] + a * axis[1]) * 1e-3;
            let (at, img) = image_at(x, y, yaw);
            // Where the probe could not go (the patient's edge), its image is not of (x, y).
            if (at.translation[0] - x).hypot(at.translation[1] - y) > 0.5 * plan.step_mm * 1e-3 {
                continue;
            }
            let Ok(rows) = bone_rows(&img, width, height, pixel_m, &plan.bone) else { continue };
            let Some(lim) = columns_mm else {
                let bin = &mut bins[(k + n) as usize];
                bin.0 += rows.len();
                bin.1.extend(rows.iter().flatten().map(|&r| r as f64 * pixel_m * 1e3));
                continue;
            };
            for (c, r) in rows.iter().enumerate() {
                let yc = (c as f64 - (width as f64 - 1.0) / 2.0) * pixel_m;
                if yc.abs() * 1e3 > lim {
                    continue;
                }
                let w = at.transform_point([0.0, yc, r.unwrap_or(height / 2) as f64 * pixel_m]);
                let lat = ((w[0] - origin[0]) * left[0] + (w[1] - origin[1]) * left[1]) * 1e3;
                let j = ((lat - centre_mm) / plan.step_mm).round() as i64 + n;
                if let Some(bin) = usize::try_from(j).ok().and_then(|j| bins.get_mut(j)) {
                    bin.0 += 1;
                    bin.1.extend(r.map(|r| r as f64 * pixel_m * 1e3));
                }
            }
        }
    }
    let profile: Profile = bins
        .into_iter()
        .enumerate()
        .map(|(i, (cols, mut depths))| {
            let o = centre_mm + (i as i64 - n) as f64 * plan.step_mm;
            let share = if cols == 0 { 0.0 } else { depths.len() as f64 / cols as f64 };
            let depth = (share >= plan.min_bone_share).then(|| {
                depths.sort_by(f64::total_cmp);
                depths[((depths.len() - 1) as f64 * plan.depth_quantile).round() as usize]
            });
            (o, share, depth)
        })
        .collect();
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
    Ok((0.5 * (profile[lo].0 + profile[hi].0), profile))
}

/// How the spine's local direction is measured ([`find_axis`]): two lateral sweeps,
/// `half_span_mm` cranial and caudal of the probe, each `half_width_mm` either side of where
/// the midline is expected and pooled over `band_mm` along the spine.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisPlan {
    pub half_span_mm: f64,
    pub half_width_mm: f64,
    pub band_mm: [f64; 3],
    /// Only the image columns this near (mm) the array's centre count, each at its own
    /// offset across the spine (None: all, at the probe's offset, as [`find_midline`]).
    pub columns_mm: Option<f64>,
    /// A direction more than this (°) from the probe's own is not believed.
    pub max_turn_deg: f64,
}

impl Default for AxisPlan {
    fn default() -> Self {
        AxisPlan {
            half_span_mm: 50.0,
            half_width_mm: 24.0,
            band_mm: [-10.0, 0.0, 10.0],
            columns_mm: Some(10.0),
            max_turn_deg: 10.0,
        }
    }
}

/// The spine's direction at a probe near its view's line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpineAxis {
    /// The yaw (rad) of [`scan_model::ProbeKinematics::upright`] with the array along the
    /// spine, cranial: PSL's and PSAP's; TSP's is a quarter turn less.
    pub yaw: f64,
    /// Its turn from the probe's own axis (°, counter-clockwise seen from above).
    pub turn_deg: f64,
    /// The midline's offset from the probe's line at the caudal and the cranial sweep (mm).
    pub midlines_mm: [f64; 2],
}

/// Measures the spine's direction at `pose` (a probe on or near `view`'s line): the midline
/// cranial and caudal of it, as [`find_midline`] finds it there. Errors on a pose that is not
/// finite, a sweep that finds no midline, or a direction beyond `plan.max_turn_deg`
/// ([`LevelError::AxisTurn`]).
pub fn find_axis(
    view: StdView,
    pose: &Pose,
    cranial: [f64; 2],
    midline: &MidlinePlan,
    plan: &AxisPlan,
    imaging: (usize, usize, f64),
    mut image_at: impl FnMut(f64, f64, f64) -> (Pose, Vec<u8>),
) -> Result<SpineAxis, LevelError> {
    let (axis, origin, yaw) = sweep_axis(view, pose, cranial, midline.max_axis_turn_deg)?;
    let vi = StdView::ALL.iter().position(|v| *v == view).unwrap_or(0);
    // Where the midline should be, from a probe on the view's line.
    let centre = -midline.side[vi] * midline.goal_lateral_mm[vi];
    let h = plan.half_span_mm;
    let mut m = [0.0; 2];
    for (i, s) in [-h, h].into_iter().enumerate() {
        let o = [origin[0] + s * 1e-3 * axis[0], origin[1] + s * 1e-3 * axis[1]];
        m[i] = sweep_across(
            o,
            axis,
            yaw,
            centre,
            midline,
            plan.half_width_mm,
            &plan.band_mm,
            plan.columns_mm,
            imaging,
            &mut image_at,
        )?
        .0;
    }
    // The spine runs 2h along the probe's axis and m[1] − m[0] to its left.
    let turn = (m[1] - m[0]).atan2(2.0 * h);
    if turn.is_nan() || turn.abs() > plan.max_turn_deg.to_radians() {
        return Err(LevelError::AxisTurn { turn_deg: -turn.to_degrees(), limit_deg: plan.max_turn_deg });
    }
    let left = [axis[1], -axis[0]];
    let d = [2.0 * h * axis[0] + (m[1] - m[0]) * left[0], 2.0 * h * axis[1] + (m[1] - m[0]) * left[1]];
    // `left` is the probe's axis turned clockwise (seen from above).
    Ok(SpineAxis { yaw: (-d[0]).atan2(d[1]), turn_deg: -turn.to_degrees(), midlines_mm: m })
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

    /// The spine turned `turn` rad counter-clockwise (seen from above) about (`mid`, 0) mm.
    fn turned(mid: f64, turn: f64) -> impl Fn(f64, f64, f64) -> (Pose, Vec<u8>) + Copy {
        move |x: f64, y: f64, yaw: f64| {
            let p = probe(x, y, yaw);
            let (s, c) = turn.sin_cos();
            let img = image_over(&p, |x, y| {
                let (u, v) = (x - mid, y);
                depth_mm(0.0, c * u + s * v, -s * u + c * v)
            });
            (p, img)
        }
    }

    /// The spine turned 0–9° either way: from a probe on PSAP's line, sagittal as the search
    /// left it (straight, or turned 5° off the spine), the measured direction is the spine's
    /// within 1°, whichever way the probe faces; a TSP probe across the spine measures it too.
    #[test]
    fn the_spines_direction_is_measured_from_sweeps_either_side_of_the_probe() {
        let (ml, plan) = (MidlinePlan::default(), AxisPlan::default());
        for turn_deg in [-9.0f64, -4.0, 0.0, 3.0, 7.0] {
            let t = turn_deg.to_radians();
            let at = turned(5.0, t);
            for probe_off in [0.0f64, 5.0, -5.0] {
                let yaw = t + probe_off.to_radians();
                // On PSAP's line, 14 mm to the spine's left (world +x turned by t).
                let (x, y) = (0.005 + 0.014 * t.cos(), 0.014 * t.sin());
                for facing in [0.0, std::f64::consts::PI] {
                    let p = probe(x, y, yaw + facing);
                    let a = find_axis(StdView::Psap, &p, [0.0, 1.0], &ml, &plan, (W, W, PX), at).unwrap();
                    assert!((a.yaw - t).abs().to_degrees() <= 1.0, "spine {turn_deg}°, probe {probe_off}° off: {a:?}");
                    let want = -probe_off;
                    assert!((a.turn_deg - want).abs() <= 1.0, "{a:?}");
                }
            }
            let p = probe(0.005, 0.0, t - std::f64::consts::FRAC_PI_2);
            let a = find_axis(StdView::Tsp, &p, [0.0, 1.0], &ml, &plan, (W, W, PX), at).unwrap();
            assert!((a.yaw - t).abs().to_degrees() <= 1.0, "TSP, spine {turn_deg}°: {a:?}");
        }
        // No bone, a NaN pose, and a spine turned beyond the plan's limit are errors.
        let p = probe(0.019, 0.0, 0.0);
        let flat = |x: f64, y: f64, yaw: f64| (probe(x, y, yaw), image_over(&probe(x, y, yaw), |_, _| None));
        assert_eq!(find_axis(StdView::Psap, &p, [0.0, 1.0], &ml, &plan, (W, W, PX), flat), Err(LevelError::NoMidline));
        let mut nan = p;
        nan.translation[0] = f64::NAN;
        let at = turned(5.0, 0.0);
        assert_eq!(find_axis(StdView::Psap, &nan, [0.0, 1.0], &ml, &plan, (W, W, PX), at), Err(LevelError::BadAxis));
        let tight = AxisPlan { max_turn_deg: 2.0, ..plan };
        let at = turned(5.0, 6f64.to_radians());
        let e = find_axis(StdView::Psap, &p, [0.0, 1.0], &ml, &tight, (W, W, PX), at).unwrap_err();
        assert!(matches!(e, LevelError::AxisTurn { turn_deg, .. } if (turn_deg - 6.0).abs() <= 1.0), "{e}");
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
