//! The `diaphane` binary as a person uses it: files written, errors printed. One
//! module per command group, and beside them the binary's longer scenarios (a server
//! killed under load, the scale topology, models, pilots, participants' rights) and
//! the repository's invariants: one test binary, so that the CLI's tests link once.
//! The helpers that run the binary are here.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

mod admin;
mod analyze;
mod bench;
mod render;
mod serve;
mod study;

// Scenarios and checks of their own, each with its own helpers.
mod crash;
mod invariants;
mod models;
mod pilots;
mod rights;
mod scale;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn diaphane(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_diaphane"))
        .args(args)
        .current_dir(repo())
        .env("RUST_LOG", "error")
        .output()
        .expect("the binary runs")
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

const MINIMAL: &str = r#"{"model": "models/bunny.obj", "size": [512, 512],
 "camera": {"projection": "orthographic", "yaw_deg": 30, "pitch_deg": 15},
 "layers": {"max": 16}}"#;

/// `diaphane analyze` with `args` and `--format json`, which must succeed: its report.
fn analyze_json(args: &[&str]) -> serde_json::Value {
    let o = diaphane(&[&["analyze"], args, &["--format", "json"]].concat());
    assert!(o.status.success(), "{}", stderr(&o));
    serde_json::from_slice(&o.stdout).unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Every file under `dir`, relative, sorted.
fn files_under(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push(p.strip_prefix(dir).unwrap().to_path_buf());
            }
        }
    }
    out.sort();
    out
}

fn diaphane_with_stdin(args: &[&str], stdin: &str) -> Output {
    use std::io::Write;
    let mut child = Command::new(env!("CARGO_BIN_EXE_diaphane"))
        .args(args)
        .current_dir(repo())
        .env("RUST_LOG", "error")
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("the binary runs");
    child.stdin.take().unwrap().write_all(stdin.as_bytes()).unwrap();
    child.wait_with_output().unwrap()
}
