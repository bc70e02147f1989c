//! sononav-msgs: the ROS 2 wire types sononav speaks, as plain serde structs.
//!
//! Inputs/outputs: Rust values ⇄ CDR bytes ([`cdr`]) laid out exactly as ROS 2 Jazzy
//! (rmw_cyclonedds / rmw_fastrtps / rosbag2) lays them out, and rosbag2 `ros2msg` schema
//! texts ([`schema`]) built from the `.msg` sources under `msg/`.
//! Units are SI (metres, radians, seconds, newtons) unless a field says otherwise.
//!
//! [`topics`] is DESIGN.md §2's topic table; [`node`] the I/O seam of a one-in one-out node.
//!
//! Each type implements [`RosMessage`], which knows its ROS type name
//! (`sensor_msgs/msg/Image`), its DDS type name (`sensor_msgs::msg::dds_::Image_`) and its
//! schema text.

pub mod builtin_interfaces;
pub mod cdr;
pub mod geometry_msgs;
pub mod lbr_fri_idl;
pub mod node;
pub mod schema;
pub mod sensor_msgs;
pub mod sononav_msgs;
pub mod std_msgs;
pub mod tf2_msgs;
pub mod topics;
pub mod visualization_msgs;

pub use cdr::{CdrError, decode, encode};
pub use schema::SchemaError;

use serde::{Serialize, de::DeserializeOwned};

/// A ROS 2 interface type with a fixed wire layout.
pub trait RosMessage: Serialize + DeserializeOwned + Clone + std::fmt::Debug + Send + 'static {
    /// Package, e.g. `sensor_msgs`.
    const PACKAGE: &'static str;
    /// Interface kind: `msg`, or `action` for the parts of an action.
    const KIND: &'static str = "msg";
    /// Type name, e.g. `Image` or `AcquireView_Goal`.
    const NAME: &'static str;

    /// `pkg/msg/Name`, as rosbag2 and `ros2 topic` print it.
    fn type_name() -> String {
        format!("{}/{}/{}", Self::PACKAGE, Self::KIND, Self::NAME)
    }

    /// `pkg::msg::dds_::Name_`, the DDS type name ROS 2 RMWs use.
    fn dds_type_name() -> String {
        format!("{}::{}::dds_::{}_", Self::PACKAGE, Self::KIND, Self::NAME)
    }

    /// The rosbag2 `ros2msg` schema: this definition, then every dependency.
    fn schema_text() -> String {
        schema::ros2msg_schema(&format!("{}/{}", Self::PACKAGE, Self::NAME))
            .expect("every RosMessage has a registered definition (tested)")
    }
}

macro_rules! ros_message {
    ($ty:ty, $pkg:literal, $name:literal) => {
        impl $crate::RosMessage for $ty {
            const PACKAGE: &'static str = $pkg;
            const NAME: &'static str = $name;
        }
    };
    ($ty:ty, $pkg:literal, action, $name:literal) => {
        impl $crate::RosMessage for $ty {
            const PACKAGE: &'static str = $pkg;
            const KIND: &'static str = "action";
            const NAME: &'static str = $name;
        }
    };
}
pub(crate) use ros_message;

/// Finding the third-party reference data (`../shared/data`) from tests.
pub mod testdata {
    use std::path::PathBuf;

    /// `$SONONAV_SHARED_DATA/rel` (default `<workspace>/../shared/data/rel`) if it exists.
    /// When absent, prints why the caller skips — or panics when `CI` is set, so CI never
    /// passes by skipping.
    pub fn shared(rel: &str) -> Option<PathBuf> {
        let base = std::env::var_os("SONONAV_SHARED_DATA")
            .map(PathBuf::from)
            .unwrap_or_else(|| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared/data")));
        let path = base.join(rel);
        if path.exists() {
            return Some(path);
        }
        let msg =
            format!("reference data {} is absent (set SONONAV_SHARED_DATA to the shared/data folder)", path.display());
        if std::env::var_os("CI").is_some() {
            panic!("{msg}; CI is set, so this is a failure, not a skip");
        }
        eprintln!("SKIPPED: {msg}");
        None
    }
}
