//! The open-world study (ZSON's qualitative study of goals such as "kitchen sink" and "a sink and
//! a stove"): for each episode the rooms the agent visited, in order, and the room it called STOP
//! in (from the recorded `room`); for each qualified goal, how often its episodes stop in the
//! room it names against its control, the same start with the bare category (`zson-gen
//! --open-world` writes both), found by scene, start and category.

use std::collections::BTreeMap;

use serde::Serialize;
use zson_record::schema::EpisodeRecord;
use zson_sim::task::Outcome;

/// Where one episode went.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Visit {
    /// Scene id.
    pub scene_id: String,
    /// Episode id.
    pub episode_id: String,
    /// The goal text.
    pub goal: String,
    /// The room a room-qualified goal names.
    pub goal_room: Option<String>,
    /// The rooms visited, in order of first visit.
    pub rooms: Vec<String>,
    /// The room of the STOP (`None`: the episode hit the step limit).
    pub stop_room: Option<String>,
    /// Whether it succeeded.
    pub success: bool,
}

/// [`Visit`] of a recorded episode.
pub fn visit(ep: &EpisodeRecord) -> Visit {
    let mut rooms: Vec<String> = Vec::new();
    for r in ep.steps.iter().filter_map(|s| s.room.as_ref()) {
        if !rooms.contains(r) {
            rooms.push(r.clone());
        }
    }
    let stopped = matches!(
        ep.outcome.outcome,
        Some(Outcome::Success | Outcome::StoppedOutside)
    );
    Visit {
        scene_id: ep.start.scene_id.clone(),
        episode_id: ep.start.episode_id.clone(),
        goal: ep.start.goal.clone(),
        goal_room: ep.start.goal_room.clone(),
        rooms,
        stop_room: ep
            .steps
            .last()
            .filter(|_| stopped)
            .and_then(|s| s.room.clone()),
        success: ep.outcome.success > 0.5,
    }
}

/// One qualified goal's episodes against their controls.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct GoalStudy {
    /// The goal text ("kitchen sink", "a sink and a stove").
    pub goal: String,
    /// The room it names, for a room-qualified goal.
    pub named_room: Option<String>,
    /// Its episodes.
    pub episodes: usize,
    /// Of them, successes.
    pub successes: usize,
    /// Of them, STOPs in the named room.
    pub stopped_in_room: usize,
    /// Their controls found (same scene, start and category, bare goal).
    pub controls: usize,
    /// Of those, successes.
    pub control_successes: usize,
    /// Of those, STOPs in the room the qualified goal names.
    pub control_stopped_in_room: usize,
}

/// The study over `eps`: every qualified goal (room-qualified, or compound "a … and a …"), in
/// text order.
pub fn study(eps: &[EpisodeRecord]) -> Vec<GoalStudy> {
    let key = |e: &EpisodeRecord| {
        (
            e.start.scene_id.clone(),
            e.start.start_position.map(f32::to_bits),
            e.start.goal_category.clone(),
        )
    };
    let qualified =
        |e: &EpisodeRecord| e.start.goal_room.is_some() || e.start.goal.contains(" and ");
    // Controls: bare goals, whose text is their category's.
    let controls: BTreeMap<_, &EpisodeRecord> = eps
        .iter()
        .filter(|e| !qualified(e))
        .map(|e| (key(e), e))
        .collect();
    let mut out: BTreeMap<String, GoalStudy> = BTreeMap::new();
    for e in eps.iter().filter(|e| qualified(e)) {
        let v = visit(e);
        let in_room = |v: &Visit| v.goal_room.is_some() && v.stop_room == v.goal_room;
        let g = out.entry(v.goal.clone()).or_insert_with(|| GoalStudy {
            goal: v.goal.clone(),
            named_room: v.goal_room.clone(),
            ..Default::default()
        });
        g.episodes += 1;
        g.successes += usize::from(v.success);
        g.stopped_in_room += usize::from(in_room(&v));
        if let Some(c) = controls.get(&key(e)) {
            let cv = visit(c);
            g.controls += 1;
            g.control_successes += usize::from(cv.success);
            g.control_stopped_in_room +=
                usize::from(v.goal_room.is_some() && cv.stop_room == v.goal_room);
        }
    }
    out.into_values().collect()
}

/// The study as a table: per goal, SR and the share of STOPs in the named room, beside the
/// controls'.
pub fn table(rows: &[GoalStudy]) -> String {
    let pct = |k: usize, n: usize| {
        if n == 0 {
            "-".to_string()
        } else {
            format!("{:.0}%", 100.0 * k as f64 / n as f64)
        }
    };
    let mut s = format!(
        "{:<24} {:>4} {:>6} {:>14}   {:>8} {:>6} {:>14}\n",
        "goal", "n", "SR", "stop in room", "controls", "SR", "stop in room"
    );
    for r in rows {
        let room = |k: usize, n: usize| {
            if r.named_room.is_some() {
                pct(k, n)
            } else {
                "-".into()
            }
        };
        s.push_str(&format!(
            "{:<24} {:>4} {:>6} {:>14}   {:>8} {:>6} {:>14}\n",
            r.goal,
            r.episodes,
            pct(r.successes, r.episodes),
            room(r.stopped_in_room, r.episodes),
            r.controls,
            pct(r.control_successes, r.controls),
            room(r.control_stopped_in_room, r.controls),
        ));
    }
    s.push_str(
        "\ncontrols: the same start with the bare category; \"stop in room\": STOPs in the room the goal names\n",
    );
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use zson_record::fixture;

    fn ep(
        id: &str,
        goal: &str,
        room: Option<&str>,
        start: f32,
        rooms: &[&str],
        outcome: &str,
    ) -> EpisodeRecord {
        let mut e = fixture::episode("s", 1, rooms.len() as u32);
        e.start.episode_id = id.into();
        e.start.goal = goal.into();
        e.start.goal_category = Some("sink".into());
        e.start.goal_room = room.map(str::to_string);
        e.start.start_position = [start, 0.0, 0.0];
        // The fixture's steps (one more than asked, the start) end in the last room listed.
        for (i, s) in e.steps.iter_mut().enumerate() {
            s.room = Some(rooms[i.min(rooms.len() - 1)].to_string());
        }
        e.outcome.outcome = Outcome::from_name(outcome);
        e.outcome.success = f32::from(u8::from(outcome == "success"));
        e
    }

    #[test]
    fn qualified_goals_are_set_against_their_controls() {
        let eps = vec![
            // "kitchen sink" from start 1: passes the hallway, stops in the kitchen; its control
            // stops in the bathroom.
            ep(
                "0",
                "kitchen sink",
                Some("kitchen"),
                1.0,
                &["hallway", "kitchen", "kitchen"],
                "success",
            ),
            ep("1", "sink", None, 1.0, &["hallway", "bathroom"], "success"),
            // From start 2: stops in the bathroom anyway; its control, in the kitchen.
            ep(
                "2",
                "kitchen sink",
                Some("kitchen"),
                2.0,
                &["bathroom", "hallway", "bathroom"],
                "stopped_outside",
            ),
            ep("3", "sink", None, 2.0, &["kitchen"], "success"),
            // A compound goal without a control, and one that hits the step limit.
            ep(
                "4",
                "a sink and a stove",
                None,
                3.0,
                &["kitchen"],
                "step_limit",
            ),
        ];
        let v = visit(&eps[2]);
        assert_eq!(v.rooms, ["bathroom", "hallway"]);
        assert_eq!(v.stop_room.as_deref(), Some("bathroom"));
        assert_eq!(visit(&eps[4]).stop_room, None, "no STOP");
        let s = study(&eps);
        assert_eq!(s.len(), 2);
        let (compound, kitchen) = (&s[0], &s[1]);
        assert_eq!(
            (kitchen.episodes, kitchen.successes, kitchen.stopped_in_room),
            (2, 1, 1)
        );
        assert_eq!(
            (
                kitchen.controls,
                kitchen.control_successes,
                kitchen.control_stopped_in_room
            ),
            (2, 2, 1)
        );
        assert_eq!(
            (compound.goal.as_str(), compound.episodes, compound.controls),
            ("a sink and a stove", 1, 0)
        );
        let t = table(&s);
        assert!(t.contains("kitchen sink") && t.contains("50%"), "{t}");
    }
}
