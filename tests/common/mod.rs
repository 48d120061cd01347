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

/// Its standard output and error, as text.
pub fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}
