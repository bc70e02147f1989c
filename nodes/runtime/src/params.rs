//! Typed node configuration as ROS 2 parameters.
//!
//! A node's `Config` (serde, `Default` = the paper's values) is flattened into ROS 2
//! parameters (`group.field` for nested structs). Values come, in increasing precedence, from
//! the defaults, each `--params-file` (standard `node: ros__parameters: …` YAML, `/**`
//! wildcards allowed) and each `-p name:=value`. Unknown names and wrong types are errors.

use crate::args::RosArgs;
use crate::{Result, RuntimeError};
use serde::{Serialize, de::DeserializeOwned};
use serde_yaml::Value;
use std::collections::BTreeMap;

pub use crate::value::ParamValue;

/// Flattens nested YAML mappings into `a.b.c → value`.
fn flatten(prefix: &str, v: &Value, out: &mut BTreeMap<String, Value>) -> Result<()> {
    match v {
        Value::Mapping(m) => {
            for (k, v) in m {
                let key = match k {
                    Value::String(s) => s.clone(),
                    Value::Number(n) => n.to_string(),
                    Value::Bool(b) => b.to_string(),
                    other => return Err(RuntimeError::Config(format!("parameter key {other:?} is not a string"))),
                };
                let name = if prefix.is_empty() { key } else { format!("{prefix}.{key}") };
                flatten(&name, v, out)?;
            }
            Ok(())
        }
        _ => {
            out.insert(prefix.to_string(), v.clone());
            Ok(())
        }
    }
}

fn unflatten(values: &BTreeMap<String, ParamValue>) -> Value {
    let mut root = serde_yaml::Mapping::new();
    for (name, v) in values {
        let parts: Vec<&str> = name.split('.').collect();
        let mut cur = &mut root;
        for p in &parts[..parts.len() - 1] {
            let entry =
                cur.entry(Value::String((*p).to_string())).or_insert_with(|| Value::Mapping(Default::default()));
            if !entry.is_mapping() {
                *entry = Value::Mapping(Default::default());
            }
            cur = entry.as_mapping_mut().expect("just made a mapping");
        }
        cur.insert(Value::String(parts[parts.len() - 1].to_string()), v.to_yaml());
    }
    Value::Mapping(root)
}

/// The parameters every ROS 2 node has besides its own configuration.
pub fn standard_parameters() -> BTreeMap<String, ParamValue> {
    BTreeMap::from([("use_sim_time".to_string(), ParamValue::Bool(false))])
}

/// Does a params-file node key (`name`, `/ns/name`, `/**`, `/**/name`, `ns/name`) select
/// the node `fqn` (`/ns/name`)?
fn key_matches(key: &str, fqn: &str) -> bool {
    let key = key.trim();
    let base = fqn.rsplit('/').next().unwrap_or(fqn);
    key == "/**"
        || key == "**"
        || key == fqn
        || key == base
        || format!("/{}", key.trim_start_matches('/')) == fqn
        || key.strip_prefix("/**/").is_some_and(|k| k == base)
}

/// `C` from a full set of flattened configuration values (the standard parameters ignored).
pub fn config_from_values<C: DeserializeOwned>(values: &BTreeMap<String, ParamValue>) -> Result<C> {
    let own: BTreeMap<String, ParamValue> = values
        .iter()
        .filter(|(k, _)| !standard_parameters().contains_key(*k))
        .map(|(k, v)| (k.clone(), v.clone()))
        .collect();
    let yaml = if own.is_empty() { Value::Null } else { unflatten(&own) };
    serde_yaml::from_value(yaml).map_err(|e| RuntimeError::Config(e.to_string()))
}

/// What a running node does with `ros2 param set`: the parameters it applies while running
/// (names, or prefixes ending in `.`), and its own validation of a whole configuration. Every
/// other parameter is read-only once the node runs and a change is refused with that reason;
/// `use_sim_time` is always live.
pub struct Live<C> {
    pub names: Vec<String>,
    pub validate: Validator<C>,
}

/// Why a `ros2 param set` is refused (sent back to the caller as the reason).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct Refused(pub String);

/// A node's check of a whole configuration: `Err(reason)` refuses it.
pub type Validator<C> = Box<dyn Fn(&C) -> std::result::Result<(), Refused> + Send + Sync>;

impl<C> Live<C> {
    /// Nothing changes at run time.
    pub fn none() -> Self {
        Live { names: vec![], validate: Box::new(|_| Ok(())) }
    }

    pub fn allows(&self, name: &str) -> bool {
        name == "use_sim_time"
            || self.names.iter().any(|n| n == name || (n.ends_with('.') && name.starts_with(n.as_str())))
    }
}

/// The decision on one `ros2 param set` of `name` to `value`, given the current values: the
/// new full set of values and the configuration they make, or the reason for refusing.
pub fn decide_set<C: DeserializeOwned>(
    live: &Live<C>,
    current: &BTreeMap<String, ParamValue>,
    name: &str,
    value: &ParamValue,
) -> std::result::Result<(BTreeMap<String, ParamValue>, Option<C>), Refused> {
    let Some(decl) = current.get(name) else {
        return Err(Refused(format!("unknown parameter {name}")));
    };
    let v = value
        .coerce_to(decl)
        .ok_or_else(|| Refused(format!("{name} is a {}, not a {}", decl.type_name(), value.type_name())))?;
    if &v == decl {
        return Ok((current.clone(), None)); // unchanged (also how the store declares values)
    }
    if !live.allows(name) {
        return Err(Refused(format!(
            "{name} is read-only while the node runs (it is read at start-up: set it with -p or a params file and restart)"
        )));
    }
    let mut next = current.clone();
    next.insert(name.to_string(), v);
    if name == "use_sim_time" {
        return Ok((next, None));
    }
    let cfg: C = config_from_values(&next).map_err(|e| Refused(format!("{name}: {e}")))?;
    (live.validate)(&cfg).map_err(|e| Refused(format!("{name}: {e}")))?;
    Ok((next, Some(cfg)))
}

/// The resolved parameters of one node and its configuration.
#[derive(Debug, Clone)]
pub struct ResolvedParams<C> {
    pub config: C,
    /// Every declared parameter with its final value (configuration plus standard ones).
    pub values: BTreeMap<String, ParamValue>,
}

/// Resolves `C`'s parameters for the node `fqn` from `defaults`, params files and `-p`.
pub fn resolve<C>(fqn: &str, args: &RosArgs, defaults: &C) -> Result<ResolvedParams<C>>
where
    C: Serialize + DeserializeOwned,
{
    let default_yaml = serde_yaml::to_value(defaults).map_err(|e| RuntimeError::Config(e.to_string()))?;
    let mut flat = BTreeMap::new();
    if !matches!(default_yaml, Value::Null) {
        flatten("", &default_yaml, &mut flat)?;
    }
    let mut values: BTreeMap<String, ParamValue> = flat
        .iter()
        .map(|(k, v)| {
            ParamValue::from_yaml(v).map(|p| (k.clone(), p)).map_err(|e| RuntimeError::Config(format!("{k}: {e}")))
        })
        .collect::<Result<_>>()?;
    let config_names: Vec<String> = values.keys().cloned().collect();
    values.extend(standard_parameters());
    let declared = values.clone();

    let set = |name: &str, v: ParamValue, values: &mut BTreeMap<String, ParamValue>| -> Result<()> {
        let Some(decl) = declared.get(name) else {
            return Err(RuntimeError::UnknownParameter {
                name: name.into(),
                node: fqn.into(),
                known: declared.keys().cloned().collect::<Vec<_>>().join(", "),
            });
        };
        let coerced = v.coerce_to(decl).ok_or_else(|| RuntimeError::ParameterType {
            name: name.into(),
            expected: decl.type_name().into(),
            got: v.type_name().into(),
        })?;
        values.insert(name.into(), coerced);
        Ok(())
    };

    for path in &args.params_files {
        let perr = |reason: String| RuntimeError::ParamsFile { path: path.clone(), reason };
        let text = std::fs::read_to_string(path).map_err(|e| perr(e.to_string()))?;
        let doc: Value = serde_yaml::from_str(&text).map_err(|e| perr(format!("not valid YAML: {e}")))?;
        let Value::Mapping(nodes) = doc else {
            return Err(perr("top level must map node names to `ros__parameters`".into()));
        };
        for (key, body) in &nodes {
            let key = key.as_str().ok_or_else(|| perr(format!("node key {key:?} is not a string")))?;
            let params = body
                .get("ros__parameters")
                .ok_or_else(|| perr(format!("node {key:?} has no `ros__parameters` section")))?;
            if !key_matches(key, fqn) {
                continue;
            }
            let mut flat = BTreeMap::new();
            flatten("", params, &mut flat).map_err(|e| perr(e.to_string()))?;
            for (name, v) in flat {
                let pv = ParamValue::from_yaml(&v).map_err(|e| perr(format!("{name}: {e}")))?;
                set(&name, pv, &mut values)?;
            }
        }
    }
    for (name, v) in &args.params {
        set(name, v.clone(), &mut values)?;
    }

    let config_values: BTreeMap<String, ParamValue> =
        values.iter().filter(|(k, _)| config_names.contains(k)).map(|(k, v)| (k.clone(), v.clone())).collect();
    let config: C = if config_names.is_empty() {
        serde_yaml::from_value(default_yaml).map_err(|e| RuntimeError::Config(e.to_string()))?
    } else {
        serde_yaml::from_value(unflatten(&config_values)).map_err(|e| RuntimeError::Config(e.to_string()))?
    };
    Ok(ResolvedParams { config, values })
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    struct Inner {
        gain: f64,
        on: bool,
    }

    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    struct Cfg {
        rate_hz: f64,
        count: i64,
        volume: String,
        mode: Mode,
        inner: Inner,
        pose: Vec<f64>,
        seed: Option<u64>,
    }

    #[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
    #[serde(rename_all = "snake_case")]
    enum Mode {
        Pose,
        Robot,
    }

    fn defaults() -> Cfg {
        Cfg {
            rate_hz: 30.0,
            count: 3,
            volume: String::new(),
            mode: Mode::Pose,
            inner: Inner { gain: 1.0, on: true },
            pose: vec![0.0, 0.0, 0.1],
            seed: None,
        }
    }

    fn args(s: &str) -> RosArgs {
        RosArgs::parse(s.split_whitespace()).unwrap()
    }

    #[test]
    fn defaults_flatten_to_parameters() {
        let r = resolve("/sim_probe", &RosArgs::default(), &defaults()).unwrap();
        assert_eq!(r.config, defaults());
        assert_eq!(r.values["inner.gain"], ParamValue::Double(1.0));
        assert_eq!(r.values["mode"], ParamValue::String("pose".into()));
        assert_eq!(r.values["seed"], ParamValue::NotSet);
        assert_eq!(r.values["use_sim_time"], ParamValue::Bool(false));
    }

    #[test]
    fn an_empty_default_array_takes_any_array_but_not_a_scalar() {
        let empty = ParamValue::StringArray(vec![]);
        assert_eq!(ParamValue::DoubleArray(vec![1.5]).coerce_to(&empty), Some(ParamValue::DoubleArray(vec![1.5])));
        assert_eq!(ParamValue::IntegerArray(vec![2]).coerce_to(&empty), Some(ParamValue::IntegerArray(vec![2])));
        assert_eq!(ParamValue::Double(1.0).coerce_to(&empty), None);
        assert_eq!(ParamValue::DoubleArray(vec![1.0]).coerce_to(&ParamValue::StringArray(vec!["a".into()])), None);
    }

    #[test]
    fn files_then_cli_override() {
        let dir = std::env::temp_dir().join(format!("sononav-params-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("p.yaml");
        std::fs::write(
            &f,
            "/**:\n  ros__parameters:\n    count: 9\nsim_probe:\n  ros__parameters:\n    rate_hz: 10\n    mode: robot\n    inner:\n      on: false\n    seed: 5\nother_node:\n  ros__parameters:\n    unrelated: 1\n",
        )
        .unwrap();
        let a = args(&format!(
            "--ros-args --params-file {} -p inner.gain:=2.5 -p count:=4 -p use_sim_time:=true",
            f.display()
        ));
        let r = resolve("/sim_probe", &a, &defaults()).unwrap();
        assert_eq!(r.config.rate_hz, 10.0); // integer in YAML → double field
        assert_eq!(r.config.count, 4);
        assert_eq!(r.config.mode, Mode::Robot);
        assert_eq!(r.config.inner, Inner { gain: 2.5, on: false });
        assert_eq!(r.config.seed, Some(5));
        assert_eq!(r.values["use_sim_time"], ParamValue::Bool(true));
    }

    #[test]
    fn bad_parameters_are_clear_errors() {
        let e = resolve("/n", &args("--ros-args -p nope:=1"), &defaults()).unwrap_err();
        assert!(matches!(e, RuntimeError::UnknownParameter { .. }), "{e}");
        assert!(e.to_string().contains("nope") && e.to_string().contains("rate_hz"));
        let e = resolve("/n", &args("--ros-args -p count:=abc"), &defaults()).unwrap_err();
        assert!(e.to_string().contains("expected integer, got string"), "{e}");
        let e = resolve("/n", &args("--ros-args -p inner.on:=3"), &defaults()).unwrap_err();
        assert!(matches!(e, RuntimeError::ParameterType { .. }));
        // Right YAML type, but not a value the Config accepts.
        let e = resolve("/n", &args("--ros-args -p mode:=flying"), &defaults()).unwrap_err();
        assert!(matches!(e, RuntimeError::Config(_)), "{e}");
        let e = resolve("/n", &args("--ros-args --params-file /nonexistent/p.yaml"), &defaults()).unwrap_err();
        assert!(e.to_string().contains("/nonexistent/p.yaml"), "{e}");
    }

    #[test]
    fn malformed_params_files() {
        let dir = std::env::temp_dir().join(format!("sononav-params-bad-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for (i, body) in [
            "n: [unclosed",
            "- a\n- b\n",
            "n:\n  parameters:\n    count: 1\n",
            "n:\n  ros__parameters:\n    count: {a: [1, x]}\n",
        ]
        .iter()
        .enumerate()
        {
            let f = dir.join(format!("bad{i}.yaml"));
            std::fs::write(&f, body).unwrap();
            let e =
                resolve("/n", &args(&format!("--ros-args --params-file {}", f.display())), &defaults()).unwrap_err();
            assert!(
                matches!(e, RuntimeError::ParamsFile { .. } | RuntimeError::UnknownParameter { .. }),
                "{body}: {e}"
            );
        }
    }

    #[test]
    fn cli_values_parse_like_yaml() {
        assert_eq!(ParamValue::parse_cli("true").unwrap(), ParamValue::Bool(true));
        assert_eq!(ParamValue::parse_cli("-3").unwrap(), ParamValue::Integer(-3));
        assert_eq!(ParamValue::parse_cli("1e-3").unwrap(), ParamValue::Double(1e-3));
        assert_eq!(ParamValue::parse_cli("[1, 2]").unwrap(), ParamValue::IntegerArray(vec![1, 2]));
        assert_eq!(ParamValue::parse_cli("a.mha").unwrap(), ParamValue::String("a.mha".into()));
        assert!(ParamValue::parse_cli("[1, true]").is_err());
    }
}
