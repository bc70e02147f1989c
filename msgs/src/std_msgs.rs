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

/// std_msgs/ColorRGBA (components in [0, 1]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ColorRGBA {
    pub r: f32,
    pub g: f32,
    pub b: f32,
    pub a: f32,
}

crate::ros_message!(Header, "std_msgs", "Header");
crate::ros_message!(ColorRGBA, "std_msgs", "ColorRGBA");
crate::ros_message!(StringMsg, "std_msgs", "String");
