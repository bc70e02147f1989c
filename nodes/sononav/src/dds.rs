//! Helpers shared by the DDS commands (`bag record/play`, `topic …`).

use sononav_msgs::topics::QosClass;
use sononav_runtime::qos;

/// The QoS profile of a topic class (DESIGN.md §2).
pub fn profile(q: QosClass) -> sononav_runtime::ros2_client::QosProfile {
    match q {
        QosClass::SensorData => qos::sensor_data(),
        QosClass::Reliable => qos::reliable(),
        QosClass::Latched => qos::latched(),
    }
}

/// Completes at `deadline`, or never without one.
pub async fn until(deadline: Option<tokio::time::Instant>) {
    match deadline {
        Some(d) => tokio::time::sleep_until(d).await,
        None => std::future::pending().await,
    }
}
