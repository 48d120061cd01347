//! The source's layout: no module of a crate depends, through others, on itself
//! (scripts/module_cycles.py reads the `crate::` and `super::` paths of every module).

use std::process::Command;

#[test]
fn no_module_cycles_inside_any_crate() {
    let o = Command::new("python3")
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/scripts/module_cycles.py"
        ))
        .arg(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("python3 runs");
    let report: serde_json::Value = serde_json::from_slice(&o.stdout).expect("a JSON report");
    let cycles: Vec<String> = report["crates"]
        .as_object()
        .unwrap()
        .iter()
        .flat_map(|(krate, r)| {
            r["cycles"]
                .as_array()
                .unwrap()
                .iter()
                .map(move |c| format!("{krate}: {c}"))
        })
        .collect();
    assert!(cycles.is_empty(), "module cycles:\n{}", cycles.join("\n"));
    assert!(o.status.success());
    // The check sees the modules: the simulator's are there, with their edges.
    let sim = &report["crates"]["crates/sim"];
    assert!(sim["modules"].as_array().unwrap().len() > 15, "{sim}");
    assert!(
        sim["edges"]
            .as_array()
            .unwrap()
            .contains(&serde_json::json!(["task", "nav"])),
        "{sim}"
    );
}
