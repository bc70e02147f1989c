//! `sononav launch`: logs prefixed by node, parameters and remaps on the command line, a
//! failing node stops the graph with a non-zero status, SIGINT stops every node cleanly and
//! leaves no process behind, and bad launch files are refused with a clear error.

use sononav_integration_tests::workspace_bin;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("launch_{tag}_{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn write(d: &Path, name: &str, text: &str) -> PathBuf {
    let p = d.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn launch(file: &Path) -> std::process::Child {
    Command::new(workspace_bin("sononav"))
        .args(["launch", file.to_str().unwrap()])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn finish(child: std::process::Child, within: Duration) -> (Output, Duration) {
    let t = Instant::now();
    let out = child.wait_with_output().unwrap();
    let took = t.elapsed();
    assert!(took < within, "took {took:?}");
    (out, took)
}

fn alive(pid: &str) -> bool {
    Command::new("kill").args(["-0", pid]).stderr(Stdio::null()).status().unwrap().success()
}

#[test]
fn a_failing_node_stops_the_graph_and_the_launch_fails() {
    let d = dir("fail");
    write(&d, "p.yaml", "talker:\n  ros__parameters:\n    rate_hz: 5.0\n");
    let f = write(
        &d,
        "g.yaml",
        r#"
env: {SONONAV_TEST_VAR: "from launch"}
nodes:
  - name: args
    binary: sh
    args: ["-c", 'echo "$SONONAV_TEST_VAR $NODE_VAR $*"; exec sleep 30', "sh"]
    params_file: p.yaml
    params: {mode: robot, gain: 2, on: true}
    remaps: {/us/image_raw: /raw}
    env: {NODE_VAR: node}
  - name: bad
    binary: sh
    args: ["-c", "sleep 1; echo giving up >&2; exit 3"]
"#,
    );
    let (out, took) = finish(launch(&f), Duration::from_secs(15));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert!(err.contains("[bad ] giving up"), "{err}");
    let p = d.join("p.yaml");
    let want = format!(
        "[args] from launch node --ros-args --params-file {} -p gain:=2 -p mode:=robot -p on:=true -r /us/image_raw:=/raw",
        p.display()
    );
    assert!(err.contains(&want), "{err}\nwanted: {want}");
    assert!(err.contains("bad exited with exit status: 3"), "{err}");
    // The sleeping node was stopped by the launcher (SIGINT), not left to run out its 30 s.
    assert!(took < Duration::from_secs(10));
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn sigint_stops_every_node_cleanly_and_leaves_no_orphans() {
    let d = dir("int");
    let pids = d.join("pids");
    let f = write(
        &d,
        "g.yaml",
        &format!(
            r#"
stop_timeout_s: 5
nodes:
  - name: a
    binary: sh
    args: ["-c", 'trap "echo bye; exit 0" INT; echo $$ >> {p}; while true; do sleep 0.1; done']
  - name: b
    binary: sh
    args: ["-c", 'trap "echo bye; exit 0" INT; echo $$ >> {p}; while true; do sleep 0.1; done']
"#,
            p = pids.display()
        ),
    );
    let child = launch(&f);
    let t = Instant::now();
    while std::fs::read_to_string(&pids).map(|s| s.lines().count()).unwrap_or(0) < 2 {
        assert!(t.elapsed() < Duration::from_secs(10), "nodes did not start");
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap().success());
    let (out, _) = finish(child, Duration::from_secs(10));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("[a] bye") && err.contains("[b] bye"), "{err}");
    assert!(err.contains("all nodes stopped cleanly"), "{err}");
    for pid in std::fs::read_to_string(&pids).unwrap().lines() {
        assert!(!alive(pid), "node pid {pid} still running");
    }
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn a_node_that_ignores_sigint_is_killed_after_the_timeout_and_reported() {
    let d = dir("stubborn");
    let f = write(
        &d,
        "g.yaml",
        r#"
stop_timeout_s: 1
nodes:
  - name: stubborn
    binary: sh
    args: ["-c", 'trap "" INT; while true; do sleep 0.1; done']
  - name: client
    binary: sh
    args: ["-c", "sleep 0.5; echo done"]
    exit: stop
"#,
    );
    let (out, _) = finish(launch(&f), Duration::from_secs(10));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert!(err.contains("[client  ] done"), "{err}");
    assert!(err.contains("stubborn did not stop within 1 s and was killed"), "{err}");
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn bad_launch_files_are_refused_with_a_clear_error() {
    let d = dir("bad");
    for (text, want) in [
        ("nodes: []\n", "no nodes"),
        ("nodes:\n  - {name: a, binary: sh}\n  - {name: a, binary: sh}\n", "unique"),
        ("nodes:\n  - {name: a, binary: no_such_binary_here}\n", "neither next to sononav nor on PATH"),
        ("nodes:\n  - {name: a, binary: sh, colour: red}\n", "unknown field"),
        ("nodes:\n  - {name: a, binary: sh, params_file: missing.yaml}\n", "not found"),
        ("nodes: [\n", "launch file"),
    ] {
        let f = write(&d, "g.yaml", text);
        let out = Command::new(workspace_bin("sononav")).args(["launch", f.to_str().unwrap()]).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && err.contains(want), "{text:?}: {err}");
    }
    let out = Command::new(workspace_bin("sononav")).args(["launch", "/no/such/file.yaml"]).output().unwrap();
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("/no/such/file.yaml"));
    std::fs::remove_dir_all(&d).ok();
}
