//! `sononav launch FILE.yaml`: starts a described node graph as processes, prefixes their
//! logs with the node's name, stops them all on Ctrl-C / SIGTERM or when one fails, and exits
//! non-zero when something failed.
//!
//! ```yaml
//! env: {ROS_DOMAIN_ID: "0"}          # for every node (the launcher's own environment is kept)
//! stop_timeout_s: 5                  # SIGINT, then SIGKILL after this
//! nodes:
//!   - name: sim_probe
//!     binary: sim_probe              # next to sononav (same target dir), then $PATH; or a path
//!     args: []                       # before --ros-args
//!     params_file: params/sim.yaml   # relative to this file
//!     params: {mode: robot}          # -p mode:=robot
//!     remaps: {/us/image_raw: /raw}  # -r /us/image_raw:=/raw
//!     env: {RUST_LOG: info}
//!     exit: ignore                   # when it exits with 0: ignore (default) | stop (stop the graph, success)
//! ```
//! A node that exits with an error, or is killed, stops the graph and makes the launch fail.

use anyhow::{Context, bail};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LaunchFile {
    #[serde(default)]
    pub env: BTreeMap<String, String>,
    #[serde(default = "default_stop")]
    pub stop_timeout_s: f64,
    pub nodes: Vec<NodeSpec>,
}

fn default_stop() -> f64 {
    5.0
}

#[derive(Debug, Deserialize, Clone, Copy, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum OnExit {
    #[default]
    Ignore,
    Stop,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NodeSpec {
    pub name: String,
    pub binary: String,
    #[serde(default)]
    pub args: Vec<String>,
    pub params_file: Option<PathBuf>,
    #[serde(default)]
    pub params: BTreeMap<String, serde_yaml::Value>,
    #[serde(default)]
    pub remaps: BTreeMap<String, String>,
    #[serde(default)]
    pub env: BTreeMap<String, String>,
    #[serde(default)]
    pub exit: OnExit,
}

impl LaunchFile {
    pub fn load(path: &Path) -> anyhow::Result<LaunchFile> {
        let text = std::fs::read_to_string(path).with_context(|| format!("launch file {}", path.display()))?;
        let f: LaunchFile = serde_yaml::from_str(&text).with_context(|| format!("launch file {}", path.display()))?;
        if f.nodes.is_empty() {
            bail!("{}: no nodes", path.display());
        }
        let mut names = std::collections::BTreeSet::new();
        for n in &f.nodes {
            if n.name.is_empty() || !names.insert(n.name.as_str()) {
                bail!("{}: node names must be present and unique ({:?})", path.display(), n.name);
            }
        }
        if !(f.stop_timeout_s > 0.0 && f.stop_timeout_s.is_finite()) {
            bail!("{}: stop_timeout_s must be positive", path.display());
        }
        Ok(f)
    }
}

/// `${NAME}` → the environment variable (an error when unset), `${NAME:-default}` → it or
/// the default; `$$` → `$`. Used in args, parameter values and env values.
pub fn expand(s: &str) -> anyhow::Result<String> {
    expand_with(s, |name| std::env::var(name).ok())
}

/// [`expand`] with the variables from `var`.
pub fn expand_with(s: &str, var: impl Fn(&str) -> Option<String>) -> anyhow::Result<String> {
    let mut out = String::new();
    let mut rest = s;
    while let Some(i) = rest.find('$') {
        out.push_str(&rest[..i]);
        rest = &rest[i..];
        if let Some(r) = rest.strip_prefix("$$") {
            out.push('$');
            rest = r;
        } else if let Some(r) = rest.strip_prefix("${") {
            let Some(end) = r.find('}') else { bail!("unclosed ${{ in {s:?}") };
            let (name, default) = match r[..end].split_once(":-") {
                Some((n, d)) => (n, Some(d)),
                None => (&r[..end], None),
            };
            match (var(name), default) {
                (Some(v), _) if !v.is_empty() || default.is_none() => out.push_str(&v),
                (_, Some(d)) => out.push_str(d),
                (None, None) => bail!("{s:?} uses ${{{name}}}, which is not set"),
                (Some(v), _) => out.push_str(&v),
            }
            rest = &r[end + 1..];
        } else {
            out.push('$');
            rest = &rest[1..];
        }
    }
    out.push_str(rest);
    Ok(out)
}

fn scalar(v: &serde_yaml::Value) -> anyhow::Result<String> {
    Ok(match v {
        serde_yaml::Value::String(s) => expand(s)?,
        serde_yaml::Value::Bool(b) => b.to_string(),
        serde_yaml::Value::Number(n) => {
            let s = n.to_string();
            // ROS 2 reads `1` as an integer; keep floats floats.
            if n.is_f64() && !s.contains('.') && !s.contains('e') { format!("{s}.0") } else { s }
        }
        serde_yaml::Value::Sequence(_) => serde_yaml::to_string(v)?.trim().replace('\n', " "),
        other => bail!("parameter value {other:?}: a scalar or a list"),
    })
}

/// The command line of one node: args, then `--ros-args` with params file, params and remaps.
pub fn node_args(n: &NodeSpec, base: &Path) -> anyhow::Result<Vec<String>> {
    let mut a = n
        .args
        .iter()
        .map(|x| expand(x))
        .collect::<anyhow::Result<Vec<_>>>()
        .with_context(|| format!("node {}", n.name))?;
    if n.params_file.is_some() || !n.params.is_empty() || !n.remaps.is_empty() {
        a.push("--ros-args".into());
        if let Some(f) = &n.params_file {
            let p = if f.is_absolute() { f.clone() } else { base.join(f) };
            if !p.exists() {
                bail!("node {}: params file {} not found", n.name, p.display());
            }
            a.extend(["--params-file".into(), p.display().to_string()]);
        }
        for (k, v) in &n.params {
            a.extend(["-p".into(), format!("{k}:={}", scalar(v).with_context(|| format!("node {}", n.name))?)]);
        }
        for (from, to) in &n.remaps {
            a.extend(["-r".into(), format!("{from}:={to}")]);
        }
    }
    Ok(a)
}

/// Where a node's binary is: a path (relative to the launch file), a binary next to this
/// executable, or one on `$PATH`.
pub fn resolve_binary(binary: &str, base: &Path) -> anyhow::Result<PathBuf> {
    if binary.contains('/') {
        let p = if Path::new(binary).is_absolute() { PathBuf::from(binary) } else { base.join(binary) };
        return if p.exists() { Ok(p) } else { bail!("binary {} not found", p.display()) };
    }
    if let Ok(me) = std::env::current_exe()
        && let Some(dir) = me.parent()
        && dir.join(binary).is_file()
    {
        return Ok(dir.join(binary));
    }
    for dir in std::env::split_paths(&std::env::var_os("PATH").unwrap_or_default()) {
        if dir.join(binary).is_file() {
            return Ok(dir.join(binary));
        }
    }
    bail!("binary {binary:?} is neither next to sononav nor on PATH (build it: cargo build --release -p {binary})")
}

struct Running {
    name: String,
    child: Child,
    exit: OnExit,
    status: Option<ExitStatus>,
}

fn interrupt(pid: u32) {
    // No unsafe here: the kill(1) utility sends the signal.
    let _ = Command::new("kill").args(["-INT", &pid.to_string()]).stderr(Stdio::null()).status();
}

/// Runs the graph until it stops; Ok(()) only when every node ended cleanly.
pub fn run(path: &Path, stop: Arc<AtomicBool>) -> anyhow::Result<()> {
    let file = LaunchFile::load(path)?;
    let base = path.parent().map(Path::to_path_buf).unwrap_or_default();
    let width = file.nodes.iter().map(|n| n.name.len()).max().unwrap_or(0);
    let mut procs: Vec<Running> = vec![];
    let mut readers = vec![];
    let mut failure: Option<String> = None;
    for n in &file.nodes {
        let spawn = || -> anyhow::Result<Child> {
            let bin = resolve_binary(&n.binary, &base)?;
            let args = node_args(n, &base)?;
            Command::new(&bin)
                .args(&args)
                .envs(&file.env)
                .envs(&n.env)
                .stdin(Stdio::null())
                .stdout(Stdio::piped())
                .stderr(Stdio::piped())
                .spawn()
                .with_context(|| format!("node {}: cannot start {}", n.name, bin.display()))
        };
        match spawn() {
            Ok(mut child) => {
                let tag = format!("[{:<width$}]", n.name);
                for pipe in [
                    child.stdout.take().map(|p| Box::new(p) as Box<dyn std::io::Read + Send>),
                    child.stderr.take().map(|p| Box::new(p) as Box<dyn std::io::Read + Send>),
                ]
                .into_iter()
                .flatten()
                {
                    let tag = tag.clone();
                    readers.push(std::thread::spawn(move || {
                        for line in BufReader::new(pipe).lines().map_while(Result::ok) {
                            eprintln!("{tag} {line}");
                        }
                    }));
                }
                eprintln!("[launch] started {} (pid {})", n.name, child.id());
                procs.push(Running { name: n.name.clone(), child, exit: n.exit, status: None });
            }
            Err(e) => {
                failure = Some(format!("{e:#}"));
                break;
            }
        }
    }
    // Watch until a stop request, a failure, or a node whose exit stops the graph.
    let mut success_stop = false;
    while failure.is_none() && !success_stop && !stop.load(Ordering::SeqCst) {
        for p in procs.iter_mut().filter(|p| p.status.is_none()) {
            if let Some(st) = p.child.try_wait()? {
                p.status = Some(st);
                if !st.success() {
                    failure = Some(format!("{} exited with {st}", p.name));
                } else {
                    eprintln!("[launch] {} finished", p.name);
                    success_stop |= p.exit == OnExit::Stop;
                }
            }
        }
        if procs.iter().all(|p| p.status.is_some()) {
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    if let Some(f) = &failure {
        eprintln!("[launch] {f}: stopping the graph");
    } else if stop.load(Ordering::SeqCst) {
        eprintln!("[launch] interrupted: stopping the graph");
    }
    // SIGINT to every node still running (in reverse start order), then SIGKILL after the timeout.
    for p in procs.iter().rev().filter(|p| p.status.is_none()) {
        interrupt(p.child.id());
    }
    let deadline = Instant::now() + Duration::from_secs_f64(file.stop_timeout_s);
    let mut unclean = vec![];
    for p in procs.iter_mut().filter(|p| p.status.is_none()) {
        loop {
            if let Some(st) = p.child.try_wait()? {
                p.status = Some(st);
                if !st.success() {
                    unclean.push(format!("{} stopped with {st}", p.name));
                }
                break;
            }
            if Instant::now() > deadline {
                let _ = p.child.kill();
                let st = p.child.wait()?;
                p.status = Some(st);
                unclean.push(format!("{} did not stop within {} s and was killed", p.name, file.stop_timeout_s));
                break;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
    for r in readers {
        let _ = r.join();
    }
    match (failure, unclean.is_empty()) {
        (Some(f), _) => bail!("{f}"),
        (None, false) => bail!("{}", unclean.join("; ")),
        (None, true) => {
            eprintln!("[launch] all nodes stopped cleanly");
            Ok(())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 10 000 seeded hostile launch files (random bytes, and the shipped graph's file with
    /// bytes flipped, cut, duplicated or its numbers made huge): each loads and expands, or
    /// fails with an error, never a panic (tests/tests/fuzz_parsers.rs does the other parsers).
    #[test]
    fn hostile_launch_files_are_errors_not_panics() {
        let valid =
            std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../launch_scripts/sim_scan.yaml")).unwrap();
        let dir = std::env::temp_dir().join(format!("launch_fuzz_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("graph.yaml");
        let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
        let mut next = move || {
            x ^= x >> 12;
            x ^= x << 25;
            x ^= x >> 27;
            x.wrapping_mul(0x2545_f491_4f6c_dd1d)
        };
        let numbers = ["99999999999999999999", "-1", "NaN", "1e999", "0"];
        let mut ok = 0;
        for _ in 0..10_000 {
            let mut b = valid.clone();
            match next() % 6 {
                0 => b = (0..next() % 400).map(|_| next() as u8).collect(),
                1 => b.truncate((next() as usize) % b.len()),
                2 => {
                    for _ in 0..1 + next() % 6 {
                        let i = (next() as usize) % b.len();
                        b[i] ^= 1 << (next() % 8);
                    }
                }
                3 => {
                    let i = (next() as usize) % b.len();
                    let n = ((next() as usize) % 80).min(b.len() - i);
                    let chunk = b[i..i + n].to_vec();
                    b.splice(i..i, chunk);
                }
                _ => {
                    if let Some(i) =
                        b.iter().position(|c| c.is_ascii_digit()).map(|f| f + (next() as usize) % (b.len() - f))
                    {
                        let e = (i..b.len()).find(|&k| !b[k].is_ascii_digit()).unwrap_or(b.len());
                        b.splice(i..e, numbers[(next() % 5) as usize].bytes());
                    }
                }
            }
            std::fs::write(&p, &b).unwrap();
            if let Ok(f) = LaunchFile::load(&p) {
                ok += 1;
                for n in &f.nodes {
                    let _ = node_args(n, &dir);
                }
            }
        }
        eprintln!("launch files: 10000 hostile inputs, {ok} loaded");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn variables_expand_with_defaults_and_unset_ones_are_named() {
        let var = |n: &str| match n {
            "A" => Some("x".to_string()),
            "EMPTY" => Some(String::new()),
            _ => None,
        };
        assert_eq!(expand_with("a${A}b", var).unwrap(), "axb");
        assert_eq!(expand_with("${NOPE:-d}/${EMPTY:-e}/${A:-z}", var).unwrap(), "d/e/x");
        assert_eq!(expand_with("$$A costs $5", var).unwrap(), "$A costs $5");
        assert!(expand_with("${NOPE}", var).unwrap_err().to_string().contains("NOPE"));
        assert!(expand_with("${A", var).unwrap_err().to_string().contains("unclosed"));
    }

    #[test]
    fn the_shipped_scan_graph_names_every_node_of_the_design() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../launch_scripts/sim_scan.yaml");
        let f = LaunchFile::load(&path).unwrap();
        let names: Vec<&str> = f.nodes.iter().map(|n| n.name.as_str()).collect();
        for want in [
            "sim_probe",
            "impedance_command",
            "us_image",
            "confidence_map",
            "rl_policy",
            "view_recognizer",
            "coordinator",
            "recorder",
            "foxglove",
        ] {
            assert!(names.contains(&want), "{want} missing from {names:?}");
        }
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        for n in &f.nodes {
            // Every binary is a workspace package's.
            let pkg = if n.binary == "sononav" { "sononav".to_string() } else { n.binary.clone() };
            assert!(root.join("nodes").join(&pkg).join("src/main.rs").exists(), "{}: no package {pkg}", n.name);
        }
        let sim = f.nodes.iter().find(|n| n.name == "sim_probe").unwrap();
        assert_eq!(sim.params["mode"], serde_yaml::Value::String("robot".into()));
        assert_eq!(f.env["ROS_AUTOMATIC_DISCOVERY_RANGE"], "LOCALHOST");
    }
}
