//! ROS 2 actions of `sononav_msgs` types: the ros2-client action server and client, named and
//! typed as rclcpp names and types them (`/scan/acquire_view/_action/send_goal`,
//! `sononav_msgs::action::dds_::AcquireView_SendGoal_Request_`), with the rcl default QoS.

use ros2_client::QosProfile;
use ros2_client::action::{ActionClientQosPolicies, ActionServerQosPolicies};
use ros2_client::qos::{Durability, History, WhenFull};
use serde::{Deserialize, Serialize};
use sononav_msgs::RosMessage;

/// A `sononav_msgs` type as ros2-client's `Message` (the wire layout is the type's own).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Msg<T>(pub T);

impl<T: RosMessage> ros2_client::Message for Msg<T> {}

pub type ActionServer<G, R, F> = ros2_client::action::AsyncActionServer<Msg<G>, Msg<R>, Msg<F>>;
pub type ActionClient<G, R, F> = ros2_client::action::ActionClient<Msg<G>, Msg<R>, Msg<F>>;

/// The request/reply mapping of the RMW peers use: Cyclone's when `RMW_IMPLEMENTATION` names
/// it, else the enhanced mapping of Fast DDS (the Jazzy default).
pub fn service_mapping() -> ros2_client::ServiceMapping {
    match std::env::var("RMW_IMPLEMENTATION") {
        Ok(v) if v.contains("cyclone") => ros2_client::ServiceMapping::Cyclone,
        _ => ros2_client::ServiceMapping::Enhanced,
    }
}

fn services() -> QosProfile {
    crate::qos::reliable()
}

/// `rcl_action_qos_profile_status_default`: reliable, transient local, keep last 1.
fn status() -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .durability(Durability::TransientLocal)
        .history(History::KeepLast { depth: 1 })
}

pub(crate) fn server_qos() -> ActionServerQosPolicies {
    ActionServerQosPolicies {
        goal_service: services(),
        result_service: services(),
        cancel_service: services(),
        feedback_publisher: services(),
        status_publisher: status(),
    }
}

pub(crate) fn client_qos() -> ActionClientQosPolicies {
    ActionClientQosPolicies {
        goal_service: services(),
        result_service: services(),
        cancel_service: services(),
        feedback_subscription: services(),
        status_subscription: status(),
    }
}
