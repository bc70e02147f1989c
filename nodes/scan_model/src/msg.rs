//! Poses to and from geometry_msgs/Pose (no DDS: the plain message types of sononav-msgs).

use crate::geom::{Pose, PoseError, Quat};
use sononav_msgs::geometry_msgs;

pub fn to_msg(p: &Pose) -> geometry_msgs::Pose {
    let q = p.quat();
    geometry_msgs::Pose {
        position: geometry_msgs::Point { x: p.translation[0], y: p.translation[1], z: p.translation[2] },
        orientation: geometry_msgs::Quaternion { x: q.x, y: q.y, z: q.z, w: q.w },
    }
}

/// A message pose, checked: finite and a unit quaternion.
pub fn from_msg(p: &geometry_msgs::Pose) -> Result<Pose, PoseError> {
    let o = &p.orientation;
    Pose::from_position_quat([p.position.x, p.position.y, p.position.z], Quat { w: o.w, x: o.x, y: o.y, z: o.z })
}
