//! Each script in experiments/ runs on a small budget and writes its Markdown table, one row per
//! agent (and bin or goal), through the built programs.

use std::path::Path;
use zson_record::tools::PythonEnv;

fn experiment(script: &str, episodes: &str, seeds: &str) -> String {
    let dir = tempfile::tempdir().unwrap();
    let bins = Path::new(env!("CARGO_BIN_EXE_zson-eval")).parent().unwrap();
    let env = PythonEnv::locate();
    let mut cmd = env.python().expect("python");
    cmd.arg(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("experiments")
            .join(script),
    )
    .env("ZSON_BIN_DIR", bins)
    .env("ZSON_EPISODES", episodes)
    .env("ZSON_SEEDS", seeds)
    .env("ZSON_EXPERIMENTS_OUT", dir.path());
    let (ok, out, err) = PythonEnv::run(cmd, "python").expect("python runs");
    assert!(ok, "{script}: {out}\n{err}");
    let name = script.trim_end_matches(".py");
    let table = std::fs::read_to_string(dir.path().join(format!("{name}.md"))).unwrap();
    // Its plots, where it draws them (zson-analyze plot: PNG and SVG of each chart).
    let pics = dir.path().join(name);
    if table.contains("![") {
        assert!(
            pics.join("sr_by_category.png").is_file(),
            "{script}: no SR chart"
        );
    }
    assert_eq!(
        out.trim_end(),
        table.trim_end(),
        "{script} prints what it writes"
    );
    table
}

fn rows(table: &str) -> Vec<Vec<String>> {
    table
        .lines()
        .filter(|l| l.starts_with("| ") && !l.starts_with("|---"))
        .skip(1)
        .map(|l| {
            l.trim_matches('|')
                .split(" | ")
                .map(|c| c.trim().to_string())
                .collect()
        })
        .collect()
}

#[test]
fn zero_shot_objectnav_writes_every_agent_with_its_privilege() {
    let t = experiment("zero_shot_objectnav.py", "2", "2");
    assert!(
        t.contains("zero_shot_objectnav/"),
        "the table links its plots: {t}"
    );
    let r = rows(&t);
    assert_eq!(r.len(), 6, "{t}");
    assert!(
        r.iter().all(|row| row.len() == 6 && row[3].contains(" ± ")),
        "{t}"
    );
    let privileged: Vec<&str> = r.iter().map(|row| &row[2][..2]).collect();
    assert_eq!(privileged, ["no", "no", "no", "ye", "ye", "ye"], "{t}");
    // The oracle always succeeds.
    assert_eq!(r[5][3], "100.0 ± 0.0", "{t}");
}

#[test]
fn imagenav_difficulty_writes_each_bin_and_agent() {
    let t = experiment("imagenav_difficulty.py", "2", "2");
    let r = rows(&t);
    let bins: Vec<&str> = r.iter().map(|row| row[0].as_str()).collect();
    assert_eq!(
        bins,
        ["easy", "easy", "medium", "medium", "hard", "hard"],
        "{t}"
    );
    assert!(r.iter().all(|row| row[3].contains(" ± ")), "{t}");
}

#[test]
fn open_world_writes_each_goal_against_its_controls() {
    let t = experiment("open_world.py", "1", "1");
    let r = rows(&t);
    assert!(!r.is_empty(), "{t}");
    assert!(r.iter().any(|row| row[1].contains(' ')), "{t}");
    assert!(r.iter().all(|row| row.len() == 8), "{t}");
}
