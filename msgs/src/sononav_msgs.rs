//! sononav_msgs: the navigation, recognition and scan messages, and the AcquireView action.

use crate::builtin_interfaces::Time;
use crate::geometry_msgs::{Pose, PoseStamped};
use crate::std_msgs::Header;
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct NavigationQ {
    pub header: Header,
    pub q_values: [f32; 10],
    pub action: u8,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ViewRecognition {
    pub header: Header,
    pub probabilities: [f32; 4],
    pub predicted: u8,
}

impl ViewRecognition {
    pub const BACKGROUND: u8 = 3;
}

/// Mean confidence in the 8 candidate ROIs (index order of `confidence_map::roi`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RoiConfidence {
    pub header: Header,
    pub means: [f32; 8],
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ScanStatus {
    pub header: Header,
    pub view: String,
    pub state: u8,
    pub detail: String,
    pub step: u32,
    pub step_translation: f64,
    pub step_rotation: f64,
    pub candidates: u32,
    pub probe_pose: Pose,
}

impl ScanStatus {
    pub const STATE_IDLE: u8 = 0;
    pub const STATE_NAVIGATING: u8 = 1;
    pub const STATE_WAITING_FOR_ARRIVAL: u8 = 2;
    pub const STATE_REPOSITIONING: u8 = 3;
    pub const STATE_GOING_TO_CANDIDATE: u8 = 4;
    pub const STATE_SUCCEEDED: u8 = 5;
    pub const STATE_FAILED: u8 = 6;
    pub const STATE_HOLDING: u8 = 7;
    /// impedance_command's `detail` carries this after its name where it refused a target
    /// beyond the arm's reach (workspace, IK, joint limits): the arm stays where it was, and
    /// the coordinator ends the search there instead of aborting.
    pub const DETAIL_UNREACHABLE: &str = "unreachable target: ";
}

/// AcquireView goal: which view, and an optional step budget.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct AcquireViewGoal {
    pub view: u8,
    pub max_steps: u32,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct AcquireViewResult {
    pub outcome: u8,
    pub message: String,
    pub final_pose: PoseStamped,
    pub image_stamp: Time,
    pub steps: u32,
}

impl AcquireViewResult {
    pub const OUTCOME_SUCCEEDED: u8 = 0;
    pub const OUTCOME_NO_CANDIDATE: u8 = 1;
    pub const OUTCOME_ABORTED: u8 = 2;
    pub const OUTCOME_CANCELED: u8 = 3;
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct AcquireViewFeedback {
    pub step: u32,
    pub pose: PoseStamped,
    pub candidates: Vec<Pose>,
}

crate::ros_message!(NavigationQ, "sononav_msgs", "NavigationQ");
crate::ros_message!(ViewRecognition, "sononav_msgs", "ViewRecognition");
crate::ros_message!(ScanStatus, "sononav_msgs", "ScanStatus");
crate::ros_message!(RoiConfidence, "sononav_msgs", "RoiConfidence");
crate::ros_message!(AcquireViewGoal, "sononav_msgs", action, "AcquireView_Goal");
crate::ros_message!(AcquireViewResult, "sononav_msgs", action, "AcquireView_Result");
crate::ros_message!(AcquireViewFeedback, "sononav_msgs", action, "AcquireView_Feedback");
