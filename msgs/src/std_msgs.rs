//! std_msgs: Header and String.

use crate::builtin_interfaces::Time;
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Header {
    pub stamp: Time,
    pub frame_id: String,
}

impl Header {
    pub fn new(stamp: Time, frame_id: impl Into<String>) -> Self {
        Header { stamp, frame_id: frame_id.into() }
    }
}

/// std_msgs/String (used for `/robot_description`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StringMsg {
    pub data: String,
}

crate::ros_message!(Header, "std_msgs", "Header");
crate::ros_message!(StringMsg, "std_msgs", "String");
