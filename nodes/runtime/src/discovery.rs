//! Which networks DDS may use, from the standard ROS 2 environment variables.

use crate::{Result, RuntimeError};

/// DDS domain and discovery range.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DiscoveryConfig {
    pub domain_id: u16,
    /// Bind discovery and user traffic to 127.0.0.1 only.
    pub localhost_only: bool,
}

impl DiscoveryConfig {
    /// From the process environment.
    pub fn from_env() -> Result<Self> {
        Self::from_vars(|k| std::env::var(k).ok())
    }

    /// From any variable lookup (testable without touching the process environment).
    ///
    /// `ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST` or `ROS_LOCALHOST_ONLY=1` → loopback only;
    /// `OFF` is treated as loopback too (no discovery beyond this host). Unset → DDS default.
    pub fn from_vars(get: impl Fn(&str) -> Option<String>) -> Result<Self> {
        let domain_id = match get("ROS_DOMAIN_ID").filter(|v| !v.trim().is_empty()) {
            None => 0,
            Some(v) => {
                let id: u16 = v.trim().parse().map_err(|_| RuntimeError::Env {
                    name: "ROS_DOMAIN_ID",
                    value: v.clone(),
                    reason: "not an integer".into(),
                })?;
                // RTPS port mapping: 7400 + 250 * domain must stay below 65536 (ROS 2 allows 0–232).
                if id > 232 {
                    return Err(RuntimeError::Env {
                        name: "ROS_DOMAIN_ID", value: v, reason: "must be 0–232".into()
                    });
                }
                id
            }
        };
        let range = get("ROS_AUTOMATIC_DISCOVERY_RANGE").map(|v| v.trim().to_ascii_uppercase());
        let range_local = match range.as_deref() {
            None | Some("") | Some("SYSTEM_DEFAULT") | Some("SUBNET") => false,
            Some("LOCALHOST") | Some("OFF") => true,
            Some(other) => {
                return Err(RuntimeError::Env {
                    name: "ROS_AUTOMATIC_DISCOVERY_RANGE",
                    value: other.into(),
                    reason: "expected LOCALHOST, SUBNET, OFF or SYSTEM_DEFAULT".into(),
                });
            }
        };
        let legacy_local = get("ROS_LOCALHOST_ONLY").is_some_and(|v| v.trim() == "1");
        Ok(DiscoveryConfig { domain_id, localhost_only: range_local || legacy_local })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    fn cfg(vars: &[(&str, &str)]) -> Result<DiscoveryConfig> {
        let m: HashMap<String, String> = vars.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
        DiscoveryConfig::from_vars(|k| m.get(k).cloned())
    }

    #[test]
    fn env_rules() {
        assert_eq!(cfg(&[]).unwrap(), DiscoveryConfig { domain_id: 0, localhost_only: false });
        assert!(cfg(&[("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")]).unwrap().localhost_only);
        assert!(cfg(&[("ROS_AUTOMATIC_DISCOVERY_RANGE", "localhost")]).unwrap().localhost_only);
        assert!(cfg(&[("ROS_LOCALHOST_ONLY", "1")]).unwrap().localhost_only);
        assert!(!cfg(&[("ROS_LOCALHOST_ONLY", "0")]).unwrap().localhost_only);
        assert_eq!(cfg(&[("ROS_DOMAIN_ID", "42")]).unwrap().domain_id, 42);
        assert!(cfg(&[("ROS_DOMAIN_ID", "x")]).unwrap_err().to_string().contains("ROS_DOMAIN_ID"));
        assert!(cfg(&[("ROS_DOMAIN_ID", "300")]).is_err());
        assert!(cfg(&[("ROS_AUTOMATIC_DISCOVERY_RANGE", "MARS")]).is_err());
    }
}
