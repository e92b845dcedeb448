//! The command line through the real binary: bad input is a clear error with a non-zero exit and
//! no result files, each command runs end to end, a killed run resumes, and what a run writes for
//! its reader. The exit codes by value are tests/exit_codes.rs.

#[path = "../common/mod.rs"]
mod common;

mod commands;
mod input;
mod outputs;
mod resume;

use common::assert_holds;
use common::cli::{self, Args, TempDir, PAPER, SAMPLE1000};

/// `triax ARGS` on the CPU: (success, stdout, stderr).
fn triax<S: AsRef<std::ffi::OsStr>>(args: impl IntoIterator<Item = S>) -> (bool, String, String) {
    let r = cli::run(args);
    (r.ok(), r.stdout, r.stderr)
}

/// `triax ARGS` on the CPU: (exit code, stderr).
fn triax_code<S: AsRef<std::ffi::OsStr>>(args: impl IntoIterator<Item = S>) -> (i32, String) {
    let r = cli::run(args);
    (r.code, r.stderr)
}

fn tmp(name: &str) -> TempDir {
    TempDir::new(&format!("cli-{name}"))
}

/// `text` written as DIR/run.toml: its path.
fn config(dir: &std::path::Path, text: &str) -> String {
    let p = dir.join("run.toml");
    std::fs::write(&p, text).unwrap();
    p.to_string_lossy().into_owned()
}
