//! The summary table printed at the end of an evaluation (overall and per goal category).

use std::collections::BTreeMap;

use serde::Serialize;
use zson_record::schema::EpisodeOutcome;

/// Means of the metrics over a group of episodes.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Row {
    /// Episodes in the group.
    pub episodes: usize,
    /// Success rate.
    pub success: f64,
    /// Mean SPL.
    pub spl: f64,
    /// Mean SoftSPL.
    pub soft_spl: f64,
    /// Mean final distance to goal (finite ones).
    pub distance_to_goal: f64,
    /// Mean number of steps.
    pub num_steps: f64,
    /// Mean collisions.
    #[serde(rename = "collisions.count")]
    pub collisions: f64,
}

impl Row {
    /// Means over `outcomes`.
    pub fn of<'a>(outcomes: impl IntoIterator<Item = &'a EpisodeOutcome>) -> Row {
        let mut r = Row::default();
        let mut finite = 0usize;
        for o in outcomes {
            r.episodes += 1;
            r.success += f64::from(o.success);
            r.spl += f64::from(o.spl);
            r.soft_spl += f64::from(o.soft_spl);
            if o.distance_to_goal.is_finite() {
                r.distance_to_goal += f64::from(o.distance_to_goal);
                finite += 1;
            }
            r.num_steps += f64::from(o.num_steps);
            r.collisions += f64::from(o.collisions);
        }
        if r.episodes > 0 {
            let n = r.episodes as f64;
            r.success /= n;
            r.spl /= n;
            r.soft_spl /= n;
            r.num_steps /= n;
            r.collisions /= n;
        }
        r.distance_to_goal = if finite > 0 {
            r.distance_to_goal / finite as f64
        } else {
            f64::NAN
        };
        r
    }
}

/// The whole summary: overall and by goal category.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// All episodes.
    pub overall: Row,
    /// By goal category (or "imagenav").
    pub by_category: BTreeMap<String, Row>,
}

impl Summary {
    /// Groups outcomes by the category of each episode's goal.
    pub fn new(outcomes: &[(String, EpisodeOutcome)]) -> Summary {
        let mut groups: BTreeMap<String, Vec<&EpisodeOutcome>> = BTreeMap::new();
        for (cat, o) in outcomes {
            groups.entry(cat.clone()).or_default().push(o);
        }
        Summary {
            overall: Row::of(outcomes.iter().map(|(_, o)| o)),
            by_category: groups.into_iter().map(|(k, v)| (k, Row::of(v))).collect(),
        }
    }

    /// The table as text.
    pub fn table(&self) -> String {
        let mut s = String::new();
        s.push_str(&format!(
            "{:<20} {:>5} {:>7} {:>7} {:>8} {:>9} {:>7} {:>10}\n",
            "goal", "n", "SR", "SPL", "SoftSPL", "dist_goal", "steps", "collisions"
        ));
        let line = |name: &str, r: &Row| {
            format!(
                "{:<20} {:>5} {:>6.1}% {:>7.3} {:>8.3} {:>9.2} {:>7.1} {:>10.1}\n",
                name,
                r.episodes,
                100.0 * r.success,
                r.spl,
                r.soft_spl,
                r.distance_to_goal,
                r.num_steps,
                r.collisions
            )
        };
        for (k, r) in &self.by_category {
            s.push_str(&line(k, r));
        }
        s.push_str(&"-".repeat(80));
        s.push('\n');
        s.push_str(&line("overall", &self.overall));
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn outcome(success: f32, spl: f32, d: f32) -> EpisodeOutcome {
        EpisodeOutcome {
            scene_id: "s".into(),
            episode_id: "e".into(),
            success,
            angle_success: 0.0,
            spl,
            soft_spl: spl,
            distance_to_goal: d,
            angle_to_goal: 0.0,
            collisions: 2,
            num_steps: 10,
            path_length: 2.0,
            outcome: None,
        }
    }

    #[test]
    fn means_by_hand() {
        let rows = vec![
            ("bed".to_string(), outcome(1.0, 0.8, 0.05)),
            ("bed".to_string(), outcome(0.0, 0.0, 2.0)),
            ("sofa".to_string(), outcome(1.0, 0.5, f32::INFINITY)),
        ];
        let s = Summary::new(&rows);
        assert!((s.overall.success - 2.0 / 3.0).abs() < 1e-9);
        assert!((s.overall.spl - 1.3 / 3.0).abs() < 1e-6);
        assert!(
            (s.overall.distance_to_goal - 1.025).abs() < 1e-6,
            "infinite distances are left out"
        );
        assert_eq!(s.by_category["bed"].episodes, 2);
        assert!(s.table().contains("overall"));
    }
}
