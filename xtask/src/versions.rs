//! The exact versions a reproduction ran with: git commit, rustc, crate versions.

use std::process::Command;

use serde::Serialize;

/// Versions recorded in the report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Versions {
    /// `git rev-parse HEAD` of the workspace (`unknown` outside a git checkout).
    pub git_commit: String,
    /// Whether `git status --porcelain` listed changes.
    pub git_dirty: bool,
    /// `rustc --version` (the `RUSTC` environment variable's compiler when set).
    pub rustc: String,
    /// Name and version of every workspace crate the reproduction runs.
    pub crates: Vec<(String, String)>,
}

fn command_output(program: &str, args: &[&str]) -> Option<String> {
    let output = Command::new(program).args(args).current_dir(env!("CARGO_MANIFEST_DIR")).output().ok()?;
    output.status.success().then(|| String::from_utf8_lossy(&output.stdout).trim().to_string())
}

impl Versions {
    /// Asks git and rustc.
    pub fn collect() -> Versions {
        let rustc = std::env::var("RUSTC").unwrap_or_else(|_| "rustc".to_string());
        // Every workspace crate takes its version from `[workspace.package]`, as xtask does.
        let version = env!("CARGO_PKG_VERSION").to_string();
        let crates = [
            "csgn-linalg",
            "csgn-graph",
            "csgn-nn",
            "csgn-gp",
            "csgn-data",
            "csgn-metrics",
            "csgn-train",
            "xtask",
        ]
        .iter()
        .map(|name| (name.to_string(), version.clone()))
        .collect();
        Versions {
            git_commit: command_output("git", &["rev-parse", "HEAD"]).unwrap_or_else(|| "unknown".into()),
            git_dirty: command_output("git", &["status", "--porcelain"]).is_some_and(|s| !s.is_empty()),
            rustc: command_output(&rustc, &["--version"]).unwrap_or_else(|| "unknown".into()),
            crates,
        }
    }
}
