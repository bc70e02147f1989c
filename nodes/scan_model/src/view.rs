//! The three standard views of the lumbar spine (DESIGN.md §4) and a pose as files write it.

use crate::geom::{Pose, PoseError, Quat};
use serde::{Deserialize, Serialize};

/// The three standard views, in the order of the recognizer's outputs and the action's goal
/// byte (0 = PSL, 1 = PSAP, 2 = TSP).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, PartialOrd, Ord)]
pub enum StdView {
    #[serde(rename = "PSL")]
    Psl,
    #[serde(rename = "PSAP")]
    Psap,
    #[serde(rename = "TSP")]
    Tsp,
}

impl StdView {
    pub const ALL: [StdView; 3] = [StdView::Psl, StdView::Psap, StdView::Tsp];
    pub fn name(self) -> &'static str {
        match self {
            StdView::Psl => "PSL",
            StdView::Psap => "PSAP",
            StdView::Tsp => "TSP",
        }
    }
    /// The view of an index (the goal byte of `AcquireView`, a recognizer output).
    pub fn from_index(i: usize) -> Option<StdView> {
        StdView::ALL.get(i).copied()
    }
    pub fn index(self) -> usize {
        self as usize
    }
}

impl std::fmt::Display for StdView {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown view {0:?} (psl, psap or tsp)")]
pub struct UnknownView(pub String);

impl std::str::FromStr for StdView {
    type Err = UnknownView;
    /// Case-insensitive: `psl`, `PSL`, `Psap`, …
    fn from_str(s: &str) -> Result<StdView, UnknownView> {
        StdView::ALL.into_iter().find(|v| v.name().eq_ignore_ascii_case(s.trim())).ok_or_else(|| UnknownView(s.into()))
    }
}

/// A pose as YAML files write it (views.yaml, results): position in m, orientation x, y, z, w
/// as in geometry_msgs/Quaternion.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PoseEntry {
    pub position: [f64; 3],
    /// x, y, z, w as in geometry_msgs/Quaternion.
    pub orientation: [f64; 4],
}

impl PoseEntry {
    pub fn from_pose(p: &Pose) -> PoseEntry {
        let q = p.quat();
        PoseEntry { position: p.translation, orientation: [q.x, q.y, q.z, q.w] }
    }
    pub fn to_pose(&self) -> Result<Pose, PoseError> {
        let [x, y, z, w] = self.orientation;
        Pose::from_position_quat(self.position, Quat { w, x, y, z })
    }
}

/// The ground-truth views of a views.yaml (a phantom's; the file's other keys are ignored).
#[derive(Debug, Clone, Deserialize)]
pub struct GroundTruth {
    pub views: std::collections::BTreeMap<StdView, PoseEntry>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn views_parse_in_any_case_and_print_their_name() {
        for v in StdView::ALL {
            assert_eq!(v.name().parse::<StdView>(), Ok(v));
            assert_eq!(v.name().to_lowercase().parse::<StdView>(), Ok(v));
            assert_eq!(v.to_string(), v.name());
            assert_eq!(StdView::from_index(v.index()), Some(v));
        }
        let e = "lateral".parse::<StdView>().unwrap_err();
        assert!(e.to_string().contains("psl, psap or tsp"), "{e}");
        assert_eq!(StdView::from_index(3), None);
    }
}
