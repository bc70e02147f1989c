//! Two processes on loopback DDS: 150×150 mono8 images at 30 Hz for 5 s, reliable; the
//! listener gets every frame, in order, with intact data and stamps. Plus bad-input exits.

use sononav_integration_tests::loopback_env;
use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

// Domain ids are unique per test across the workspace (see tests/README.md).
const DOMAIN_STREAM: u16 = 61;
const DOMAIN_BAD_INPUT: u16 = 62;

fn bin(name: &str) -> Command {
    let path = match name {
        "talker" => env!("CARGO_BIN_EXE_loopback_talker"),
        _ => env!("CARGO_BIN_EXE_loopback_listener"),
    };
    Command::new(path)
}

#[test]
fn images_at_30hz_for_5s_arrive_complete_in_order_and_intact() {
    let mut listener = bin("listener")
        .envs(loopback_env(DOMAIN_STREAM))
        .args(["--ros-args", "-p", "count:=150", "-p", "timeout_s:=60.0"])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let out = BufReader::new(listener.stdout.take().unwrap());
    let reader = std::thread::spawn(move || out.lines().map_while(Result::ok).collect::<Vec<_>>());

    let start = Instant::now();
    let talker = bin("talker")
        .envs(loopback_env(DOMAIN_STREAM))
        .args(["--ros-args", "-p", "count:=150", "-p", "rate_hz:=30.0"])
        .output()
        .unwrap();
    let status = listener.wait().unwrap();
    let recv_lines = reader.join().unwrap();
    assert!(talker.status.success(), "talker failed: {}", String::from_utf8_lossy(&talker.stderr));
    assert!(status.success(), "listener failed; it printed:\n{}", recv_lines.join("\n"));

    let sent: Vec<String> = String::from_utf8_lossy(&talker.stdout)
        .lines()
        .filter_map(|l| l.strip_prefix("sent ").map(String::from))
        .collect();
    let recv: Vec<String> = recv_lines.iter().filter_map(|l| l.strip_prefix("recv ").map(String::from)).collect();
    assert_eq!(sent.len(), 150);
    assert_eq!(recv, sent, "received frames (seq, stamp, checksum) differ from the sent ones");
    // 150 frames at 30 Hz take about 5 s of publishing.
    let stamps: Vec<i64> = sent.iter().map(|l| l.split(' ').nth(1).unwrap().parse().unwrap()).collect();
    let span_s = (stamps[149] - stamps[0]) as f64 * 1e-9;
    assert!((4.8..6.0).contains(&span_s), "publishing took {span_s:.2} s, expected about 4.97 s");
    assert!(stamps.windows(2).all(|w| w[1] > w[0]), "stamps must increase");
    eprintln!("stream test took {:.1} s", start.elapsed().as_secs_f64());
}

fn run_bad(args: &[&str]) -> (i32, String) {
    let out = bin("talker")
        .envs(loopback_env(DOMAIN_BAD_INPUT))
        .args(args)
        .args(["-p", "match_timeout_s:=0.1"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    (out.status.code().unwrap_or(-1), stderr)
}

#[test]
fn bad_input_exits_non_zero_with_a_clear_error_and_no_panic() {
    let dir = std::env::temp_dir().join(format!("sononav-bad-input-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let malformed = dir.join("malformed.yaml");
    std::fs::write(&malformed, "loopback_talker:\n  ros__parameters:\n    rate_hz: [unclosed\n").unwrap();
    let wrong_type = dir.join("wrong_type.yaml");
    std::fs::write(&wrong_type, "/**:\n  ros__parameters:\n    count: many\n").unwrap();
    let cases: Vec<(Vec<String>, &str)> = vec![
        (vec!["--ros-args".into(), "-p".into(), "no_such_param:=1".into()], "unknown parameter \"no_such_param\""),
        (vec!["--ros-args".into(), "-p".into(), "count:=lots".into()], "wrong type: expected integer, got string"),
        (
            vec!["--ros-args".into(), "--params-file".into(), "/nonexistent/params.yaml".into()],
            "cannot read params file /nonexistent/params.yaml",
        ),
        (vec!["--ros-args".into(), "--params-file".into(), malformed.display().to_string()], "not valid YAML"),
        (
            vec!["--ros-args".into(), "--params-file".into(), wrong_type.display().to_string()],
            "expected integer, got string",
        ),
        (vec!["--ros-args".into(), "-r".into(), "/test/image".into()], "remap must be written name:=value"),
        (vec!["--ros-args".into(), "-r".into(), "/test/image:=".into()], "needs a target name"),
        (vec!["--ros-args".into(), "-p".into(), "rate_hz:=-1.0".into()], "invalid configuration"),
    ];
    for (args, expect) in cases {
        let argv: Vec<&str> = args.iter().map(String::as_str).collect();
        let (code, stderr) = run_bad(&argv);
        assert_eq!(code, 1, "{argv:?} should exit 1 (an error, not a panic); stderr: {stderr}");
        assert!(stderr.contains(expect), "{argv:?}: stderr lacks {expect:?}:\n{stderr}");
        assert!(!stderr.contains("panicked"), "{argv:?} panicked:\n{stderr}");
    }
    // Sanity: a good command line with nobody listening times out cleanly, also exit 1.
    let (code, stderr) = run_bad(&["--ros-args", "-p", "count:=1"]);
    assert_eq!(code, 1, "{stderr}");
    assert!(stderr.contains("no subscriber"), "{stderr}");
}

#[test]
fn nodes_stop_cleanly_on_sigint_and_sigterm() {
    // Domain 65 (tests/README.md). The confidence_map node exits 0 promptly on either signal.
    for sig in ["-INT", "-TERM"] {
        let mut child = Command::new(sononav_integration_tests::workspace_bin("confidence_map"))
            .envs(loopback_env(65))
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        std::thread::sleep(Duration::from_millis(1500));
        let t = Instant::now();
        assert!(Command::new("kill").args([sig, &child.id().to_string()]).status().unwrap().success());
        let status = loop {
            if let Some(s) = child.try_wait().unwrap() {
                break s;
            }
            assert!(t.elapsed() < Duration::from_secs(10), "node ignored {sig}");
            std::thread::sleep(Duration::from_millis(20));
        };
        let mut err = String::new();
        std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err).unwrap();
        assert!(status.success(), "{sig}: exit {status:?}; stderr:\n{err}");
        assert!(err.contains("shutting down"), "{sig}: {err}");
    }
}
