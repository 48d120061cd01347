//! The per-episode output of the official ZSON / habitat-baselines evaluation
//! (`eval_metrics.json`): a list of `{"metrics": {...}, "episode": {...}}`, the episode with its
//! trajectory of actions, positions and rotations, so that those results sit beside zson's.
//!
//! Metric keys are Habitat's (`success`, `spl`, `softspl` or `soft_spl`, `distance_to_goal`,
//! `collisions.count` or `collisions: {count}`, `num_steps`); missing ones are taken from the
//! trajectory (steps: its actions; path length: its positions) or left at their defaults.

use std::path::Path;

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

fn num(v: Option<&Value>) -> Option<f64> {
    v.and_then(Value::as_f64)
}

/// Reads `path` as habitat-baselines' per-episode evaluation output.
pub fn load_eval_metrics(path: &Path) -> Result<Vec<EpisodeRow>, HabitatError> {
    let err = |message: String| HabitatError {
        path: path.display().to_string(),
        message,
    };
    let text = std::fs::read_to_string(path).map_err(|e| err(e.to_string()))?;
    let v: Value = serde_json::from_str(&text).map_err(|e| err(format!("not JSON: {e}")))?;
    let list = v
        .as_array()
        .ok_or_else(|| err("expected a list of {\"metrics\", \"episode\"} entries".into()))?;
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
        let scene_id = text("scene_id").ok_or_else(|| at("episode lacks scene_id"))?;
        let success = num(metrics.get("success")).ok_or_else(|| at("metrics lack success"))?;
        let spl = num(metrics.get("spl")).ok_or_else(|| at("metrics lack spl"))?;
        let traj = ep.get("trajectory");
        let actions = traj
            .and_then(|t| t.get("actions"))
            .and_then(Value::as_array);
        let positions: Vec<[f64; 3]> = traj
            .and_then(|t| t.get("positions"))
            .and_then(Value::as_array)
            .map(|ps| {
                ps.iter()
                    .filter_map(|p| {
                        let a = p.as_array()?;
                        Some([
                            a.first()?.as_f64()?,
                            a.get(1)?.as_f64()?,
                            a.get(2)?.as_f64()?,
                        ])
                    })
                    .collect()
            })
            .unwrap_or_default();
        let walked: f64 = positions
            .windows(2)
            .map(|w| ((w[1][0] - w[0][0]).powi(2) + (w[1][2] - w[0][2]).powi(2)).sqrt())
            .sum();
        let collisions = num(metrics.get("collisions.count"))
            .or_else(|| num(metrics.get("collisions").and_then(|c| c.get("count"))))
            .unwrap_or(0.0);
        let num_steps = num(metrics.get("num_steps"))
            .or_else(|| actions.map(|a| a.len() as f64))
            .unwrap_or(0.0);
        let category = text("object_category");
        let geodesic = num(ep.get("info").and_then(|i| i.get("geodesic_distance")))
            .or_else(|| num(ep.get("geodesic_distance")))
            .unwrap_or(f64::NAN);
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
            agent: "habitat-baselines".into(),
            checkpoint: None,
            goal_encoder: None,
            config: String::new(),
            seed: 0,
            geodesic_distance: geodesic as f32,
            outcome: EpisodeOutcome {
                scene_id,
                episode_id,
                success: success as f32,
                angle_success: num(metrics.get("angle_success")).unwrap_or(0.0) as f32,
                spl: spl as f32,
                soft_spl: num(metrics.get("softspl"))
                    .or_else(|| num(metrics.get("soft_spl")))
                    .unwrap_or(f64::NAN) as f32,
                distance_to_goal: num(metrics.get("distance_to_goal")).unwrap_or(f64::NAN) as f32,
                angle_to_goal: num(metrics.get("angle_to_goal")).unwrap_or(0.0) as f32,
                collisions: collisions as u32,
                num_steps: num_steps as u32,
                path_length: walked as f32,
                outcome: if success > 0.5 { "success" } else { "failure" }.into(),
            },
        });
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_habitat_baselines_output_and_names_what_is_missing() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("eval_metrics.json");
        std::fs::write(
            &p,
            r#"[{"metrics": {"success": 1.0, "spl": 0.8, "softspl": 0.7, "distance_to_goal": 0.05, "collisions": {"count": 2}},
                 "episode": {"episode_id": 7, "scene_id": "hm3d/val/00800.glb", "object_category": "chair",
                             "info": {"geodesic_distance": 4.5},
                             "trajectory": {"actions": [1, 1, 0], "positions": [[0,0,0],[0.25,0,0],[0.5,0,0]], "rotations": [[0,0,0,1],[0,0,0,1],[0,0,0,1]]}}},
                {"metrics": {"success": 0.0, "spl": 0.0}, "episode": {"episode_id": "8", "scene_id": "s"}}]"#,
        )
        .unwrap();
        let rows = load_eval_metrics(&p).unwrap();
        assert_eq!(rows.len(), 2);
        let r = &rows[0];
        assert_eq!(
            (r.episode_id.as_str(), r.goal_category.as_deref()),
            ("7", Some("chair"))
        );
        assert_eq!((r.outcome.num_steps, r.outcome.collisions), (3, 2));
        assert!(
            (r.outcome.path_length - 0.5).abs() < 1e-6 && (r.geodesic_distance - 4.5).abs() < 1e-6
        );
        assert!((r.outcome.soft_spl - 0.7).abs() < 1e-6);
        assert_eq!(rows[1].task, "imagenav");
        std::fs::write(
            &p,
            r#"[{"metrics": {"spl": 0.1}, "episode": {"episode_id": 1, "scene_id": "s"}}]"#,
        )
        .unwrap();
        let e = load_eval_metrics(&p).unwrap_err().to_string();
        assert!(
            e.contains("entry 0: metrics lack success") && e.contains("eval_metrics.json"),
            "{e}"
        );
    }
}
