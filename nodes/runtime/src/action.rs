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

/// A goal's id (a UUID), opaque outside this crate.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GoalId(ros2_client::action::GoalId);

/// How a goal ended, as `action_msgs/GoalStatus` says it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GoalStatus {
    Unknown,
    Accepted,
    Executing,
    Canceling,
    Succeeded,
    Canceled,
    Aborted,
}

impl From<ros2_client::action::GoalStatusEnum> for GoalStatus {
    fn from(s: ros2_client::action::GoalStatusEnum) -> Self {
        use ros2_client::action::GoalStatusEnum as S;
        match s {
            S::Unknown => GoalStatus::Unknown,
            S::Accepted => GoalStatus::Accepted,
            S::Executing => GoalStatus::Executing,
            S::Canceling => GoalStatus::Canceling,
            S::Succeeded => GoalStatus::Succeeded,
            S::Canceled => GoalStatus::Canceled,
            S::Aborted => GoalStatus::Aborted,
        }
    }
}

/// The end a server gives a goal.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GoalEnd {
    Succeeded,
    Aborted,
    Canceled,
}

/// What a [`GoalServer`] heard.
#[derive(Debug, Clone, PartialEq)]
pub enum ServerEvent<G> {
    /// A new goal: answer it with [`GoalServer::accept`] or [`GoalServer::reject`].
    Goal(G),
    /// A cancel request: answer it with [`GoalServer::answer_cancel`].
    CancelRequest,
}

type NewGoal<G> = ros2_client::action::NewGoalHandle<Msg<G>>;
type Executing<G> = ros2_client::action::ExecutingGoalHandle<Msg<G>>;

/// An action server that executes one goal at a time. Its feedback and results go out on
/// local tasks (the caller runs inside a `tokio::task::LocalSet`), so the node's loop never
/// waits on a client.
pub struct GoalServer<G: RosMessage, R: RosMessage, F: RosMessage> {
    inner: std::rc::Rc<ActionServer<G, R, F>>,
    pending: Option<NewGoal<G>>,
    cancel: Option<ros2_client::action::CancelHandle>,
    current: Option<Executing<G>>,
}

impl<G: RosMessage + 'static, R: RosMessage + 'static, F: RosMessage + 'static> GoalServer<G, R, F> {
    pub(crate) fn new(inner: ActionServer<G, R, F>) -> Self {
        GoalServer { inner: std::rc::Rc::new(inner), pending: None, cancel: None, current: None }
    }

    /// The next goal or cancel request. Cancel-safe (it only receives), so it can race other
    /// inputs in a `select!`; transport errors are logged and waited out.
    pub async fn next(&mut self) -> ServerEvent<G> {
        loop {
            tokio::select! {
                g = self.inner.receive_new_goal() => match g {
                    Ok(h) => match self.inner.get_new_goal(h.clone()) {
                        Some(Msg(goal)) => {
                            self.pending = Some(h);
                            return ServerEvent::Goal(goal);
                        }
                        None => tracing::warn!("goal request without a goal"),
                    },
                    Err(e) => tracing::warn!("goal request: {e:?}"),
                },
                c = self.inner.receive_cancel_request() => match c {
                    Ok(c) => {
                        self.cancel = Some(c);
                        return ServerEvent::CancelRequest;
                    }
                    Err(e) => tracing::warn!("cancel request: {e:?}"),
                },
            }
        }
    }

    /// Answers the cancel request [`GoalServer::next`] gave: the goal in progress is canceling
    /// when the request names it (true); a request for other goals cancels none.
    pub async fn answer_cancel(&mut self) -> bool {
        let Some(c) = self.cancel.take() else { return false };
        let ours: Vec<_> = self.current.iter().map(|g| g.goal_id()).filter(|id| c.contains_goal(id)).collect();
        if let Err(e) = self.inner.respond_to_cancel_requests(&c, ours.clone().into_iter()).await {
            tracing::warn!("cancel response: {e:?}");
        }
        !ours.is_empty()
    }

    /// Accepts the goal [`GoalServer::next`] gave and starts executing it.
    pub async fn accept(&mut self) -> crate::Result<()> {
        let h = self.pending.take().ok_or_else(|| crate::RuntimeError::Dds("no goal to accept".into()))?;
        let accepted = self
            .inner
            .accept_goal(h)
            .await
            .map_err(|e| crate::RuntimeError::Dds(format!("accepting a goal: {e:?}")))?;
        let g = self
            .inner
            .start_executing_goal(accepted)
            .await
            .map_err(|e| crate::RuntimeError::Dds(format!("executing a goal: {e:?}")))?;
        self.current = Some(g);
        Ok(())
    }

    /// Rejects the goal [`GoalServer::next`] gave.
    pub async fn reject(&mut self) {
        if let Some(h) = self.pending.take()
            && let Err(e) = self.inner.reject_goal(h).await
        {
            tracing::warn!("rejecting a goal: {e:?}");
        }
    }

    /// Feedback for the goal in progress (none: ignored).
    pub fn feedback(&self, feedback: F) {
        let Some(g) = self.current.clone() else { return };
        let server = self.inner.clone();
        tokio::task::spawn_local(async move {
            if let Err(e) = server.publish_feedback(g, Msg(feedback)).await {
                tracing::warn!("feedback: {e:?}");
            }
        });
    }

    /// Ends the goal in progress with `result`; it goes out when the client asks for it.
    pub fn finish(&mut self, end: GoalEnd, result: R) {
        use ros2_client::action::GoalEndStatus as E;
        let Some(g) = self.current.take() else { return };
        let end = match end {
            GoalEnd::Succeeded => E::Succeeded,
            GoalEnd::Aborted => E::Aborted,
            GoalEnd::Canceled => E::Canceled,
        };
        let server = self.inner.clone();
        tokio::task::spawn_local(async move {
            if let Err(e) = server.send_result_response(g, end, Msg(result)).await {
                tracing::warn!("result: {e:?}");
            }
        });
    }
}

/// How often [`wait_for_service`] reads the node's match map again.
const REARM: std::time::Duration = std::time::Duration::from_millis(500);

/// Completes once `client`'s request writer and reply reader are matched. ros2-client's own
/// wait reads the node's match map again only when a discovery event reaches its 8-slot
/// channel, which drops events when full (a burst of discovery while the waiting task does not
/// run), so a dropped match could leave it waiting for good; a fresh wait reads the map first.
/// `tests/action_wait.rs` starves a wait that way.
pub(crate) async fn wait_for_service<Req, Resp>(client: &ros2_client::Client<Req, Resp>, node: &ros2_client::Node)
where
    Req: ros2_client::Message + 'static,
    Resp: ros2_client::Message + 'static,
{
    while tokio::time::timeout(REARM, client.wait_for_service(node)).await.is_err() {}
}

/// An action client: send a goal, follow its feedback, get its result, cancel it.
pub struct GoalClient<G: RosMessage, R: RosMessage, F: RosMessage> {
    inner: ActionClient<G, R, F>,
}

impl<G: RosMessage + 'static, R: RosMessage + 'static, F: RosMessage + 'static> GoalClient<G, R, F> {
    pub(crate) fn new(inner: ActionClient<G, R, F>) -> Self {
        GoalClient { inner }
    }

    /// Completes once the server's goal and result services are matched (it does not give up:
    /// bound it with a timeout).
    pub async fn wait_for_server(&self, node: &mut crate::RosNode) {
        let raw = node.raw();
        wait_for_service(self.inner.goal_client(), raw).await;
        wait_for_service(self.inner.result_client(), raw).await;
    }

    /// Sends a goal: its id and whether the server accepted it.
    pub async fn send_goal(&self, goal: G) -> crate::Result<(GoalId, bool)> {
        let (id, resp) = self
            .inner
            .async_send_goal(Msg(goal))
            .await
            .map_err(|e| crate::RuntimeError::Dds(format!("sending a goal: {e:?}")))?;
        Ok((GoalId(id), resp.accepted))
    }

    /// The goal's feedback as it comes (other goals' feedback is skipped).
    pub fn feedback(&self, id: GoalId) -> impl futures::Stream<Item = F> + '_ {
        use futures::StreamExt;
        self.inner.feedback_stream(id.0).filter_map(|f| async move { f.ok().map(|Msg(f)| f) })
    }

    /// The goal's end status and result (completes when the server ends the goal).
    pub async fn result(&self, id: GoalId) -> crate::Result<(GoalStatus, R)> {
        let (status, Msg(r)) = self
            .inner
            .async_request_result(id.0)
            .await
            .map_err(|e| crate::RuntimeError::Dds(format!("result request: {e:?}")))?;
        Ok((status.into(), r))
    }

    /// Asks the server to cancel the goal; true when it says the goal is canceling.
    pub async fn cancel(&self, id: GoalId) -> crate::Result<bool> {
        let r = self
            .inner
            .async_cancel_goal(id.0, ros2_client::builtin_interfaces::Time::ZERO)
            .await
            .map_err(|e| crate::RuntimeError::Dds(format!("cancel request: {e:?}")))?;
        Ok(!r.goals_canceling.is_empty())
    }
}
