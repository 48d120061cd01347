//! ZSON's per-episode evaluation output, `eval_metrics.json`, written by ZSON's own trainer
//! (`zson/trainer.py`, with `EVAL.episodes_eval_data=True`; habitat-baselines writes no such
//! file), so that those results sit beside zson's.
//!
//! The file is one `json.dumps` of a list of `{"metrics": {...}, "episode": {...}}` entries in
//! the order episodes finished. `metrics` holds habitat's measures flattened to `outer.inner`
//! keys (`success`, `spl`, `softspl`, `distance_to_goal`, `collisions.count` when recorded, and
//! ZSON's `reward`); `episode` is `attr.asdict` of habitat's episode plus a `trajectory`: one
//! `{"action", "position", "rotation"}` per action, the pose after it, without the start pose
//! and without the final action (STOP, or the one that reached the step limit). So an episode's
//! steps are `len(trajectory) + 1`, and its path length is walked from `start_position` through
//! the trajectory's positions (in 3D, as habitat's SPL measures it). Python writes an unreachable
//! goal's distance as the bare token `Infinity` and SPL of it as `NaN`; both are read.
//!
//! What the file cannot give is named in [`HabitatRun::missing`] rather than silently filled.

use std::path::Path;
use zson_sim::metrics::Metric;

use serde_json::Value;
use zson_record::schema::EpisodeOutcome;
use zson_record::table::EpisodeRow;

/// A file that is not a usable `eval_metrics.json`.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {message}")]
pub struct HabitatError {
    /// The file.
    pub path: String,
    /// What is wrong (with the entry's index).
    pub message: String,
}

/// The episodes of an `eval_metrics.json`, and what it could not give them.
#[derive(Debug, Clone)]
pub struct HabitatRun {
    /// One row per entry, in file order.
    pub rows: Vec<EpisodeRow>,
    /// Each field the file lacks for some entries, with how many and what the rows hold instead
    /// (e.g. "collisions.count: in no entry (ZSON records it only with a video option); 0").
    pub missing: Vec<String>,
}

/// Python's `json.dumps` writes non-finite floats as bare `NaN`, `Infinity` and `-Infinity`,
/// which JSON has no words for: outside strings they become the strings `"NaN"`, `"Infinity"`
/// and `"-Infinity"`, which [`num`] reads back as numbers.
fn quote_non_finite(text: &str) -> String {
    let b = text.as_bytes();
    let mut out = String::with_capacity(text.len() + 16);
    let (mut i, mut last, mut in_string) = (0, 0, false);
    while i < b.len() {
        let c = b[i];
        if in_string {
            match c {
                b'\\' => i += 1,
                b'"' => in_string = false,
                _ => {}
            }
            i += 1;
            continue;
        }
        if c == b'"' {
            in_string = true;
            i += 1;
            continue;
        }
        let word = ["-Infinity", "Infinity", "NaN"]
            .into_iter()
            .find(|w| b[i..].starts_with(w.as_bytes()));
        match word {
            Some(w) => {
                out.push_str(&text[last..i]);
                out.push('"');
                out.push_str(w);
                out.push('"');
                i += w.len();
                last = i;
            }
            None => i += 1,
        }
    }
    out.push_str(&text[last..]);
    out
}

fn num(v: Option<&Value>) -> Option<f64> {
    match v? {
        Value::Number(n) => n.as_f64(),
        Value::String(s) => match s.as_str() {
            "NaN" => Some(f64::NAN),
            "Infinity" => Some(f64::INFINITY),
            "-Infinity" => Some(f64::NEG_INFINITY),
            _ => None,
        },
        _ => None,
    }
}

fn position(v: Option<&Value>) -> Option<[f64; 3]> {
    let a = v?.as_array()?;
    match a.as_slice() {
        [x, y, z] => Some([num(Some(x))?, num(Some(y))?, num(Some(z))?]),
        _ => None,
    }
}

/// Counts of entries lacking a field, in the order fields were first found missing.
#[derive(Default)]
struct Missing(Vec<(&'static str, &'static str, usize)>);

impl Missing {
    fn note(&mut self, field: &'static str, instead: &'static str) {
        match self.0.iter_mut().find(|(f, _, _)| *f == field) {
            Some(m) => m.2 += 1,
            None => self.0.push((field, instead, 1)),
        }
    }

    fn text(self, entries: usize) -> Vec<String> {
        self.0
            .into_iter()
            .map(|(field, instead, n)| {
                let which = if n == entries {
                    "in no entry".to_string()
                } else {
                    format!("in {n} of {entries} entries")
                };
                format!("{field}: {which}; {instead}")
            })
            .collect()
    }
}

/// Reads `path` as ZSON's `eval_metrics.json`.
pub fn load_eval_metrics(path: &Path) -> Result<HabitatRun, HabitatError> {
    let err = |message: String| HabitatError {
        path: path.display().to_string(),
        message,
    };
    let text = std::fs::read_to_string(path).map_err(|e| err(e.to_string()))?;
    let v: Value = serde_json::from_str(&quote_non_finite(&text))
        .map_err(|e| err(format!("not JSON: {e}")))?;
    let list = v
        .as_array()
        .ok_or_else(|| err("expected ZSON's list of {\"metrics\", \"episode\"} entries".into()))?;
    let mut missing = Missing::default();
    let mut rows = Vec::with_capacity(list.len());
    for (i, entry) in list.iter().enumerate() {
        let at = |m: &str| err(format!("entry {i}: {m}"));
        let metrics = entry
            .get("metrics")
            .and_then(Value::as_object)
            .ok_or_else(|| at("no \"metrics\" object"))?;
        let ep = entry
            .get("episode")
            .and_then(Value::as_object)
            .ok_or_else(|| at("no \"episode\" object"))?;
        let text = |k: &str| {
            ep.get(k).map(|v| match v {
                Value::String(s) => s.clone(),
                other => other.to_string(),
            })
        };
        let episode_id = text("episode_id").ok_or_else(|| at("episode lacks episode_id"))?;
        let scene_id = ep
            .get("scene_id")
            .and_then(Value::as_str)
            .map(zson_sim::dataset::scene_id_of_path)
            .ok_or_else(|| at("episode lacks scene_id"))?;
        let success =
            num(metrics.get(Metric::Success.name())).ok_or_else(|| at("metrics lack success"))?;
        let spl = num(metrics.get(Metric::Spl.name())).ok_or_else(|| at("metrics lack spl"))?;
        let traj = match ep.get("trajectory") {
            Some(Value::Array(t)) => Some(t),
            None | Some(Value::Null) => None,
            Some(_) => {
                return Err(at(
                    "episode.trajectory is not a list of {action, position, rotation}",
                ));
            }
        };
        let mut positions = Vec::new();
        if let Some(t) = traj {
            positions.push(position(ep.get("start_position")).ok_or_else(|| {
                at("episode.start_position: expected 3 numbers (the trajectory is walked from it)")
            })?);
            for (k, s) in t.iter().enumerate() {
                positions.push(position(s.get("position")).ok_or_else(|| {
                    at(&format!(
                        "episode.trajectory[{k}].position: expected 3 numbers"
                    ))
                })?);
            }
        }
        let walked: f64 = positions
            .windows(2)
            .map(|w| {
                (0..3)
                    .map(|a| (w[1][a] - w[0][a]).powi(2))
                    .sum::<f64>()
                    .sqrt()
            })
            .sum();
        if traj.is_none() {
            missing.note("episode.trajectory", "steps and path_length are 0");
        }
        let collisions = num(metrics.get("collisions.count"))
            .or_else(|| num(metrics.get("collisions").and_then(|c| c.get("count"))))
            .unwrap_or_else(|| {
                missing.note(
                    "metrics collisions.count",
                    "collisions are 0 (ZSON records them only with a video option)",
                );
                0.0
            });
        // The final action is not in the trajectory: it is one more step.
        let num_steps = num(metrics.get("num_steps"))
            .or_else(|| traj.map(|t| t.len() as f64 + 1.0))
            .unwrap_or(0.0);
        let soft_spl = num(metrics.get("softspl"))
            .or_else(|| num(metrics.get(Metric::SoftSpl.name())))
            .unwrap_or_else(|| {
                missing.note("metrics softspl", "SoftSPL is NaN");
                f64::NAN
            });
        let distance_to_goal = num(metrics.get("distance_to_goal")).unwrap_or_else(|| {
            missing.note("metrics distance_to_goal", "distance_to_goal is NaN");
            f64::NAN
        });
        let category = text("object_category");
        let geodesic = num(ep.get("info").and_then(|i| i.get("geodesic_distance")))
            .or_else(|| num(ep.get("geodesic_distance")))
            .unwrap_or_else(|| {
                missing.note(
                    "episode.info.geodesic_distance",
                    "the start distance is NaN",
                );
                f64::NAN
            });
        rows.push(EpisodeRow {
            run_index: i as u64,
            scene_id: scene_id.clone(),
            episode_id: episode_id.clone(),
            task: if category.is_some() {
                "objectnav"
            } else {
                "imagenav"
            }
            .into(),
            goal: category.clone().unwrap_or_else(|| "image goal".into()),
            goal_category: category,
            agent: "zson".into(),
            checkpoint: None,
            goal_encoder: None,
            privileged: None,
            config: String::new(),
            seed: 0,
            geodesic_distance: geodesic as f32,
            outcome: EpisodeOutcome {
                scene_id,
                episode_id,
                success: success as f32,
                angle_success: num(metrics.get("angle_success")).unwrap_or(0.0) as f32,
                spl: spl as f32,
                soft_spl: soft_spl as f32,
                distance_to_goal: distance_to_goal as f32,
                angle_to_goal: num(metrics.get("angle_to_goal")).unwrap_or(0.0) as f32,
                collisions: collisions as u32,
                num_steps: num_steps as u32,
                path_length: walked as f32,
                // ZSON's metrics say whether an episode succeeded, not how it failed.
                outcome: (success > 0.5).then_some(zson_sim::task::Outcome::Success),
            },
        });
    }
    let missing = missing.text(rows.len());
    Ok(HabitatRun { rows, missing })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Made by `scripts/make_zson_eval_metrics.py`, which replays three episodes through ZSON's
    /// writer with habitat-lab's episode classes (tests/habitat.rs checks it still does).
    const FIXTURE: &str = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/zson_eval_metrics.json"
    );

    #[test]
    fn reads_zsons_own_eval_metrics() {
        let run = load_eval_metrics(Path::new(FIXTURE)).unwrap();
        let r = &run.rows;
        assert_eq!(r.len(), 3);
        let ids: Vec<_> = r.iter().map(|r| r.episode_id.as_str()).collect();
        assert_eq!(ids, ["0", "1", "2"]);
        assert_eq!(
            r[0].scene_id,
            "data/scene_datasets/hm3d/val/00800-TEEsavR23oF/TEEsavR23oF.basis.glb"
        );
        assert_eq!(r[0].goal_category.as_deref(), Some("chair"));
        // Steps: the trajectory's 9, 499 and 5 actions, and the final action it leaves out.
        let steps: Vec<u32> = r.iter().map(|r| r.outcome.num_steps).collect();
        assert_eq!(steps, [10, 500, 6]);
        // Paths walked from the start: 6 moves of 0.25 m; 6 moves; 4 moves up a ramp of
        // 0.1 m a step, 4 · √(0.25² + 0.1²).
        let ramp = 4.0 * (0.25f32 * 0.25 + 0.01).sqrt();
        for (row, want) in r.iter().zip([1.5, 1.5, ramp]) {
            assert!(
                (row.outcome.path_length - want).abs() < 1e-5,
                "{} vs {want}",
                row.outcome.path_length
            );
        }
        assert_eq!(r[0].outcome.success, 1.0);
        assert!((r[0].outcome.spl - 0.775_313_5).abs() < 1e-6);
        assert!((r[1].outcome.soft_spl - 0.428_571_43).abs() < 1e-6);
        // The unreachable goal: Infinity and NaN tokens.
        assert!(
            r[2].outcome.distance_to_goal.is_infinite() && r[2].geodesic_distance.is_infinite()
        );
        assert!(r[2].outcome.spl.is_nan() && r[2].outcome.soft_spl.is_nan());
        assert_eq!(
            run.missing,
            [
                "metrics collisions.count: in no entry; collisions are 0 (ZSON records them only with a video option)"
            ]
        );
    }

    #[test]
    fn non_finite_tokens_are_read_outside_strings_only() {
        let t = r#"[NaN, -Infinity, "NaN in \"Infinity\" text", {"a": Infinity}]"#;
        assert_eq!(
            quote_non_finite(t),
            r#"["NaN", "-Infinity", "NaN in \"Infinity\" text", {"a": "Infinity"}]"#
        );
        let v: Value = serde_json::from_str(&quote_non_finite(t)).unwrap();
        assert!(num(v.get(0)).unwrap().is_nan());
        assert_eq!(num(v.get(1)), Some(f64::NEG_INFINITY));
        assert_eq!(
            num(v.get(2)),
            None,
            "a string that is not a token is not a number"
        );
    }

    #[test]
    fn a_file_that_is_not_zsons_names_the_entry_and_field() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("eval_metrics.json");
        std::fs::write(
            &p,
            r#"[{"metrics": {"spl": 0.1}, "episode": {"episode_id": "1", "scene_id": "s"}}]"#,
        )
        .unwrap();
        let e = load_eval_metrics(&p).unwrap_err().to_string();
        assert!(
            e.contains("entry 0: metrics lack success") && e.contains("eval_metrics.json"),
            "{e}"
        );
        std::fs::write(&p, r#"[{"metrics": {"success": 1, "spl": 1}, "episode": {"episode_id": "1", "scene_id": "s", "start_position": [0, 0, 0], "trajectory": [{"action": "STOP"}]}}]"#).unwrap();
        let e = load_eval_metrics(&p).unwrap_err().to_string();
        assert!(
            e.contains("entry 0: episode.trajectory[0].position: expected 3 numbers"),
            "{e}"
        );
    }
}
