//! QoS presets (DESIGN.md §2): images best effort, commands/status/results reliable.

use ros2_client::QosProfile;
use ros2_client::qos::{Durability, History, WhenFull};

/// Sensor data (`rclcpp::SensorDataQoS`): best effort, volatile, keep last 5.
pub fn sensor_data() -> QosProfile {
    QosProfile::subscription_default()
        .reliability_best_effort()
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 5 })
}

/// Commands and results: reliable, volatile, keep last 10 (the rclcpp default profile).
pub fn reliable() -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 10 })
}

/// Reliable with a deeper history, for streams that must not lose a sample (tests, bags).
pub fn reliable_depth(depth: usize) -> QosProfile {
    reliable().history(History::KeepLast { depth })
}

/// Latched status (`/robot_description`, `/tf_static`): reliable, transient local, keep last 1.
pub fn latched() -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .durability(Durability::TransientLocal)
        .history(History::KeepLast { depth: 1 })
}

/// The profile of a topic class of DESIGN.md §2's table.
pub fn of_class(q: sononav_msgs::topics::QosClass) -> QosProfile {
    use sononav_msgs::topics::QosClass;
    match q {
        QosClass::SensorData => sensor_data(),
        QosClass::Reliable => reliable(),
        QosClass::Latched => latched(),
    }
}
