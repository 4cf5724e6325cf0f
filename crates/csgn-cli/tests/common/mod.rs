//! Shared helpers of the csgn-cli integration tests: csgn-train's test helpers (temporary folders,
//! tiny configurations) and runs of the `csgn` binary.
#![allow(dead_code)]

use std::process::{Command, Output};

#[path = "../../../csgn-train/tests/common/mod.rs"]
mod train;

pub use train::*;

/// Runs the `csgn` binary with `args`.
pub fn csgn(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_csgn")).args(args).output().expect("the csgn binary runs")
}

/// Runs `csgn` and returns its standard output; panics with both outputs unless it succeeds.
pub fn csgn_ok(args: &[&str]) -> String {
    let out = csgn(args);
    let (stdout, stderr) = (String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "csgn {args:?} failed:\n{stdout}\n{stderr}");
    stdout.into_owned()
}

/// Runs `csgn` and returns its standard error; panics unless it fails.
pub fn csgn_fails(args: &[&str]) -> String {
    let out = csgn(args);
    assert!(!out.status.success(), "csgn {args:?} should fail");
    String::from_utf8_lossy(&out.stderr).into_owned()
}
