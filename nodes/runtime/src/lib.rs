//! sononav-runtime: the one crate that talks to ROS 2 (ros2-client over RustDDS).
//!
//! Inputs: the process environment (`ROS_DOMAIN_ID`, `ROS_AUTOMATIC_DISCOVERY_RANGE`,
//! `ROS_LOCALHOST_ONLY`), the ROS 2 command line (`--ros-args -p name:=value -r from:=to
//! --params-file FILE`) and a typed `Config` struct per node.
//! Outputs: a [`RosNode`] with typed publishers and subscriptions of `sononav_msgs` types on
//! standard ROS 2 topics (`rt/` prefix, `pkg::msg::dds_::Type_` names), ROS 2 parameters that
//! `ros2 param list/get` see, `/rosout` logging via `tracing`, ROS time or sim time (ns), and a
//! shutdown signal on SIGINT/SIGTERM.
//!
//! Cores never import this crate; node `main.rs` files do. It is the only crate that depends on
//! ros2-client and rustdds and re-exports neither (`tests/architecture.rs`): [`io`] merges a
//! node's inputs, [`action`] wraps the action server and client.

pub mod action;
pub mod args;
pub mod discovery;
pub mod io;
pub mod logging;
pub mod node;
pub mod params;
pub mod qos;
pub mod raw;
pub mod value;

pub use args::RosArgs;
pub use discovery::DiscoveryConfig;
pub use io::{Inputs, MapNode};
pub use node::{ConfigUpdates, Publisher, RosNode, Shutdown, Subscription, shutdown_signal};
pub use params::{Live, ParamValue};
pub use raw::{RawMessage, RawPublisher, RawSample, RawSubscription};

/// Everything that can go wrong while starting or running a node.
#[derive(Debug, thiserror::Error)]
pub enum RuntimeError {
    #[error("invalid environment variable {name}={value:?}: {reason}")]
    Env { name: &'static str, value: String, reason: String },
    #[error("invalid command-line argument {arg:?}: {reason}")]
    Args { arg: String, reason: String },
    #[error("cannot read params file {path}: {reason}")]
    ParamsFile { path: String, reason: String },
    #[error("unknown parameter {name:?} for node {node} (known: {known})")]
    UnknownParameter { name: String, node: String, known: String },
    #[error("parameter {name:?} has the wrong type: expected {expected}, got {got}")]
    ParameterType { name: String, expected: String, got: String },
    #[error("invalid configuration: {0}")]
    Config(String),
    #[error("invalid ROS name {name:?}: {reason}")]
    Name { name: String, reason: String },
    #[error("DDS error: {0}")]
    Dds(String),
}

pub type Result<T, E = RuntimeError> = std::result::Result<T, E>;
