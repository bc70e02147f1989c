//! geometry_msgs: points, poses, wrenches and twists (metres, radians, newtons).

use crate::std_msgs::Header;
use serde::{Deserialize, Serialize};

#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Point {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

/// Unit quaternion (x, y, z, w); the default is the identity, as in ROS.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

impl Default for Quaternion {
    fn default() -> Self {
        Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 1.0 }
    }
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    pub position: Point,
    pub orientation: Quaternion,
}

impl Pose {
    /// True when every component is finite and the quaternion is unit within `tol`.
    pub fn is_valid(&self, tol: f64) -> bool {
        let p = self.position;
        let q = self.orientation;
        let all = [p.x, p.y, p.z, q.x, q.y, q.z, q.w];
        all.iter().all(|v| v.is_finite()) && ((q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w).sqrt() - 1.0).abs() <= tol
    }
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseStamped {
    pub header: Header,
    pub pose: Pose,
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Wrench {
    pub force: Vector3,
    pub torque: Vector3,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct WrenchStamped {
    pub header: Header,
    pub wrench: Wrench,
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Twist {
    pub linear: Vector3,
    pub angular: Vector3,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TwistStamped {
    pub header: Header,
    pub twist: Twist,
}

/// parent_from_child, as tf2 means it: the translation and rotation of `child_frame_id` in
/// `header.frame_id`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Transform {
    pub translation: Vector3,
    pub rotation: Quaternion,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TransformStamped {
    pub header: Header,
    pub child_frame_id: String,
    pub transform: Transform,
}

crate::ros_message!(Point, "geometry_msgs", "Point");
crate::ros_message!(Transform, "geometry_msgs", "Transform");
crate::ros_message!(TransformStamped, "geometry_msgs", "TransformStamped");
crate::ros_message!(Vector3, "geometry_msgs", "Vector3");
crate::ros_message!(Quaternion, "geometry_msgs", "Quaternion");
crate::ros_message!(Pose, "geometry_msgs", "Pose");
crate::ros_message!(PoseStamped, "geometry_msgs", "PoseStamped");
crate::ros_message!(Wrench, "geometry_msgs", "Wrench");
crate::ros_message!(WrenchStamped, "geometry_msgs", "WrenchStamped");
crate::ros_message!(Twist, "geometry_msgs", "Twist");
crate::ros_message!(TwistStamped, "geometry_msgs", "TwistStamped");
