//! The notebook, executed on a small run with the project's Python (nbclient and ipykernel): it
//! reproduces zson-eval's summary with Python polars and writes its SPL plot.

use std::process::Command;

use zson_record::tools::PythonEnv;

const EXECUTE: &str = r#"
import sys, nbformat
from nbclient import NotebookClient
nb = nbformat.read(sys.argv[1], as_version=4)
NotebookClient(nb, timeout=300, kernel_name="python3", resources={"metadata": {"path": sys.argv[2]}}).execute()
"#;

#[test]
fn the_summary_notebook_reproduces_the_runs_summary() {
    let dir = tempfile::tempdir().unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_zson-eval"))
        .args(["--episodes", "4", "--agent", "frontier", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let notebook = concat!(env!("CARGO_MANIFEST_DIR"), "/notebooks/summary.ipynb");
    let env = PythonEnv::locate();
    let mut cmd = env.python().expect("the project's Python");
    cmd.arg("-c")
        .arg(EXECUTE)
        .arg(notebook)
        .arg(dir.path())
        .env("ZSON_EPISODES", dir.path().join("episodes.parquet"))
        .env("ZSON_NOTEBOOK_OUT", dir.path());
    let (ok, _, err) = PythonEnv::run(cmd, "python").expect("python runs");
    assert!(ok, "the notebook failed:\n{err}");
    let nb: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("notebook_summary.json")).unwrap(),
    )
    .unwrap();
    let eval: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("summary.json")).unwrap())
            .unwrap();
    for m in ["success", "spl", "soft_spl", "num_steps"] {
        let (a, b) = (
            nb["overall"][m].as_f64().unwrap(),
            eval["overall"][m].as_f64().unwrap(),
        );
        assert!((a - b).abs() < 1e-5, "{m}: notebook {a}, zson-eval {b}");
    }
    let png = std::fs::read(dir.path().join("spl_by_category.png")).unwrap();
    assert_eq!(&png[..4], b"\x89PNG");
}
