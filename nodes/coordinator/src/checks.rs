//! The checks after a search and the placement at the end, as one chain (beyond the paper):
//! the midline sweep ([`crate::midline`], `ml`), the level count from the sacrum
//! ([`crate::levels`], `lc`) and the fine placement ([`crate::place`], `fp`). The same chain
//! runs in process (`rl_policy::dual`, `sononav evaluate --method rl+asr+dl+lc+ml+fp`) and in
//! the coordinator node (parameter `checks`, the robot moving for every sweep image).
//!
//! Inputs: a search's end pose (metres, `world_from_probe`), the patient's kinematics (its
//! skin), its cranial direction (world x, y) and an imager `image_at(x, y, yaw)` as in
//! [`crate::midline::find_midline`]. Outputs: where the probe goes next (poses on the skin).

use crate::levels::{LevelPlan, count_levels};
use crate::midline::{MidlinePlan, find_midline};
use crate::place::PlacePlan;
use scan_model::{Pose, ProbeKinematics, StdView};

/// Which checks run after a search; each with its plan.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Checks {
    pub midline: Option<MidlinePlan>,
    pub levels: Option<LevelPlan>,
    /// After the last search and its checks, place the probe by the sweeps alone.
    pub place: Option<PlacePlan>,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("checks {0:?}: expected names from lc, ml, fp joined by '+' (e.g. lc+ml+fp), or empty for none")]
pub struct ParseChecksError(pub String);

impl Checks {
    /// `lc`, `ml` and `fp` joined by `+` in any order, each with its default plan; empty = none.
    pub fn parse(s: &str) -> Result<Checks, ParseChecksError> {
        let mut c = Checks::default();
        for part in s.split('+').map(str::trim).filter(|p| !p.is_empty()) {
            let dup = match part {
                "lc" => c.levels.replace(LevelPlan::default()).is_some(),
                "ml" => c.midline.replace(MidlinePlan::default()).is_some(),
                "fp" => c.place.replace(PlacePlan::default()).is_some(),
                _ => true,
            };
            if dup {
                return Err(ParseChecksError(s.into()));
            }
        }
        Ok(c)
    }

    /// Whether anything runs after a search.
    pub fn any(&self) -> bool {
        self.midline.is_some() || self.levels.is_some() || self.place.is_some()
    }

    /// Whether a search's end is checked (and may search once more).
    pub fn checks_search(&self) -> bool {
        self.midline.is_some() || self.levels.is_some()
    }
}

/// The imaging of the sweeps: image width, height (pixels) and pixel size (m).
pub type Imaging = (usize, usize, f64);

/// `pose` moved by (dx, dy) m on the table, back on the skin.
fn shifted(kin: &ProbeKinematics, pose: &Pose, [dx, dy]: [f64; 2]) -> Pose {
    let mut p = *pose;
    p.translation[0] += dx;
    p.translation[1] += dy;
    kin.on_skin(&p)
}

/// Where the midline sweep moves a search that ended at `end`, or None where it stays (on
/// its view's line within tolerance, or the sweep found no midline).
pub fn midline_move(
    view: StdView,
    end: &Pose,
    kin: &ProbeKinematics,
    cranial: [f64; 2],
    plan: &MidlinePlan,
    imaging: Imaging,
    image_at: impl FnMut(f64, f64, f64) -> (Pose, Vec<u8>),
) -> Option<Pose> {
    let f = find_midline(view, end, cranial, plan, imaging, image_at).ok()?;
    (f.shift_m != [0.0, 0.0]).then(|| shifted(kin, end, f.shift_m))
}

/// Where the level count moves a search that ended at `end`, or None where it stays (the
/// count says 0, or no sweep gave a map: then the search's own end stands).
pub fn level_move(
    view: StdView,
    end: &Pose,
    kin: &ProbeKinematics,
    cranial: [f64; 2],
    plan: &LevelPlan,
    imaging: Imaging,
    image_at: impl FnMut(f64, f64, f64) -> (Pose, Vec<u8>),
) -> Option<Pose> {
    let c = count_levels(view, end, cranial, plan, imaging, image_at).ok()?;
    (c.levels_off != 0).then(|| shifted(kin, end, c.shift_m))
}

/// What the checks say of a search's end.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Checked {
    /// Where the probe goes (the end itself where nothing moved it).
    pub pose: Pose,
    /// Which check moved it.
    pub by_midline: bool,
    pub by_levels: bool,
}

impl Checked {
    pub fn moved(&self) -> bool {
        self.by_midline || self.by_levels
    }
}

/// The checks after a search that ended at `end`: the midline sweep first, then the level
/// count around the pose it gives. The caller searches once more from a moved pose (at most
/// twice in all: the checks after the second search move the probe without a third).
pub fn check_search(
    view: StdView,
    end: &Pose,
    kin: &ProbeKinematics,
    cranial: [f64; 2],
    checks: &Checks,
    imaging: Imaging,
    mut image_at: impl FnMut(f64, f64, f64) -> (Pose, Vec<u8>),
) -> Checked {
    let mut out = Checked { pose: *end, by_midline: false, by_levels: false };
    if let Some(p) = checks
        .midline
        .as_ref()
        .and_then(|plan| midline_move(view, &out.pose, kin, cranial, plan, imaging, &mut image_at))
    {
        (out.pose, out.by_midline) = (p, true);
    }
    if let Some(p) =
        checks.levels.as_ref().and_then(|plan| level_move(view, &out.pose, kin, cranial, plan, imaging, &mut image_at))
    {
        (out.pose, out.by_levels) = (p, true);
    }
    out
}

/// The fine placement after the search (`fp`, [`crate::place::place`]): the probe upright on
/// the skin where the sweeps say the view is; where no sweep found anything, `end` itself.
pub fn placed(
    view: StdView,
    end: &Pose,
    kin: &ProbeKinematics,
    cranial: [f64; 2],
    plan: &PlacePlan,
    imaging: Imaging,
    image_at: impl FnMut(f64, f64, f64) -> (Pose, Vec<u8>),
) -> Pose {
    match crate::place::place(view, end, cranial, plan, imaging, image_at) {
        Ok(p) => kin.upright(p.x, p.y, p.yaw),
        Err(_) => *end,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn checks_parse_from_the_method_suffixes() {
        let all = Checks::parse("lc+ml+fp").unwrap();
        assert!(all.levels.is_some() && all.midline.is_some() && all.place.is_some());
        assert_eq!(Checks::parse("fp+ml+lc").unwrap(), all, "any order");
        assert_eq!(Checks::parse("").unwrap(), Checks::default());
        assert!(!Checks::parse(" ").unwrap().any());
        let fp = Checks::parse("fp").unwrap();
        assert!(fp.any() && !fp.checks_search());
        for bad in ["lc+lc", "lc+xx", "LC", "lc+ml+fp+dl"] {
            let e = Checks::parse(bad).unwrap_err();
            assert!(e.to_string().contains("lc, ml, fp"), "{bad}: {e}");
        }
    }
}
