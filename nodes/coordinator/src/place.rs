//! The fine placement after a search, beyond the paper (`sononav evaluate --method
//! rl+asr+dl+lc+ml+fp`): where the sweeps say the view is, whatever the checks' tolerances.
//! The lateral sweep ([`crate::midline`]) puts the probe on its view's line; the sagittal
//! sweeps from there ([`crate::levels`]) move it to the goal's place within its level (PSL
//! and TSP: [`PlacePlan::along`]); and the probe stands upright, square to the table as the
//! sweeps image (on the v2 patients every view is taken so), its array turned along the
//! spine's measured direction ([`PlacePlan::square`], [`crate::midline::find_axis`]) or as
//! the search left it.
//!
//! Inputs: the search's end pose (metres, `world_from_probe`), the patient's cranial
//! direction (world x, y) and an imager as in [`crate::midline::find_midline`]. Output: where
//! to stand the probe upright (world x, y in m, yaw in rad); the caller puts it on the skin.

use crate::levels::{LevelPlan, count_levels};
use crate::midline::{AxisPlan, MidlinePlan, find_axis, find_midline};
use scan_model::{Pose, StdView};

/// How the placement runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlacePlan {
    /// The lateral sweep; its tolerance is not used (the probe always goes onto the line).
    pub midline: MidlinePlan,
    pub levels: LevelPlan,
    /// Per view (PSL, PSAP, TSP): whether the level map of the view's own line places it
    /// along the spine. Chosen on the select split (8 held-out subjects, 96 searches per view
    /// of the shipped v2 policies, `rl+asr+dl+lc+ml+fp`): PSL 3.19 mm with it against 3.73
    /// without, TSP 5.07 against 7.57; PSAP 6.48 against 3.94 (its line, over the articular
    /// processes, maps the windows less sharply than its searches find their place).
    pub along: [bool; 3],
    /// Per view: how far (0 … 1) the probe is turned from the search's heading towards the
    /// spine's measured direction ([`find_axis`]) after the lateral move. Both are off by a
    /// few degrees (RMS about 3° each), and not together: halfway between is nearer than either.
    pub square: [f64; 3],
    pub axis: AxisPlan,
}

impl Default for PlacePlan {
    fn default() -> Self {
        PlacePlan {
            midline: MidlinePlan::default(),
            levels: LevelPlan::default(),
            along: [true, false, true],
            square: [0.5; 3],
            axis: AxisPlan::default(),
        }
    }
}

/// Where the placement stands the probe, and which sweeps moved it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Placement {
    /// World x, y (m) and the yaw (rad) of [`scan_model::ProbeKinematics::upright`].
    pub x: f64,
    pub y: f64,
    pub yaw: f64,
    /// The lateral move (m, the patient's left positive); None where the sweep found no midline.
    pub lateral_m: Option<f64>,
    /// The turn (rad, counter-clockwise from above) square to the spine; None where it is not
    /// used for the view or the spine's direction was not measured.
    pub turn: Option<f64>,
    /// The move along the spine (m, cranial positive); None where it is not used for the view
    /// or no sweep gave a map.
    pub along_m: Option<f64>,
}

/// Places the probe after a search that ended at `pose` for `view`. `image_at(x, y, yaw)` as
/// in [`find_midline`]. A sweep that finds nothing leaves its part of the pose as it was;
/// a pose that is not finite is an error.
pub fn place(
    view: StdView,
    pose: &Pose,
    cranial: [f64; 2],
    plan: &PlacePlan,
    imaging: (usize, usize, f64),
    mut image_at: impl FnMut(f64, f64, f64) -> (Pose, Vec<u8>),
) -> Result<Placement, crate::levels::LevelError> {
    if !pose.is_finite() {
        return Err(crate::levels::LevelError::BadAxis);
    }
    let mut at = *pose;
    let ml = MidlinePlan { tolerance_mm: 0.0, ..plan.midline };
    // The lateral move is towards the patient's left where positive.
    let lateral_m = find_midline(view, &at, cranial, &ml, imaging, &mut image_at).ok().map(|f| {
        at.translation[0] += f.shift_m[0];
        at.translation[1] += f.shift_m[1];
        -f.off_mm * 1e-3
    });
    let vi = StdView::ALL.iter().position(|v| *v == view).unwrap_or(0);
    let turn = if plan.square[vi] > 0.0 && lateral_m.is_some() {
        find_axis(view, &at, cranial, &ml, &plan.axis, imaging, &mut image_at).ok().map(|a| {
            let t = plan.square[vi] * a.turn_deg.to_radians();
            at.rotation = scan_model::Mat3::from_axis_angle([0.0, 0.0, 1.0], t).mul(&at.rotation);
            t
        })
    } else {
        None
    };
    let along_m = if plan.along[vi] {
        count_levels(view, &at, cranial, &plan.levels, imaging, &mut image_at).ok().map(|c| {
            let [dx, dy] = c.placed_shift_m;
            at.translation[0] += dx;
            at.translation[1] += dy;
            let c_n = cranial[0].hypot(cranial[1]).max(1e-12);
            (dx * cranial[0] + dy * cranial[1]) / c_n
        })
    } else {
        None
    };
    // The array's direction on the table: the yaw `upright` takes.
    let r = &at.rotation.0;
    Ok(Placement {
        x: at.translation[0],
        y: at.translation[1],
        yaw: (-r[0][1]).atan2(r[1][1]),
        lateral_m,
        turn,
        along_m,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_images::{PX, W, image_over, probe, spine_depth};

    /// A spine along world +y with its midline at x = 0: spinous processes 6 mm wide, 18 mm
    /// deep, laminae 40 mm deep to 30 mm either side (no sacrum, so no level map).
    fn image_at(x: f64, y: f64, yaw: f64) -> (Pose, Vec<u8>) {
        let p = probe(x, y, yaw);
        (p, image_over(&p, spine_depth))
    }

    /// PSAP's line lies 14 mm to the patient's left (world +x here, the sweeps' convention):
    /// a probe anywhere across the spine, turned 3° off it, goes there and (with no placing
    /// along the spine) stays at its height; turned as it was, square to the spine, or
    /// halfway.
    #[test]
    fn the_probe_goes_onto_its_line_turned_as_it_was_or_square_to_the_spine() {
        for square in [0.0, 0.5, 1.0] {
            let plan = PlacePlan { along: [false; 3], square: [square; 3], ..Default::default() };
            let line = plan.midline.goal_lateral_mm[1];
            for x_mm in [-25.0, -9.0, -3.0, 6.0, 14.0, 20.0, 33.0] {
                let yaw = 0.05;
                let p = probe(x_mm * 1e-3, 0.01, yaw);
                let pl = place(StdView::Psap, &p, [0.0, 1.0], &plan, (W, W, PX), image_at).unwrap();
                assert!((pl.x * 1e3 - line).abs() <= 2.5, "from {x_mm} mm: {pl:?}");
                // Square to the probe's array, turned 0.05 rad: y moves by sin(0.05) of the move.
                assert!((pl.y - 0.01).abs() < 2e-3, "{pl:?}");
                assert!(pl.lateral_m.is_some() && pl.along_m.is_none(), "{pl:?}");
                if square > 0.0 {
                    let want = (1.0 - square) * yaw;
                    assert!((pl.yaw - want).abs().to_degrees() < 1.0 && pl.turn.is_some(), "{pl:?}");
                } else {
                    assert!((pl.yaw - yaw).abs() < 1e-9 && pl.turn.is_none(), "{pl:?}");
                }
            }
        }
    }

    #[test]
    fn no_spine_leaves_the_pose_and_a_nan_pose_is_an_error() {
        let plan = PlacePlan::default();
        let tissue = |x: f64, y: f64, yaw: f64| {
            let p = probe(x, y, yaw);
            (p, image_over(&p, |_, _| None))
        };
        let p = probe(0.02, 0.01, 0.3);
        let pl = place(StdView::Tsp, &p, [0.0, 1.0], &plan, (W, W, PX), tissue).unwrap();
        assert_eq!((pl.x, pl.y, pl.lateral_m, pl.turn, pl.along_m), (0.02, 0.01, None, None, None));
        let mut nan = p;
        nan.translation[1] = f64::NAN;
        assert!(place(StdView::Psl, &nan, [0.0, 1.0], &plan, (W, W, PX), image_at).is_err());
    }
}
