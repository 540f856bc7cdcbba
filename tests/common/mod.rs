//! What the end-to-end CLI tests share: running the built `crowd` binary, and reading the one
//! JSON object of a run that must succeed.

use std::process::{Command, Output};

use serde_json::Value;

/// Runs the built `crowd` with `args`.
pub fn crowd(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_crowd"))
        .args(args)
        .output()
        .expect("run crowd")
}

/// Runs `crowd` with `args`, expecting success (the failure shows its stderr), and parses the one
/// JSON object it prints.
pub fn crowd_json(args: &[&str]) -> Value {
    let out = crowd(args);
    assert!(
        out.status.success(),
        "crowd {} failed: {}",
        args.join(" "),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("one JSON object")
}
