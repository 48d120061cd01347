//! Helpers the end-to-end tests share: running a built program and reading what it said.
//! (Each test binary compiles this module and uses part of it.)
#![allow(dead_code)]

use std::process::{Command, Output};

/// Runs `bin` with `args` and waits for it.
pub fn run(bin: &str, args: &[&str]) -> Output {
    Command::new(bin)
        .args(args)
        .output()
        .expect("the binary runs")
}

/// Every recording of a `.rrd` as rerun's Python SDK reads it (scripts/read_rrd.py --all).
pub fn read_rrd_all(rrd: &std::path::Path) -> serde_json::Value {
    let env = zson_record::tools::PythonEnv::locate();
    let mut cmd = env.python().expect("the project's Python");
    cmd.arg(concat!(env!("CARGO_MANIFEST_DIR"), "/scripts/read_rrd.py"))
        .arg(rrd)
        .arg("--all");
    let (ok, out, err) = zson_record::tools::PythonEnv::run(cmd, "python").expect("python runs");
    assert!(ok, "read_rrd.py failed:\n{err}");
    serde_json::from_str(&out).unwrap_or_else(|e| panic!("read_rrd.py: {e}: {out}"))
}

/// Its standard output and error, as text.
pub fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}
