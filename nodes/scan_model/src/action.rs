//! The 10 probe-centric action primitives (paper III-B) and what applying one did. An action is
//! a probe-frame transform: `world_from_probe ← world_from_probe · T_action`. Metres, radians.

use crate::geom::{Mat3, Pose};
use serde::{Deserialize, Serialize};

/// The 10 action primitives, in the order of the policy's Q-values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Action {
    /// Translate along probe +x (elevational).
    TransXPos,
    TransXNeg,
    /// Translate along probe +y (along the array).
    TransYPos,
    TransYNeg,
    /// Rotate about probe +x (tilts the image plane).
    RotXPos,
    RotXNeg,
    /// Rotate about probe +y (rocks the probe in plane).
    RotYPos,
    RotYNeg,
    /// Rotate about the probe axis.
    RotZPos,
    RotZNeg,
}

impl Action {
    pub const ALL: [Action; 10] = [
        Action::TransXPos,
        Action::TransXNeg,
        Action::TransYPos,
        Action::TransYNeg,
        Action::RotXPos,
        Action::RotXNeg,
        Action::RotYPos,
        Action::RotYNeg,
        Action::RotZPos,
        Action::RotZNeg,
    ];

    pub fn index(self) -> usize {
        Action::ALL.iter().position(|&a| a == self).expect("in ALL")
    }

    pub fn from_index(i: usize) -> Option<Action> {
        Action::ALL.get(i).copied()
    }

    /// The probe-frame transform of this action for a step of `trans_m` / `rot_rad`.
    pub fn transform(self, trans_m: f64, rot_rad: f64) -> Pose {
        let t = |v: [f64; 3]| Pose::new(Mat3::IDENTITY, v);
        let r = |axis: [f64; 3], a: f64| Pose::new(Mat3::from_axis_angle(axis, a), [0.0; 3]);
        match self {
            Action::TransXPos => t([trans_m, 0.0, 0.0]),
            Action::TransXNeg => t([-trans_m, 0.0, 0.0]),
            Action::TransYPos => t([0.0, trans_m, 0.0]),
            Action::TransYNeg => t([0.0, -trans_m, 0.0]),
            Action::RotXPos => r([1.0, 0.0, 0.0], rot_rad),
            Action::RotXNeg => r([1.0, 0.0, 0.0], -rot_rad),
            Action::RotYPos => r([0.0, 1.0, 0.0], rot_rad),
            Action::RotYNeg => r([0.0, 1.0, 0.0], -rot_rad),
            Action::RotZPos => r([0.0, 0.0, 1.0], rot_rad),
            Action::RotZNeg => r([0.0, 0.0, 1.0], -rot_rad),
        }
    }
}

/// What an action did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    Moved,
    /// Not applied: the result would tilt beyond the limit.
    TiltLimited,
}
