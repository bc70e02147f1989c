//! tf2_msgs: the `/tf` and `/tf_static` message.

use crate::geometry_msgs::TransformStamped;
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TFMessage {
    pub transforms: Vec<TransformStamped>,
}

crate::ros_message!(TFMessage, "tf2_msgs", "TFMessage");
