//! sononav's topics (DESIGN.md §2): name, ROS type and QoS class. Recorders and players use
//! this table to type untyped topics and to offer the same QoS as the nodes.

/// How a topic is published.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum QosClass {
    /// SensorData: best effort, keep last 5 (images).
    SensorData,
    /// Reliable, keep last 10 (commands, poses, status, results).
    Reliable,
    /// Reliable, transient local, keep last 1 (`/tf_static`, `/robot_description`).
    Latched,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TopicSpec {
    pub name: &'static str,
    /// `pkg/msg/Type`.
    pub type_name: &'static str,
    pub qos: QosClass,
}

const fn t(name: &'static str, type_name: &'static str, qos: QosClass) -> TopicSpec {
    TopicSpec { name, type_name, qos }
}

/// Every topic of DESIGN.md §2.
pub const SONONAV_TOPICS: &[TopicSpec] = &[
    t("/us/image_raw", "sensor_msgs/msg/Image", QosClass::SensorData),
    t("/us/image", "sensor_msgs/msg/Image", QosClass::SensorData),
    t("/us/confidence", "sensor_msgs/msg/Image", QosClass::SensorData),
    t("/us/confidence_roi", "sononav_msgs/msg/RoiConfidence", QosClass::SensorData),
    t("/nav/q_values", "sononav_msgs/msg/NavigationQ", QosClass::Reliable),
    t("/view/recognition", "sononav_msgs/msg/ViewRecognition", QosClass::Reliable),
    t("/probe/pose", "geometry_msgs/msg/PoseStamped", QosClass::Reliable),
    t("/probe/target_pose", "geometry_msgs/msg/PoseStamped", QosClass::Reliable),
    t("/scan/status", "sononav_msgs/msg/ScanStatus", QosClass::Reliable),
    t("/lbr/command/wrench", "lbr_fri_idl/msg/LBRWrenchCommand", QosClass::Reliable),
    t("/lbr/state", "lbr_fri_idl/msg/LBRState", QosClass::Reliable),
    // Visualization (robot state as tf2 and rviz expect it).
    t("/tf", "tf2_msgs/msg/TFMessage", QosClass::Reliable),
    t("/tf_static", "tf2_msgs/msg/TFMessage", QosClass::Latched),
    t("/joint_states", "sensor_msgs/msg/JointState", QosClass::Reliable),
    t("/robot_description", "std_msgs/msg/String", QosClass::Latched),
    t("/viz/markers", "visualization_msgs/msg/MarkerArray", QosClass::Reliable),
];

/// The table entry of a topic name.
pub fn lookup(name: &str) -> Option<&'static TopicSpec> {
    SONONAV_TOPICS.iter().find(|t| t.name == name)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_type_in_the_table_has_a_schema() {
        for t in SONONAV_TOPICS {
            crate::schema::ros2msg_schema(t.type_name).unwrap_or_else(|e| panic!("{}: {e}", t.type_name));
        }
        assert_eq!(lookup("/us/image").unwrap().qos, QosClass::SensorData);
        assert!(lookup("/nope").is_none());
    }
}
