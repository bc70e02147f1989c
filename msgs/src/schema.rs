//! rosbag2 `ros2msg` schema texts, built from the `.msg` sources under `msg/`.
//!
//! Layout (rosbag2's `LocalMessageDefinitionSource`): the root definition, then for each
//! dependency not yet written — depth first, dependencies of a definition in sorted order —
//! a line of 80 `=`, a line `MSG: pkg/Type`, and that definition.

use std::collections::{BTreeMap, BTreeSet};

/// Schema lookup or parse failure.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SchemaError {
    #[error("no definition known for {0:?}")]
    Unknown(String),
    #[error("malformed type {ty:?} in the definition of {owner}")]
    BadType { owner: String, ty: String },
    #[error("malformed schema text: section header {0:?} is not `MSG: pkg/Type`")]
    BadSection(String),
}

const ACQUIRE_VIEW: &str = include_str!("../msg/sononav_msgs/AcquireView.action");

macro_rules! defs {
    ($($pkg:literal / $name:literal),* $(,)?) => {
        &[$((concat!($pkg, "/", $name), include_str!(concat!("../msg/", $pkg, "/", $name, ".msg")))),*]
    };
}

/// Every `.msg` definition in the crate, keyed `pkg/Type`.
static MSG_DEFINITIONS: &[(&str, &str)] = defs![
    "builtin_interfaces" / "Time",
    "builtin_interfaces" / "Duration",
    "std_msgs" / "Header",
    "std_msgs" / "String",
    "rosgraph_msgs" / "Clock",
    "geometry_msgs" / "Point",
    "geometry_msgs" / "Quaternion",
    "geometry_msgs" / "Pose",
    "geometry_msgs" / "PoseStamped",
    "geometry_msgs" / "Vector3",
    "geometry_msgs" / "Wrench",
    "geometry_msgs" / "WrenchStamped",
    "geometry_msgs" / "Twist",
    "geometry_msgs" / "TwistStamped",
    "geometry_msgs" / "Transform",
    "geometry_msgs" / "TransformStamped",
    "tf2_msgs" / "TFMessage",
    "std_msgs" / "ColorRGBA",
    "sensor_msgs" / "CompressedImage",
    "visualization_msgs" / "UVCoordinate",
    "visualization_msgs" / "MeshFile",
    "visualization_msgs" / "Marker",
    "visualization_msgs" / "MarkerArray",
    "sensor_msgs" / "Image",
    "sensor_msgs" / "JointState",
    "lbr_fri_idl" / "LBRState",
    "lbr_fri_idl" / "LBRWrenchCommand",
    "lbr_fri_idl" / "LBRJointPositionCommand",
    "sononav_msgs" / "NavigationQ",
    "sononav_msgs" / "ViewRecognition",
    "sononav_msgs" / "ScanStatus",
    "sononav_msgs" / "RoiConfidence",
];

/// ROS names of every known definition (`pkg/msg/Type`, and `pkg/action/Type_Part` for the
/// action parts).
pub fn known_types() -> Vec<String> {
    let mut v: Vec<String> = MSG_DEFINITIONS
        .iter()
        .map(|(n, _)| {
            let (pkg, ty) = n.split_once('/').expect("pkg/Type keys");
            format!("{pkg}/msg/{ty}")
        })
        .collect();
    for part in ["Goal", "Result", "Feedback"] {
        v.push(format!("sononav_msgs/action/AcquireView_{part}"));
    }
    v
}

/// The definition text of `pkg/Type` (also accepts `pkg/msg/Type` and `pkg/action/Type`).
pub fn definition(full_name: &str) -> Option<String> {
    let key = normalize(full_name)?;
    if let Some((_, text)) = MSG_DEFINITIONS.iter().find(|(n, _)| *n == key) {
        return Some((*text).to_string());
    }
    let part = key.strip_prefix("sononav_msgs/AcquireView_")?;
    let idx = ["Goal", "Result", "Feedback"].iter().position(|p| *p == part)?;
    action_parts(ACQUIRE_VIEW).get(idx).cloned()
}

/// Splits a `.action` text into its goal, result and feedback definitions.
pub fn action_parts(text: &str) -> Vec<String> {
    let mut parts = vec![String::new()];
    for line in text.lines() {
        if line.trim() == "---" {
            parts.push(String::new());
        } else {
            let cur = parts.last_mut().expect("non-empty");
            cur.push_str(line);
            cur.push('\n');
        }
    }
    parts
}

/// `pkg/msg/Type` or `pkg/Type` → `pkg/Type`.
fn normalize(name: &str) -> Option<String> {
    let parts: Vec<&str> = name.split('/').collect();
    match parts.as_slice() {
        [pkg, ty] if !pkg.is_empty() && !ty.is_empty() => Some(format!("{pkg}/{ty}")),
        [pkg, "msg" | "action" | "srv", ty] if !pkg.is_empty() && !ty.is_empty() => Some(format!("{pkg}/{ty}")),
        _ => None,
    }
}

const PRIMITIVES: &[&str] = &[
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32", "uint32", "int64",
    "uint64", "string", "wstring",
];

/// The non-primitive types a definition refers to, resolved to `pkg/Type`, sorted.
pub fn dependencies(owner: &str, text: &str) -> Result<BTreeSet<String>, SchemaError> {
    let pkg = owner.split('/').next().unwrap_or_default();
    let mut deps = BTreeSet::new();
    for line in text.lines() {
        let code = line.split('#').next().unwrap_or_default().trim();
        let Some(ty) = code.split_whitespace().next() else {
            continue;
        };
        // Strip array (`[]`, `[N]`, `[<=N]`) and bounded-string (`string<=N`) suffixes.
        let base = ty.split('[').next().unwrap_or_default();
        let base = base.split("<=").next().unwrap_or_default();
        if base.is_empty() {
            return Err(SchemaError::BadType { owner: owner.into(), ty: ty.into() });
        }
        if PRIMITIVES.contains(&base) {
            continue;
        }
        let resolved = if base.contains('/') {
            normalize(base).ok_or_else(|| SchemaError::BadType { owner: owner.into(), ty: ty.into() })?
        } else {
            format!("{pkg}/{base}")
        };
        deps.insert(resolved);
    }
    Ok(deps)
}

/// The full rosbag2 `ros2msg` schema text of `pkg/Type` (or `pkg/msg/Type`).
pub fn ros2msg_schema(full_name: &str) -> Result<String, SchemaError> {
    let root = normalize(full_name).ok_or_else(|| SchemaError::Unknown(full_name.into()))?;
    let mut seen = BTreeSet::new();
    append(&root, &mut seen)
}

fn append(name: &str, seen: &mut BTreeSet<String>) -> Result<String, SchemaError> {
    let text = definition(name).ok_or_else(|| SchemaError::Unknown(name.into()))?;
    let mut out = text.clone();
    for dep in dependencies(name, &text)? {
        if seen.insert(dep.clone()) {
            let dep_text = append(&dep, seen)?;
            out.push('\n');
            out.push_str(&"=".repeat(80));
            out.push_str("\nMSG: ");
            out.push_str(&dep);
            out.push('\n');
            out.push_str(&dep_text);
        }
    }
    Ok(out)
}

/// Parses a concatenated `ros2msg` schema into `pkg/Type → definition` (root under `root`).
/// Section order, comments and blank lines do not matter to readers of the result.
pub fn parse_ros2msg_schema(root: &str, text: &str) -> Result<BTreeMap<String, String>, SchemaError> {
    let mut out = BTreeMap::new();
    let mut name = normalize(root).unwrap_or_else(|| root.to_string());
    let mut cur = String::new();
    let mut lines = text.lines().peekable();
    while let Some(line) = lines.next() {
        if line.len() >= 3 && line.chars().all(|c| c == '=') {
            out.insert(std::mem::take(&mut name), std::mem::take(&mut cur));
            let header = lines.next().unwrap_or_default();
            let ty =
                header.strip_prefix("MSG:").map(str::trim).ok_or_else(|| SchemaError::BadSection(header.into()))?;
            name = normalize(ty).ok_or_else(|| SchemaError::BadSection(header.into()))?;
        } else {
            cur.push_str(line);
            cur.push('\n');
        }
    }
    out.insert(name, cur);
    Ok(out)
}
