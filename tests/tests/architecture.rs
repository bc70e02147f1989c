//! The house rules of DESIGN.md §1 and docs/architecture.md, checked on the code itself:
//! - only `sononav-runtime` depends on ros2-client / rustdds (the integration tests' peers
//!   excepted, as dev-dependencies), and it re-exports neither;
//! - the coordinator does not depend on the simulator (its imaging and phantoms);
//! - no module of a crate and a sibling module use each other (no module cycles);
//! - no function outside tests is longer than 120 lines;
//! - no library returns `Result<_, String>` (thiserror enums instead).

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn metadata() -> serde_json::Value {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = std::process::Command::new(cargo)
        .args(["metadata", "--format-version", "1", "--no-deps", "--offline"])
        .current_dir(root())
        .output()
        .expect("cargo metadata runs");
    assert!(out.status.success(), "cargo metadata: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("cargo metadata is JSON")
}

const DDS: [&str; 2] = ["ros2-client", "rustdds"];

#[test]
fn only_the_runtime_talks_dds_and_the_coordinator_does_not_depend_on_the_simulator() {
    let m = metadata();
    let mut checked = 0;
    for p in m["packages"].as_array().unwrap() {
        let name = p["name"].as_str().unwrap();
        for d in p["dependencies"].as_array().unwrap() {
            let dep = d["name"].as_str().unwrap();
            if !DDS.contains(&dep) || name == "sononav-runtime" {
                continue;
            }
            let dev = d["kind"].as_str() == Some("dev");
            assert!(
                dev && name == "sononav-integration-tests",
                "{name} depends on {dep}: only sononav-runtime may (DESIGN.md §1); use its API"
            );
        }
        checked += 1;
    }
    assert!(checked >= 12, "saw {checked} workspace crates");

    // The coordinator's normal dependencies, transitively (the workspace crates are where the
    // simulator could come in): no simulator, no libtorch nodes, no DDS.
    let deps_of = |name: &str| -> Vec<String> {
        let p = m["packages"].as_array().unwrap().iter().find(|p| p["name"] == name);
        p.map(|p| {
            p["dependencies"]
                .as_array()
                .unwrap()
                .iter()
                .filter(|d| d["kind"].is_null())
                .map(|d| d["name"].as_str().unwrap().to_string())
                .collect()
        })
        .unwrap_or_default()
    };
    let (mut names, mut todo) = (BTreeSet::new(), vec!["coordinator".to_string()]);
    while let Some(n) = todo.pop() {
        if names.insert(n.clone()) {
            todo.extend(deps_of(&n));
        }
    }
    for banned in ["sim_probe", "rl_policy", "view_recognizer", "confidence_map", "tch"] {
        assert!(!names.contains(banned), "the coordinator depends on {banned}: {names:?}");
    }
    assert!(names.contains("scan_model"), "the coordinator speaks the scan model");
    assert!(names.contains("sononav-runtime"), "its node reaches DDS through the runtime");

    // No re-export of the DDS crates from the runtime.
    for f in rust_files(&root().join("nodes/runtime/src")) {
        let text = std::fs::read_to_string(&f).unwrap();
        for dep in ["ros2_client", "rustdds"] {
            assert!(!text.contains(&format!("pub use {dep}")), "{} re-exports {dep}", f.display());
        }
    }
}

fn rust_files(dir: &Path) -> Vec<PathBuf> {
    let mut out = vec![];
    let mut todo = vec![dir.to_path_buf()];
    while let Some(d) = todo.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                todo.push(p);
            } else if p.extension().is_some_and(|x| x == "rs") {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

/// The source with comments, strings and char literals blanked (newlines kept), so braces
/// and names can be counted.
fn code_only(src: &str) -> String {
    let b = src.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    let blank = |out: &mut Vec<u8>, s: &[u8]| out.extend(s.iter().map(|&c| if c == b'\n' { b'\n' } else { b' ' }));
    while i < b.len() {
        let rest = &b[i..];
        let ident_before = i > 0 && (b[i - 1].is_ascii_alphanumeric() || b[i - 1] == b'_');
        let end = if rest.starts_with(b"//") {
            rest.iter().position(|&c| c == b'\n').unwrap_or(rest.len())
        } else if rest.starts_with(b"/*") {
            rest.windows(2).position(|w| w == b"*/").map_or(rest.len(), |p| p + 2)
        } else if rest[0] == b'r' && !ident_before && (rest.starts_with(b"r\"") || rest.starts_with(b"r#")) {
            let hashes = rest[1..].iter().take_while(|&&c| c == b'#').count();
            if rest.get(1 + hashes) != Some(&b'"') {
                out.push(rest[0]);
                i += 1;
                continue;
            }
            let close: Vec<u8> = std::iter::once(b'"').chain(std::iter::repeat_n(b'#', hashes)).collect();
            let body = 2 + hashes;
            rest[body..]
                .windows(close.len())
                .position(|w| w == close.as_slice())
                .map_or(rest.len(), |p| body + p + close.len())
        } else if rest[0] == b'"' {
            let mut j = 1;
            while j < rest.len() && rest[j] != b'"' {
                j += if rest[j] == b'\\' { 2 } else { 1 };
            }
            (j + 1).min(rest.len())
        } else if rest[0] == b'\'' {
            // A char literal ('x', '\n', '\u{..}'), not a lifetime ('a).
            let close = if rest.get(1) == Some(&b'\\') {
                rest.iter().skip(2).position(|&c| c == b'\'').map(|p| p + 3)
            } else {
                let w = std::str::from_utf8(&rest[1..rest.len().min(6)])
                    .ok()
                    .or_else(|| (2..6).rev().find_map(|k| std::str::from_utf8(&rest[1..rest.len().min(k)]).ok()));
                w.and_then(|w| w.chars().next()).and_then(|c| {
                    let n = c.len_utf8();
                    (rest.get(1 + n) == Some(&b'\'')).then_some(n + 2)
                })
            };
            match close {
                Some(n) => n,
                None => {
                    out.push(rest[0]);
                    i += 1;
                    continue;
                }
            }
        } else {
            out.push(rest[0]);
            i += 1;
            continue;
        };
        blank(&mut out, &rest[..end]);
        i += end;
    }
    String::from_utf8(out).unwrap_or_default()
}

/// The part of a source file that is not test code: everything before its `#[cfg(test)]`
/// module (the tests sit at the end of each file here).
fn non_test(code: &str) -> &str {
    code.find("#[cfg(test)]").map_or(code, |i| &code[..i])
}

/// Library and binary sources of the workspace's crates, without their tests.
fn product_sources() -> Vec<(PathBuf, String)> {
    let mut out = vec![];
    for base in ["nodes", "msgs"] {
        for f in rust_files(&root().join(base)) {
            let rel = f.strip_prefix(root()).unwrap().to_string_lossy().to_string();
            let s = format!("/{rel}");
            if s.contains("/tests/") || s.contains("/benches/") || s.ends_with("/tests.rs") {
                continue;
            }
            let code = code_only(&std::fs::read_to_string(&f).unwrap());
            out.push((f, non_test(&code).to_string()));
        }
    }
    out
}

/// (name, first line, lines) of each `fn` with a body.
fn functions(code: &str) -> Vec<(String, usize, usize)> {
    let b = code.as_bytes();
    let mut out = vec![];
    let mut i = 0;
    while let Some(p) = code[i..].find("fn ") {
        let at = i + p;
        i = at + 3;
        if at > 0 && (b[at - 1].is_ascii_alphanumeric() || b[at - 1] == b'_') {
            continue;
        }
        let name: String = code[i..].chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect();
        if name.is_empty() {
            continue;
        }
        let (mut j, mut depth, mut open) = (i, 0usize, None);
        while j < b.len() {
            match b[j] {
                b';' if open.is_none() => break,
                b'{' => {
                    open.get_or_insert(j);
                    depth += 1;
                }
                b'}' if open.is_some() => {
                    depth -= 1;
                    if depth == 0 {
                        break;
                    }
                }
                _ => {}
            }
            j += 1;
        }
        if open.is_some() && j < b.len() {
            let first = code[..at].matches('\n').count() + 1;
            let last = code[..j].matches('\n').count() + 1;
            out.push((name, first, last - first + 1));
        }
    }
    out
}

#[test]
fn the_length_check_counts_a_function_and_skips_strings_and_comments() {
    let src = "fn a() {\n  let s = \"}\";\n  // }\n  let c = '}';\n  x::<'static>();\n}\nfn b();\nfn c() { }\n";
    let f = functions(&code_only(src));
    assert_eq!(f, vec![("a".to_string(), 1, 6), ("c".to_string(), 8, 1)]);
}

#[test]
fn no_function_outside_tests_is_longer_than_120_lines() {
    let mut long = vec![];
    for (f, code) in product_sources() {
        for (name, line, n) in functions(&code) {
            if n > 120 {
                long.push(format!("{}:{line} {name} ({n} lines)", f.strip_prefix(root()).unwrap_or(&f).display()));
            }
        }
    }
    assert!(long.is_empty(), "split these functions:\n{}", long.join("\n"));
}

#[test]
fn sibling_modules_do_not_use_each_other() {
    let mut cycles = vec![];
    let mut crates: Vec<PathBuf> =
        std::fs::read_dir(root().join("nodes")).unwrap().map(|e| e.unwrap().path()).collect();
    crates.push(root().join("msgs"));
    for c in crates.iter().map(|c| c.join("src")).filter(|s| s.is_dir()) {
        let mut mods: BTreeMap<String, String> = BTreeMap::new();
        for e in std::fs::read_dir(&c).unwrap() {
            let p = e.unwrap().path();
            let name = p.file_stem().unwrap().to_string_lossy().to_string();
            if ["lib", "main", "tests"].contains(&name.as_str()) {
                continue;
            }
            let files = if p.is_dir() { rust_files(&p) } else { vec![p.clone()] };
            let text: String =
                files.iter().map(|f| non_test(&code_only(&std::fs::read_to_string(f).unwrap())).to_string()).collect();
            mods.insert(name, text);
        }
        let uses = |a: &str, b: &str| {
            let t = &mods[a];
            [format!("crate::{b}::"), format!("crate::{b}::{{"), format!("crate::{b};"), format!("super::{b}::")]
                .iter()
                .any(|pat| t.contains(pat.as_str()))
        };
        let names: Vec<&String> = mods.keys().collect();
        for (k, a) in names.iter().enumerate() {
            for b in &names[k + 1..] {
                if uses(a, b) && uses(b, a) {
                    cycles.push(format!("{}: {a} ↔ {b}", c.strip_prefix(root()).unwrap().display()));
                }
            }
        }
    }
    assert!(cycles.is_empty(), "module cycles:\n{}", cycles.join("\n"));
}

/// `Result<…, String>` types in `code` (the error argument at the top level of the brackets).
fn string_results(code: &str) -> Vec<usize> {
    let mut out = vec![];
    for (at, _) in code.match_indices("Result<") {
        let rest = &code[at + "Result<".len()..];
        let (mut depth, mut last_comma, mut end) = (1i32, None, None);
        for (i, c) in rest.char_indices() {
            match c {
                '<' | '(' | '[' => depth += 1,
                '>' | ')' | ']' => {
                    depth -= 1;
                    if depth == 0 {
                        end = Some(i);
                        break;
                    }
                }
                ',' if depth == 1 => last_comma = Some(i),
                _ => {}
            }
        }
        if let (Some(c), Some(e)) = (last_comma, end)
            && rest[c + 1..e].trim() == "String"
        {
            out.push(code[..at].matches('\n').count() + 1);
        }
    }
    out
}

#[test]
fn the_string_result_check_finds_one() {
    assert_eq!(string_results("fn a() -> Result<Vec<(u8, u8)>, String> {}\nfn b() -> Result<String, E> {}"), vec![1]);
    assert_eq!(string_results("x: Box<dyn Fn() -> std::result::Result<(), String>>"), vec![1]);
}

#[test]
fn libraries_return_typed_errors_not_strings() {
    let mut found = vec![];
    for (f, code) in product_sources() {
        let rel = f.strip_prefix(root()).unwrap().to_string_lossy().to_string();
        // Binaries (node mains, the sononav CLI) use anyhow.
        if rel.ends_with("/main.rs") || rel.starts_with("nodes/sononav/") || rel.contains("/src/bin/") {
            continue;
        }
        found.extend(string_results(&code).into_iter().map(|l| format!("{rel}:{l}")));
    }
    assert!(found.is_empty(), "Result<_, String> in libraries (use a thiserror enum):\n{}", found.join("\n"));
}
