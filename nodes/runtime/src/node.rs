//! A ROS 2 node: DDS context on the right networks, parameters, typed topics, time, shutdown.

use crate::action::{GoalClient, GoalServer};
use crate::args::RosArgs;
use crate::discovery::DiscoveryConfig;
use crate::params::{self, ParamValue};
use crate::{Result, RuntimeError, logging};
use futures::StreamExt;
use ros2_client::{Context, MessageTypeName, Name, NodeName, NodeOptions, QosProfile};
use serde::{Serialize, de::DeserializeOwned};
use sononav_msgs::RosMessage as Msg;
use sononav_msgs::RosMessage;
use sononav_msgs::builtin_interfaces::Time;
use std::collections::BTreeMap;
use std::net::{IpAddr, Ipv4Addr};

/// Creates the DDS context: loopback-only when the environment asks for it.
pub fn create_context(cfg: &DiscoveryConfig) -> Result<Context> {
    let mut builder = rustdds::DomainParticipantBuilder::new(cfg.domain_id);
    if cfg.localhost_only {
        builder = builder.with_only_networks([IpAddr::V4(Ipv4Addr::LOCALHOST)]);
    }
    let dp = builder.build().map_err(|e| RuntimeError::Dds(format!("cannot create DDS participant: {e:?}")))?;
    Context::from_domain_participant(dp).map_err(|e| RuntimeError::Dds(format!("cannot create ROS context: {e:?}")))
}

/// Splits an absolute ROS name into a ros2-client [`Name`].
fn ros_name(absolute: &str) -> Result<Name> {
    let (ns, base) = absolute.rsplit_once('/').unwrap_or(("", absolute));
    let ns = if ns.is_empty() { "/" } else { ns };
    Name::new(ns, base).map_err(|e| RuntimeError::Name { name: absolute.into(), reason: format!("{e:?}") })
}

/// `rt/us/image` + `sensor_msgs::msg::dds_::Image_` → (`/us/image`, `sensor_msgs/msg/Image`).
pub fn ros_topic_and_type(dds_topic: &str, dds_type: &str) -> Option<(String, String)> {
    let topic = dds_topic.strip_prefix("rt")?;
    let parts: Vec<&str> = dds_type.split("::").collect();
    match parts.as_slice() {
        [pkg, kind, "dds_", name] if name.ends_with('_') => {
            Some((topic.to_string(), format!("{pkg}/{kind}/{}", &name[..name.len() - 1])))
        }
        _ => None,
    }
}

/// Configurations accepted through `ros2 param set`, in order, for the node to apply.
pub struct ConfigUpdates<C>(tokio::sync::mpsc::UnboundedReceiver<C>);

impl<C> ConfigUpdates<C> {
    /// The next accepted configuration (pending forever on a node without live parameters).
    pub async fn recv(&mut self) -> C {
        match self.0.recv().await {
            Some(c) => c,
            None => std::future::pending().await,
        }
    }
}

/// What a node's configuration must be: serde both ways, sendable to the parameter services.
pub trait NodeConfig: Serialize + DeserializeOwned + Send + 'static {}
impl<C: Serialize + DeserializeOwned + Send + 'static> NodeConfig for C {}

/// A running ROS 2 node (spinner on its own thread; dropped → leaves the graph at once).
pub struct RosNode {
    node: ros2_client::Node,
    name: String,
    namespace: String,
    args: RosArgs,
    params: BTreeMap<String, ParamValue>,
    // Field order is drop order: the node (its drop tells the spinner to stop), then the
    // spinner (waited for), then the context, so the participant goes with the last handle.
    _spinner: SpinnerThread,
    _context: Context,
}

/// How long a parameter call waits for its reply before it asks again.
const PARAMETER_RETRY: std::time::Duration = std::time::Duration::from_millis(500);

/// How long a dropped node waits for its spinner before it leaves without it.
const SPINNER_STOP_WAIT: std::time::Duration = std::time::Duration::from_secs(2);

/// The spinner's thread, waited for when dropped. The thread holds a handle on the DDS
/// participant: while it runs, the participant outlives `main` and is never dropped, RustDDS
/// never disposes it and its endpoints, and peers keep the node until its lease runs out
/// (50 s). Waiting lets the participant go with the node.
struct SpinnerThread(Option<std::thread::JoinHandle<()>>);

impl Drop for SpinnerThread {
    fn drop(&mut self) {
        let Some(thread) = self.0.take() else { return };
        let deadline = std::time::Instant::now() + SPINNER_STOP_WAIT;
        while !thread.is_finished() && std::time::Instant::now() < deadline {
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        if thread.is_finished() {
            let _ = thread.join();
        } else {
            tracing::warn!("the ROS spinner did not stop within {SPINNER_STOP_WAIT:?}; leaving without it");
        }
    }
}

impl RosNode {
    /// Starts a node named `default_name` (unless `-r __node:=` renames it), resolving its
    /// `Config` from `defaults`, params files and `-p`, and declaring every field as a ROS 2
    /// parameter. Returns the node and the resolved configuration.
    /// Its parameters are read-only while it runs: `ros2 param set` of a new value is refused
    /// with that reason (see [`RosNode::start_live`] for nodes that apply changes).
    pub fn start<C: NodeConfig>(default_name: &str, args: RosArgs, defaults: &C) -> Result<(RosNode, C)> {
        let discovery = DiscoveryConfig::from_env()?;
        Self::start_in(&discovery, default_name, args, defaults)
    }

    /// Like [`RosNode::start`], and `ros2 param set` of a parameter in `live` is validated as a
    /// whole configuration by `live.validate`, then delivered on the returned [`ConfigUpdates`]
    /// for the node to use; anything else is refused with the reason.
    pub fn start_live<C: NodeConfig>(
        default_name: &str,
        args: RosArgs,
        defaults: &C,
        live: params::Live<C>,
    ) -> Result<(RosNode, C, ConfigUpdates<C>)> {
        let discovery = DiscoveryConfig::from_env()?;
        Self::start_live_in(&discovery, default_name, args, defaults, live)
    }

    /// Like [`RosNode::start`], on an explicit domain and discovery range.
    pub fn start_in<C: NodeConfig>(
        discovery: &DiscoveryConfig,
        default_name: &str,
        args: RosArgs,
        defaults: &C,
    ) -> Result<(RosNode, C)> {
        let (node, cfg, _) = Self::start_live_in(discovery, default_name, args, defaults, params::Live::none())?;
        Ok((node, cfg))
    }

    /// Like [`RosNode::start_live`], on an explicit domain and discovery range.
    pub fn start_live_in<C: NodeConfig>(
        discovery: &DiscoveryConfig,
        default_name: &str,
        args: RosArgs,
        defaults: &C,
        live: params::Live<C>,
    ) -> Result<(RosNode, C, ConfigUpdates<C>)> {
        logging::init(args.log_level.as_deref());
        let name = args.node_name.clone().unwrap_or_else(|| default_name.to_string());
        let namespace = args.namespace.clone().unwrap_or_else(|| "/".to_string());
        let fqn = crate::args::absolute_name(&namespace, &name);
        let resolved = params::resolve(&fqn, &args, defaults)?;
        let context = create_context(discovery)?;

        let current = std::sync::Arc::new(std::sync::Mutex::new(resolved.values.clone()));
        let live = std::sync::Arc::new(live);
        let (tx, rx) = tokio::sync::mpsc::unbounded_channel();
        let mut options = NodeOptions::new().enable_rosout(true).start_parameter_services(true);
        for (k, v) in &resolved.values {
            options = options.declare_parameter(k, v.to_ros2());
        }
        let (cur, lv) = (current.clone(), live.clone());
        options = options.parameter_validator(Box::new(move |name, value| {
            let values = cur.lock().unwrap_or_else(|e| e.into_inner());
            params::decide_set(&lv, &values, name, &ParamValue::from_ros2(value)).map(|_| ()).map_err(|r| r.0)
        }));
        // Applying runs after the validator accepted: record the value, hand the node its new
        // configuration.
        options = options.parameter_set_action(Box::new(move |name, value| {
            let mut values = current.lock().unwrap_or_else(|e| e.into_inner());
            let (next, cfg) =
                params::decide_set(&live, &values, name, &ParamValue::from_ros2(value)).map_err(|r| r.0)?;
            *values = next;
            if let Some(cfg) = cfg {
                tracing::info!("parameter {name} set to {:?}", ParamValue::from_ros2(value));
                let _ = tx.send(cfg);
            }
            Ok(())
        }));
        let node_name = NodeName::new(&namespace, &name)
            .map_err(|e| RuntimeError::Name { name: fqn.clone(), reason: format!("{e:?}") })?;
        let mut node = context
            .new_node(node_name, options)
            .map_err(|e| RuntimeError::Dds(format!("cannot create node {fqn}: {e:?}")))?;
        let spinner = node.spinner().map_err(|e| RuntimeError::Dds(format!("cannot start spinner: {e:?}")))?;
        let spinner = std::thread::Builder::new()
            .name(format!("{name}-spin"))
            .spawn(move || {
                if let Err(e) = futures::executor::block_on(spinner.spin()) {
                    tracing::error!("ROS spinner stopped: {e:?}");
                }
            })
            .map_err(|e| RuntimeError::Dds(format!("cannot spawn spinner thread: {e}")))?;
        logging::attach(node.logging_handle(), name.clone());
        tracing::debug!(
            "node {fqn} on domain {} ({})",
            discovery.domain_id,
            if discovery.localhost_only { "loopback only" } else { "all interfaces" }
        );
        let config = resolved.config;
        Ok((
            RosNode {
                node,
                name,
                namespace,
                args,
                params: resolved.values,
                _spinner: SpinnerThread(Some(spinner)),
                _context: context,
            },
            config,
            ConfigUpdates(rx),
        ))
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    /// `ros2 param set` from here: sets `name` on the node `target` (`/ns/name`) through its
    /// `set_parameters` service. `Ok(Err(reason))` when that node refuses the value.
    pub async fn set_parameter_of(
        &mut self,
        target: &str,
        name: &str,
        value: &ParamValue,
        timeout: std::time::Duration,
    ) -> Result<std::result::Result<(), params::Refused>> {
        use ros2_client::rcl_interfaces::{SetParametersRequest, SetParametersResponse};
        let param = ros2_client::parameters::Parameter { name: name.to_string(), value: value.to_ros2() };
        let request = SetParametersRequest { parameter: vec![param.into()] };
        let response: SetParametersResponse = self.call_parameters(target, "SetParameters", request, timeout).await?;
        let r = response
            .results
            .first()
            .ok_or_else(|| RuntimeError::Dds(format!("{target}/set_parameters: empty answer")))?;
        Ok(if r.successful { Ok(()) } else { Err(params::Refused(r.reason.clone())) })
    }

    /// `ros2 param get` from here: the value of `name` on the node `target`.
    pub async fn parameter_of(&mut self, target: &str, name: &str, timeout: std::time::Duration) -> Result<ParamValue> {
        use ros2_client::rcl_interfaces::{GetParametersRequest, GetParametersResponse};
        let request = GetParametersRequest { names: vec![name.into()] };
        let response: GetParametersResponse = self.call_parameters(target, "GetParameters", request, timeout).await?;
        let v = response.values.into_iter().next();
        let v = v.ok_or_else(|| RuntimeError::Dds(format!("{target}/get_parameters: empty answer")))?;
        Ok(ParamValue::from_ros2(&v.into()))
    }

    /// One call of the parameter service `kind` of the node `target`, each wait bounded.
    async fn call_parameters<Req, Resp>(
        &mut self,
        target: &str,
        kind: &str,
        request: Req,
        timeout: std::time::Duration,
    ) -> Result<Resp>
    where
        Req: ros2_client::Message + Clone + 'static,
        Resp: ros2_client::Message + 'static,
    {
        let client = self.parameter_client::<Req, Resp>(target, kind)?;
        let dds = |e: String| RuntimeError::Dds(format!("{target} {kind}: {e}"));
        tokio::time::timeout(timeout, crate::action::wait_for_service(&client, &self.node))
            .await
            .map_err(|_| dds(format!("no such service within {timeout:?}")))?;
        // A fresh client's reply reader may not be matched by the server's reply writer yet
        // when `wait_for_service` returns (it sees only this side): a reply sent then is lost.
        // Parameter requests are idempotent, so ask again until the deadline.
        let deadline = tokio::time::Instant::now() + timeout;
        loop {
            let id = client.async_send_request(request.clone()).await.map_err(|e| dds(format!("{e:?}")))?;
            let wait = PARAMETER_RETRY.min(deadline.saturating_duration_since(tokio::time::Instant::now()));
            match tokio::time::timeout(wait, client.async_receive_response(id)).await {
                Ok(reply) => return reply.map_err(|e| dds(format!("{e:?}"))),
                Err(_) if tokio::time::Instant::now() < deadline => continue,
                Err(_) => return Err(dds(format!("no answer within {timeout:?}"))),
            }
        }
    }

    fn parameter_client<Req, Resp>(&mut self, target: &str, kind: &str) -> Result<ros2_client::Client<Req, Resp>>
    where
        Req: ros2_client::Message + Clone + 'static,
        Resp: ros2_client::Message + 'static,
    {
        let service = format!("{}_parameters", kind.trim_end_matches("Parameters").to_lowercase());
        let name = Name::new(target, &service)
            .map_err(|e| RuntimeError::Name { name: format!("{target}/{service}"), reason: format!("{e:?}") })?;
        let qos = QosProfile::publisher_default().history(ros2_client::qos::History::KeepLast { depth: 1 });
        self.node
            .create_client(
                ros2_client::ServiceMapping::Enhanced,
                &name,
                &ros2_client::ServiceTypeName::new("rcl_interfaces", kind),
                qos.clone(),
                qos,
            )
            .map_err(|e| RuntimeError::Dds(format!("cannot create a client of {target}/{service}: {e:?}")))
    }

    /// `/namespace/name`.
    pub fn fully_qualified_name(&self) -> String {
        crate::args::absolute_name(&self.namespace, &self.name)
    }

    /// The topic `topic` resolves to after namespace and remaps.
    pub fn resolve_topic(&self, topic: &str) -> String {
        self.args.remap_topic(&self.name, &self.namespace, topic)
    }

    /// The value a parameter had at start-up (or as set since through the parameter services).
    pub fn parameter(&self, name: &str) -> Option<ParamValue> {
        self.node.get_parameter(name).map(|v| ParamValue::from_ros2(&v)).or_else(|| self.params.get(name).cloned())
    }

    /// ROS time now: the `/clock` time when `use_sim_time` is true, else the system clock.
    pub fn now(&self) -> Time {
        Time::from_nanos(self.node.time_now().to_nanos())
    }

    fn topic<T: RosMessage>(&self, topic: &str, qos: &QosProfile) -> Result<(rustdds::Topic, String)> {
        self.create_named_topic(topic, MessageTypeName::new(T::PACKAGE, T::NAME), qos)
    }

    /// The DDS participant under this node (for untyped readers and writers).
    pub(crate) fn domain_participant(&self) -> rustdds::DomainParticipant {
        self._context.domain_participant()
    }

    pub(crate) fn create_named_topic(
        &self,
        topic: &str,
        ty: MessageTypeName,
        qos: &QosProfile,
    ) -> Result<(rustdds::Topic, String)> {
        let resolved = self.resolve_topic(topic);
        let name = ros_name(&resolved)?;
        let t = self
            .node
            .create_topic(&name, ty, qos)
            .map_err(|e| RuntimeError::Dds(format!("cannot create topic {resolved}: {e:?}")))?;
        Ok((t, resolved))
    }

    /// A typed publisher on `topic` (after remaps).
    pub fn publisher<T: RosMessage>(&mut self, topic: &str, qos: QosProfile) -> Result<Publisher<T>> {
        let (t, topic) = self.topic::<T>(topic, &qos)?;
        let inner = self.node.create_publisher::<T>(&t, Some(qos)).map_err(|e| cannot("publisher", &topic, e))?;
        Ok(Publisher { inner, topic })
    }

    /// A typed subscription on `topic` (after remaps).
    pub fn subscription<T: RosMessage>(&mut self, topic: &str, qos: QosProfile) -> Result<Subscription<T>> {
        let (t, topic) = self.topic::<T>(topic, &qos)?;
        let inner = self.node.create_subscription::<T>(&t, Some(qos)).map_err(|e| cannot("subscription", &topic, e))?;
        Ok(Subscription { inner, topic })
    }

    /// Number of matched subscribers of a resolved topic name seen by discovery.
    pub fn subscriber_count(&self, topic: &str) -> usize {
        self.node.subscription_count(&self.resolve_topic(topic))
    }

    /// Number of matched publishers of a resolved topic name seen by discovery.
    pub fn publisher_count(&self, topic: &str) -> usize {
        self.node.publisher_count(&self.resolve_topic(topic))
    }

    /// Topics seen by DDS discovery as ROS names and types (`/us/image`,
    /// `sensor_msgs/msg/Image`); topics that are not ROS 2 topics are left out.
    pub fn discovered_topics(&self) -> Vec<(String, String)> {
        self.domain_participant()
            .discovered_topics()
            .iter()
            .filter_map(|t| ros_topic_and_type(t.topic_name(), t.type_name()))
            .collect()
    }

    /// The action server `name` (after remaps) of the action `ty` (`pkg/action/Type`).
    pub fn action_server<G: Msg, R: Msg, F: Msg>(&mut self, name: &str, ty: &str) -> Result<GoalServer<G, R, F>> {
        let resolved = self.resolve_topic(name);
        let n = ros_name(&resolved)?;
        let server = self
            .node
            .create_action_server(crate::action::service_mapping(), &n, &action_type(ty)?, crate::action::server_qos())
            .map_err(|e| RuntimeError::Dds(format!("cannot create action server {resolved}: {e:?}")))?;
        Ok(GoalServer::new(ros2_client::action::AsyncActionServer::new(server)))
    }

    /// A client of the action `name` (after remaps) of type `ty` (`pkg/action/Type`).
    pub fn action_client<G: Msg, R: Msg, F: Msg>(&mut self, name: &str, ty: &str) -> Result<GoalClient<G, R, F>> {
        let resolved = self.resolve_topic(name);
        let n = ros_name(&resolved)?;
        self.node
            .create_action_client(crate::action::service_mapping(), &n, &action_type(ty)?, crate::action::client_qos())
            .map(GoalClient::new)
            .map_err(|e| RuntimeError::Dds(format!("cannot create action client {resolved}: {e:?}")))
    }

    /// The underlying ros2-client node (for this crate's services and actions only).
    pub(crate) fn raw(&mut self) -> &mut ros2_client::Node {
        &mut self.node
    }
}

/// `pkg/action/Type` (or `pkg/Type`) as ros2-client names an action type.
fn action_type(ty: &str) -> Result<ros2_client::ActionTypeName> {
    let parts: Vec<&str> = ty.split('/').collect();
    match parts[..] {
        [pkg, "action", name] | [pkg, name] if !pkg.is_empty() && !name.is_empty() => {
            Ok(ros2_client::ActionTypeName::new(pkg, name))
        }
        _ => Err(RuntimeError::Name { name: ty.into(), reason: "an action type is pkg/action/Type".into() }),
    }
}

/// A DDS entity that could not be made.
fn cannot(what: &str, topic: &str, e: impl std::fmt::Debug) -> RuntimeError {
    RuntimeError::Dds(format!("cannot create {what} on {topic}: {e:?}"))
}

/// A typed publisher.
pub struct Publisher<T: RosMessage> {
    inner: ros2_client::Publisher<T>,
    topic: String,
}

impl<T: RosMessage> Publisher<T> {
    pub fn topic(&self) -> &str {
        &self.topic
    }

    /// Publishes without waiting (reliable writers may block briefly when the window is full).
    pub fn publish(&self, msg: T) -> Result<()> {
        self.inner.publish(msg).map_err(|e| RuntimeError::Dds(format!("publish on {}: {e:?}", self.topic)))
    }

    pub async fn publish_async(&self, msg: T) -> Result<()> {
        self.inner.async_publish(msg).await.map_err(|e| RuntimeError::Dds(format!("publish on {}: {e:?}", self.topic)))
    }

    /// Matched subscriptions right now.
    pub fn subscription_count(&self, node: &RosNode) -> usize {
        self.inner.get_subscription_count(&node.node)
    }
}

/// A typed subscription. Undecodable samples are reported and skipped, never fatal.
pub struct Subscription<T: RosMessage> {
    inner: ros2_client::Subscription<T>,
    topic: String,
}

impl<T: RosMessage> Subscription<T> {
    pub fn topic(&self) -> &str {
        &self.topic
    }

    /// The next message (waits). Malformed samples are logged and skipped.
    pub async fn recv(&self) -> T {
        loop {
            match self.inner.async_take().await {
                Ok((msg, _info)) => return msg,
                Err(e) => tracing::warn!("dropped a malformed {} on {}: {e:?}", T::type_name(), self.topic),
            }
        }
    }

    /// A message if one is waiting.
    pub fn try_recv(&self) -> Option<T> {
        loop {
            match self.inner.take() {
                Ok(Some((msg, _))) => return Some(msg),
                Ok(None) => return None,
                Err(e) => tracing::warn!("dropped a malformed {} on {}: {e:?}", T::type_name(), self.topic),
            }
        }
    }

    /// The messages as a stream (malformed samples skipped).
    pub fn stream(&self) -> impl futures::Stream<Item = T> + '_ {
        self.inner.async_stream().filter_map(|r| async move {
            match r {
                Ok((m, _)) => Some(m),
                Err(e) => {
                    tracing::warn!("dropped a malformed {}: {e:?}", T::type_name());
                    None
                }
            }
        })
    }
}

/// SIGINT/SIGTERM listener. Create it once at start-up: signals that arrive while the node
/// is busy are kept and reported by the next [`Shutdown::recv`] (a listener created later
/// would miss them).
pub struct Shutdown {
    int: tokio::signal::unix::Signal,
    term: tokio::signal::unix::Signal,
}

impl Shutdown {
    /// Installs the handlers (needs a tokio runtime).
    pub fn new() -> Result<Self> {
        use tokio::signal::unix::{SignalKind, signal};
        let err = |e: std::io::Error| RuntimeError::Dds(format!("cannot install signal handlers: {e}"));
        Ok(Shutdown {
            int: signal(SignalKind::interrupt()).map_err(err)?,
            term: signal(SignalKind::terminate()).map_err(err)?,
        })
    }

    /// Resolves at the first SIGINT or SIGTERM since creation (or since the last call).
    pub async fn recv(&mut self) {
        tokio::select! {
            _ = self.int.recv() => tracing::info!("SIGINT: shutting down"),
            _ = self.term.recv() => tracing::info!("SIGTERM: shutting down"),
        }
    }
}

/// Resolves when the process receives SIGINT or SIGTERM (needs a tokio runtime).
pub async fn shutdown_signal() {
    match Shutdown::new() {
        Ok(mut s) => s.recv().await,
        Err(e) => {
            tracing::warn!("{e}; Ctrl-C ends the process abruptly");
            std::future::pending().await
        }
    }
}

#[cfg(test)]
mod name_tests {
    use super::ros_topic_and_type;

    #[test]
    fn action_types_are_named_as_ros_names_them() {
        assert!(super::action_type("sononav_msgs/action/AcquireView").is_ok());
        assert!(super::action_type("sononav_msgs/AcquireView").is_ok());
        for bad in ["AcquireView", "/action/AcquireView", "a/b/c/d", "sononav_msgs/"] {
            assert!(super::action_type(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn dds_names_map_to_ros_names() {
        assert_eq!(
            ros_topic_and_type("rt/us/image", "sensor_msgs::msg::dds_::Image_"),
            Some(("/us/image".into(), "sensor_msgs/msg/Image".into()))
        );
        assert_eq!(
            ros_topic_and_type("ros_discovery_info", "rmw_dds_common::msg::dds_::ParticipantEntitiesInfo_"),
            None
        );
        assert_eq!(ros_topic_and_type("rt/x", "NotROS"), None);
    }
}
