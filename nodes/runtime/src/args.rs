//! The ROS 2 command-line conventions: `--ros-args -p name:=value -r from:=to
//! --params-file FILE --log-level LEVEL`, with `__node:=` and `__ns:=` remaps.

use crate::value::ParamValue;
use crate::{Result, RuntimeError};

/// Parsed ROS arguments plus whatever else was on the command line.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RosArgs {
    /// `-p name:=value`, in order (later wins).
    pub params: Vec<(String, ParamValue)>,
    /// `-r from:=to` remaps of topic names, each optionally limited to one node.
    pub remaps: Vec<Remap>,
    /// `--params-file FILE`, in order (later wins, `-p` beats all files).
    pub params_files: Vec<String>,
    /// `-r __node:=name`.
    pub node_name: Option<String>,
    /// `-r __ns:=/ns`.
    pub namespace: Option<String>,
    /// `--log-level LEVEL` (an `EnvFilter` directive such as `info` or `debug`).
    pub log_level: Option<String>,
    /// Arguments outside `--ros-args … [--]`, program name excluded.
    pub user_args: Vec<String>,
}

/// A name remap rule `[node:]from:=to`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Remap {
    pub node: Option<String>,
    pub from: String,
    pub to: String,
}

fn err(arg: &str, reason: impl Into<String>) -> RuntimeError {
    RuntimeError::Args { arg: arg.to_string(), reason: reason.into() }
}

fn split_assign<'a>(arg: &'a str, what: &str) -> Result<(&'a str, &'a str)> {
    let (l, r) = arg.split_once(":=").ok_or_else(|| err(arg, format!("{what} must be written name:=value")))?;
    if l.is_empty() {
        return Err(err(arg, format!("{what} has an empty name")));
    }
    Ok((l, r))
}

fn valid_name(s: &str) -> bool {
    !s.is_empty()
        && s.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '/' || c == '~')
        && !s.contains("//")
        && !s.starts_with(|c: char| c.is_ascii_digit())
}

impl RosArgs {
    /// Parses `std::env::args()`.
    pub fn from_env() -> Result<Self> {
        Self::parse(std::env::args().skip(1))
    }

    /// Parses arguments (program name excluded).
    pub fn parse<I, S>(args: I) -> Result<Self>
    where
        I: IntoIterator<Item = S>,
        S: Into<String>,
    {
        let mut out = RosArgs::default();
        let mut it = args.into_iter().map(Into::into).peekable();
        let mut in_ros = false;
        while let Some(arg) = it.next() {
            if !in_ros {
                if arg == "--ros-args" {
                    in_ros = true;
                } else {
                    out.user_args.push(arg);
                }
                continue;
            }
            let mut value = |flag: &str| it.next().ok_or_else(|| err(flag, "needs a value"));
            match arg.as_str() {
                "--" => in_ros = false,
                "--ros-args" => {}
                "-p" | "--param" => {
                    let v = value(&arg)?;
                    let (name, raw) = split_assign(&v, "a parameter")?;
                    if !name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '.') {
                        return Err(err(&v, "parameter names use letters, digits, '_' and '.'"));
                    }
                    out.params
                        .push((name.to_string(), ParamValue::parse_cli(raw).map_err(|e| err(&v, e.to_string()))?));
                }
                "-r" | "--remap" => {
                    let v = value(&arg)?;
                    out.add_remap(&v)?;
                }
                "--params-file" => out.params_files.push(value(&arg)?),
                "--log-level" => {
                    let v = value(&arg)?;
                    // `--log-level name:=level` sets a logger's level; we accept the level part.
                    let level = v.rsplit_once(":=").map(|(_, l)| l.to_string()).unwrap_or(v.clone());
                    let ok = ["debug", "info", "warn", "error", "fatal", "trace"];
                    if !ok.contains(&level.to_ascii_lowercase().as_str()) {
                        return Err(err(&v, "log level must be debug, info, warn, error or fatal"));
                    }
                    let level =
                        if level.eq_ignore_ascii_case("fatal") { "error".into() } else { level.to_ascii_lowercase() };
                    out.log_level = Some(level);
                }
                "-e" | "--enclave" => {
                    value(&arg)?;
                }
                "--enable-rosout-logs"
                | "--disable-rosout-logs"
                | "--enable-stdout-logs"
                | "--disable-stdout-logs"
                | "--enable-external-lib-logs"
                | "--disable-external-lib-logs" => {}
                other => {
                    return Err(err(other, "unknown ROS argument (expected -p, -r, --params-file, --log-level)"));
                }
            }
        }
        Ok(out)
    }

    fn add_remap(&mut self, v: &str) -> Result<()> {
        let (lhs, to) = split_assign(v, "a remap")?;
        let (node, from) = match lhs.split_once(':') {
            Some((n, f)) => (Some(n.to_string()), f),
            None => (None, lhs),
        };
        if to.is_empty() {
            return Err(err(v, "a remap needs a target name after :="));
        }
        match from {
            "__node" | "__name" => {
                if !to.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
                    || to.starts_with(|c: char| c.is_ascii_digit())
                {
                    return Err(err(v, "node names use letters, digits and '_'"));
                }
                self.node_name = Some(to.to_string());
            }
            "__ns" => {
                if !to.starts_with('/') || !valid_name(to) {
                    return Err(err(v, "a namespace is absolute, e.g. /robot"));
                }
                self.namespace = Some(to.to_string());
            }
            _ => {
                if !valid_name(from) || !valid_name(to) {
                    return Err(err(v, "topic names use letters, digits, '_', '/' and '~'"));
                }
                self.remaps.push(Remap { node, from: from.to_string(), to: to.to_string() });
            }
        }
        Ok(())
    }

    /// Applies the remaps for `node` to a topic name (exact match on the written or the
    /// absolute name; the first matching rule wins, as in rcl).
    pub fn remap_topic(&self, node: &str, namespace: &str, topic: &str) -> String {
        let absolute = absolute_name(namespace, topic);
        for r in &self.remaps {
            if r.node.as_deref().is_some_and(|n| n != node) {
                continue;
            }
            if r.from == topic || absolute_name(namespace, &r.from) == absolute {
                return absolute_name(namespace, &r.to);
            }
        }
        absolute
    }
}

/// `topic` resolved against `namespace` (relative names join the namespace).
pub fn absolute_name(namespace: &str, topic: &str) -> String {
    if topic.starts_with('/') {
        topic.to_string()
    } else {
        let ns = namespace.trim_end_matches('/');
        format!("{ns}/{topic}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(s: &str) -> Result<RosArgs> {
        RosArgs::parse(s.split_whitespace())
    }

    #[test]
    fn parses_the_ros2_conventions() {
        let a = parse(
            "--volume x.mha --ros-args -p rate_hz:=30 -p name:=probe -p gains:=[1.0,2.5] -r /us/image:=/cam \
             -r __node:=sim -r __ns:=/lab --params-file p.yaml --log-level debug -- tail",
        )
        .unwrap();
        assert_eq!(a.user_args, ["--volume", "x.mha", "tail"]);
        assert_eq!(a.params[0], ("rate_hz".into(), ParamValue::Integer(30)));
        assert_eq!(a.params[1], ("name".into(), ParamValue::String("probe".into())));
        assert_eq!(a.params[2], ("gains".into(), ParamValue::DoubleArray(vec![1.0, 2.5])));
        assert_eq!(a.node_name.as_deref(), Some("sim"));
        assert_eq!(a.namespace.as_deref(), Some("/lab"));
        assert_eq!(a.params_files, ["p.yaml"]);
        assert_eq!(a.log_level.as_deref(), Some("debug"));
        assert_eq!(a.remap_topic("sim", "/lab", "/us/image"), "/cam");
        assert_eq!(a.remap_topic("sim", "/lab", "status"), "/lab/status");
    }

    #[test]
    fn node_specific_remaps() {
        let a = parse("--ros-args -r talker:chatter:=/x -r chatter:=/y").unwrap();
        assert_eq!(a.remap_topic("talker", "/", "chatter"), "/x");
        assert_eq!(a.remap_topic("other", "/", "chatter"), "/y");
    }

    #[test]
    fn malformed_arguments_are_errors() {
        for bad in [
            "--ros-args -r nothing",
            "--ros-args -r :=/x",
            "--ros-args -r /a:=",
            "--ros-args -r /a b:=/c",
            "--ros-args -r __ns:=relative",
            "--ros-args -p novalue",
            "--ros-args -p :=3",
            "--ros-args -p",
            "--ros-args --params-file",
            "--ros-args --bogus",
            "--ros-args --log-level loud",
        ] {
            let e = parse(bad).expect_err(bad);
            assert!(e.to_string().contains("invalid command-line argument"), "{bad}: {e}");
        }
    }
}
