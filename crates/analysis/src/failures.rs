//! The failure taxonomy: every failed episode gets one primary mode by the rules below, applied
//! in order to its step records (so it works on any recording in zson's schema, ObjectNav and
//! ImageNav), and secondary flags for the other behaviours it shows.
//!
//! "Seen" reads each step's `goal_visible`. ObjectNav: the goal covers at least [`SEEN_FRACTION`]
//! of the view. ImageNav: the view shows at least [`SEEN_OVERLAP`] of the goal view's objects
//! (`zson_sim::task::image_goal_overlap`). An ImageNav episode fails unless it has angle success
//! (stopped within 1 m *and* facing within 25° of the goal heading), so rule 0 applies to it.
//!
//! 0. `angle_failure` (ImageNav): it stopped within the success distance, facing wrong.
//! 1. `stop_failure`: the agent was inside the success area at some step but the episode failed.
//! 2. `wrong_room` (ObjectNav): the goal names a room ("kitchen sink"), and the agent called STOP
//!    within [`CONFUSION_RADIUS`] of an instance of the category in another room.
//! 3. `stop_short` (ImageNav): it called STOP outside the success distance but within
//!    [`STOP_SHORT_DISTANCE`] of the goal.
//! 4. `stop_too_far`: it called STOP outside the area after the goal was seen (the paper's
//!    "stopping short").
//! 5. `misidentification`: it called STOP without ever seeing the goal (ObjectNav: the category
//!    of the nearest other object within [`CONFUSION_RADIUS`] of where it stopped is recorded as
//!    the confusion, dresser → cabinet; ImageNav: it took another view for the goal's).
//! 6. `stuck`: it hit the step limit after a run of at least [`STUCK_RUN`] collisions without
//!    getting nearer.
//! 7. `looping`: it hit the step limit with at least [`LOOP_SHARE`] of its steps back within
//!    [`LOOP_RADIUS`] of where it had been [`LOOP_GAP`] or more steps before.
//! 8. `recognition_failure`: it saw the goal but never got [`APPROACH`] nearer than where it first
//!    saw it.
//! 9. `no_stop`: it saw the goal and approached it but never called STOP.
//! 10. `exploration`: it never saw the goal and never stopped.

use std::collections::BTreeMap;

use serde::Serialize;
use zson_record::schema::{EpisodeRecord, StepRecord};
use zson_sim::task::Outcome;

/// The goal counts as seen once it covers this share of the view (1%: a few objects' worth of
/// pixels at 128×128, well above single stray pixels at a doorway's edge).
pub const SEEN_FRACTION: f32 = 0.01;
/// An image goal counts as seen once the view shows half of the goal view's objects (by the
/// share of the view each covers there).
pub const SEEN_OVERLAP: f32 = 0.5;
/// ImageNav: a STOP this near the goal, outside the success distance, is stopping short, metres
/// (twice the success distance).
pub const STOP_SHORT_DISTANCE: f32 = 2.0;
/// Collisions in a row, without progress, that make an episode `stuck` (8 steps is two metres
/// of attempted motion).
pub const STUCK_RUN: usize = 8;
/// How near an earlier position a step must come to count as a revisit, metres (about one
/// forward step and the agent's radius).
pub const LOOP_RADIUS: f32 = 0.3;
/// How many steps back a position must be to count as "earlier" (turning on the spot is not a
/// loop).
pub const LOOP_GAP: usize = 20;
/// Share of revisiting steps that makes an episode `looping`.
pub const LOOP_SHARE: f32 = 0.4;
/// How much nearer than at first sight the agent must get to have approached the goal, metres.
pub const APPROACH: f32 = 0.5;
/// How near the stop position an object must be to count as what the agent stopped at,
/// metres (the ObjectNav success distance is 0.1 m from a view point, itself within about 1 m
/// of the object: 2 m takes in the object the agent was looking at, not the next room's).
pub const CONFUSION_RADIUS: f32 = 2.0;

/// A failure mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// ImageNav: stopped within the success distance, facing wrong.
    AngleFailure,
    /// Was inside the success area, failed anyway.
    StopFailure,
    /// Stopped at an instance of the category in another room than the goal names.
    WrongRoom,
    /// ImageNav: stopped outside the success distance, within [`STOP_SHORT_DISTANCE`].
    StopShort,
    /// Stopped outside the area after seeing the goal.
    StopTooFar,
    /// Stopped without ever seeing the goal.
    Misidentification,
    /// Collided repeatedly without progress until the step limit.
    Stuck,
    /// Revisited the same places until the step limit.
    Looping,
    /// Saw the goal, never approached it.
    RecognitionFailure,
    /// Saw and approached the goal, never called STOP.
    NoStop,
    /// Never saw the goal, never stopped.
    Exploration,
}

impl Mode {
    /// The mode's name, as tables print it.
    pub fn name(self) -> &'static str {
        match self {
            Mode::AngleFailure => "angle_failure",
            Mode::StopFailure => "stop_failure",
            Mode::WrongRoom => "wrong_room",
            Mode::StopShort => "stop_short",
            Mode::StopTooFar => "stop_too_far",
            Mode::Misidentification => "misidentification",
            Mode::Stuck => "stuck",
            Mode::Looping => "looping",
            Mode::RecognitionFailure => "recognition_failure",
            Mode::NoStop => "no_stop",
            Mode::Exploration => "exploration",
        }
    }
}

/// A failed episode's classification.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Failure {
    /// Scene id.
    pub scene_id: String,
    /// Episode id.
    pub episode_id: String,
    /// Goal category (or the task for ImageNav).
    pub category: String,
    /// The primary mode.
    pub mode: Mode,
    /// Other behaviours the episode shows.
    pub flags: Vec<Mode>,
    /// The nearest the agent came to the goal, metres.
    pub closest: f32,
    /// The category of the nearest other object within [`CONFUSION_RADIUS`] of where the agent
    /// stopped (episodes that ended with STOP).
    pub confusion: Option<String>,
}

/// The nearest box labelled other than "wall" within [`CONFUSION_RADIUS`] of `at` (x, z) whose
/// label `keep` accepts: its label and distance (to the box's footprint, approximately: centre
/// distance less the smaller half size).
fn nearest_object(
    ep: &EpisodeRecord,
    at: (f32, f32),
    keep: impl Fn(&str) -> bool,
) -> Option<(String, f32)> {
    ep.start
        .boxes
        .iter()
        .filter(|b| b.label != "wall" && keep(&b.label))
        .map(|b| {
            let d = (b.center[0] - at.0).hypot(b.center[2] - at.1);
            let d = (d - b.half_size[0].min(b.half_size[2])).max(0.0);
            (b.label.clone(), d)
        })
        .filter(|(_, d)| *d <= CONFUSION_RADIUS)
        .min_by(|a, b| a.1.total_cmp(&b.1))
}

/// The success radius of the task: ObjectNav's distance is to the nearest view point (success
/// within 0.1 m of one), ImageNav's to the goal (success within 1 m).
fn success_radius(task: &str) -> f32 {
    if task == "imagenav" { 1.0 } else { 0.1 }
}

fn stuck(steps: &[StepRecord]) -> bool {
    let mut run = 0usize;
    let mut best = f32::INFINITY;
    for s in steps {
        if s.collided && s.distance_to_goal >= best - 1e-3 {
            run += 1;
            if run >= STUCK_RUN {
                return true;
            }
        } else {
            run = 0;
        }
        best = best.min(s.distance_to_goal);
    }
    false
}

fn looping(steps: &[StepRecord]) -> bool {
    if steps.len() <= LOOP_GAP {
        return false;
    }
    // Earlier positions in a grid of LOOP_RADIUS cells: a revisit lies in one of the 3 × 3
    // cells around a step, so the rule costs O(steps), not O(steps²).
    let pos = |s: &StepRecord| (s.position[0], s.position[2]);
    let cell = |v: f32| (v / LOOP_RADIUS).floor() as i64;
    let mut grid: std::collections::HashMap<(i64, i64), Vec<(f32, f32)>> =
        std::collections::HashMap::new();
    let mut revisits = 0usize;
    for i in LOOP_GAP..steps.len() {
        // Steps before i − LOOP_GAP are "earlier" for step i.
        if i > LOOP_GAP {
            let (a, b) = pos(&steps[i - LOOP_GAP - 1]);
            grid.entry((cell(a), cell(b))).or_default().push((a, b));
        }
        let (x, z) = pos(&steps[i]);
        let (cx, cz) = (cell(x), cell(z));
        let near = (-1..=1).any(|dx| {
            (-1..=1).any(|dz| {
                grid.get(&(cx + dx, cz + dz))
                    .is_some_and(|v| v.iter().any(|&(a, b)| (a - x).hypot(b - z) <= LOOP_RADIUS))
            })
        });
        revisits += usize::from(near);
    }
    revisits as f32 >= LOOP_SHARE * steps.len() as f32
}

/// Classifies an episode; `None` when it succeeded (ImageNav: with angle success).
pub fn classify(ep: &EpisodeRecord) -> Option<Failure> {
    let image = ep.start.task == "imagenav";
    let succeeded = if image {
        ep.outcome.angle_success > 0.5
    } else {
        ep.outcome.success > 0.5
    };
    if succeeded {
        return None;
    }
    let steps = &ep.steps;
    let radius = success_radius(&ep.start.task);
    let seen_at = if image { SEEN_OVERLAP } else { SEEN_FRACTION };
    let closest = steps
        .iter()
        .map(|s| s.distance_to_goal)
        .fold(f32::INFINITY, f32::min);
    let first_seen = steps
        .iter()
        .position(|s| s.goal_visible.unwrap_or(0.0) >= seen_at);
    let seen = first_seen.is_some();
    let approached = first_seen.is_some_and(|i| {
        let at_sight = steps[i].distance_to_goal;
        steps[i..]
            .iter()
            .any(|s| s.distance_to_goal <= at_sight - APPROACH)
    });
    let stopped = ep.outcome.outcome == Some(Outcome::StoppedOutside);
    let (is_stuck, is_looping) = (stuck(steps), looping(steps));
    let category = ep.start.goal_category.as_deref().unwrap_or("");
    let stop_at = steps.last().map(|s| (s.position[0], s.position[2]));
    // An image goal names no category to confuse.
    let confusion = stop_at
        .filter(|_| stopped && !image)
        .and_then(|at| nearest_object(ep, at, |l| l != category))
        .map(|(l, _)| l);
    let wrong_room = stopped
        && ep.start.goal_room.as_ref().is_some_and(|goal_room| {
            let stop_room = steps.last().and_then(|s| s.room.as_deref());
            stop_room != Some(goal_room.as_str())
                && stop_at.is_some_and(|at| nearest_object(ep, at, |l| l == category).is_some())
        });
    let stop_distance = steps.last().map_or(f32::INFINITY, |s| s.distance_to_goal);
    let mode = if image && ep.outcome.success > 0.5 {
        Mode::AngleFailure
    } else if closest <= radius {
        Mode::StopFailure
    } else if wrong_room {
        Mode::WrongRoom
    } else if image && stopped && stop_distance <= STOP_SHORT_DISTANCE {
        Mode::StopShort
    } else if stopped && seen {
        Mode::StopTooFar
    } else if stopped {
        Mode::Misidentification
    } else if is_stuck {
        Mode::Stuck
    } else if is_looping {
        Mode::Looping
    } else if seen && !approached {
        Mode::RecognitionFailure
    } else if seen {
        Mode::NoStop
    } else {
        Mode::Exploration
    };
    let flags = [(is_stuck, Mode::Stuck), (is_looping, Mode::Looping)]
        .into_iter()
        .filter(|&(on, m)| on && m != mode)
        .map(|(_, m)| m)
        .collect();
    Some(Failure {
        scene_id: ep.start.scene_id.clone(),
        episode_id: ep.start.episode_id.clone(),
        category: ep.start.category_or_task(),
        mode,
        flags,
        closest,
        confusion,
    })
}

/// Mode × category counts, and per mode the episodes sorted by how close the agent came.
pub fn table(failures: &[Failure], episodes: usize) -> String {
    let mut counts: BTreeMap<Mode, BTreeMap<String, usize>> = BTreeMap::new();
    for f in failures {
        *counts
            .entry(f.mode)
            .or_default()
            .entry(f.category.clone())
            .or_default() += 1;
    }
    let mut s = format!(
        "{} failed of {episodes} episodes\n{:<22} {:>6} {:>7}  by category\n",
        failures.len(),
        "mode",
        "n",
        "share"
    );
    for (mode, cats) in &counts {
        let n: usize = cats.values().sum();
        let by: Vec<String> = cats.iter().map(|(c, k)| format!("{c} {k}")).collect();
        s.push_str(&format!(
            "{:<22} {:>6} {:>6.1}%  {}\n",
            mode.name(),
            n,
            100.0 * n as f32 / failures.len().max(1) as f32,
            by.join(", ")
        ));
    }
    let mut pairs: BTreeMap<(String, String), usize> = BTreeMap::new();
    for f in failures {
        if let (Mode::Misidentification, Some(c)) = (f.mode, &f.confusion) {
            *pairs.entry((f.category.clone(), c.clone())).or_default() += 1;
        }
    }
    if !pairs.is_empty() {
        let mut sorted: Vec<_> = pairs.into_iter().collect();
        sorted.sort_by(|a, b| b.1.cmp(&a.1).then_with(|| a.0.cmp(&b.0)));
        s.push_str("\nmisidentification confusions (goal → object stopped at):\n");
        for ((goal, other), n) in sorted {
            s.push_str(&format!("  {goal} → {other}: {n}\n"));
        }
    }
    for mode in counts.keys() {
        let mut eps: Vec<&Failure> = failures.iter().filter(|f| f.mode == *mode).collect();
        eps.sort_by(|a, b| a.closest.total_cmp(&b.closest));
        s.push_str(&format!("\n{} (closest first):\n", mode.name()));
        for f in eps {
            let flags: Vec<&str> = f.flags.iter().map(|m| m.name()).collect();
            s.push_str(&format!(
                "  {} ep {} ({}): closest {:.2} m{}\n",
                f.scene_id,
                f.episode_id,
                f.category,
                f.closest,
                if flags.is_empty() {
                    String::new()
                } else {
                    format!(", also {}", flags.join(", "))
                }
            ));
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use zson_record::schema::{CameraInfo, EpisodeOutcome, EpisodeStart};

    fn step(k: u32, x: f32, d: f32, visible: f32, collided: bool) -> StepRecord {
        StepRecord {
            episode_id: "e".into(),
            step: k,
            position: [x, 0.0, 0.0],
            rotation: [0.0, 0.0, 0.0, 1.0],
            action: Some(1),
            action_name: None,
            reward: 0.0,
            reward_terms: [0.0; 5],
            distance_to_goal: d,
            angle_to_goal: 0.0,
            collided,
            goal_visible: Some(visible),
            room: None,
            goal_similarity: None,
            action_probs: None,
            value: None,
            rgb: None,
            depth: None,
        }
    }

    fn episode(steps: Vec<StepRecord>, outcome: &str) -> EpisodeRecord {
        EpisodeRecord {
            start: EpisodeStart {
                scene_id: "s".into(),
                episode_id: "e".into(),
                task: "objectnav".into(),
                goal: "bed".into(),
                goal_category: Some("bed".into()),
                goal_room: None,
                agent: "a".into(),
                checkpoint: None,
                goal_encoder: None,
                privileged: Some(false),
                config: "B".into(),
                seed: 0,
                start_position: [0.0; 3],
                start_rotation: [0.0, 0.0, 0.0, 1.0],
                geodesic_distance: 5.0,
                goal_position: None,
                goal_rotation: None,
                goal_image: None,
                camera: CameraInfo::default(),
                shortest_path: vec![],
                goal_embedding: None,
                boxes: vec![],
                map: None,
                map_origin: [0.0; 2],
                map_pixels_per_metre: 20.0,
            },
            outcome: EpisodeOutcome {
                scene_id: "s".into(),
                episode_id: "e".into(),
                success: 0.0,
                angle_success: 0.0,
                spl: 0.0,
                soft_spl: 0.0,
                distance_to_goal: steps.last().map_or(5.0, |s| s.distance_to_goal),
                angle_to_goal: 0.0,
                collisions: 0,
                num_steps: steps.len() as u32,
                path_length: 0.0,
                outcome: Outcome::from_name(outcome),
            },
            steps,
        }
    }

    /// Walks forward along x, one 0.25 m step at a time, from distance `d0` getting `gain` nearer
    /// a step, the goal visible from step `seen_at`.
    fn walk(n: u32, d0: f32, gain: f32, seen_at: Option<u32>) -> Vec<StepRecord> {
        (0..n)
            .map(|k| {
                let vis = if seen_at.is_some_and(|s| k >= s) {
                    0.05
                } else {
                    0.0
                };
                step(
                    k,
                    0.25 * k as f32,
                    (d0 - gain * k as f32).max(0.0),
                    vis,
                    false,
                )
            })
            .collect()
    }

    /// 100 steps back and forth between x = 0 and x = 1, ten steps at each, 4 m from the goal.
    fn shuttle() -> Vec<StepRecord> {
        (0..100)
            .map(|k| {
                step(
                    k,
                    if (k / 10) % 2 == 0 { 0.0 } else { 1.0 },
                    4.0,
                    0.0,
                    false,
                )
            })
            .collect()
    }

    fn mode(ep: &EpisodeRecord) -> Mode {
        classify(ep).unwrap().mode
    }

    #[test]
    fn each_rule_on_hand_built_steps() {
        // Reached the area (0.05 m), then wandered off and stopped.
        let mut s = walk(10, 1.0, 0.1, Some(2));
        s.push(step(10, 3.0, 0.05, 0.2, false));
        s.push(step(11, 3.2, 0.6, 0.2, false));
        assert_eq!(mode(&episode(s, "stopped_outside")), Mode::StopFailure);
        assert_eq!(
            mode(&episode(walk(10, 3.0, 0.1, Some(3)), "stopped_outside")),
            Mode::StopTooFar
        );
        assert_eq!(
            mode(&episode(walk(10, 3.0, 0.1, None), "stopped_outside")),
            Mode::Misidentification
        );
        // Bumping a wall for ten steps, no nearer.
        let s: Vec<_> = (0..30)
            .map(|k| step(k, 1.0, 4.0, 0.0, (5..15).contains(&k)))
            .collect();
        assert_eq!(mode(&episode(s, "step_limit")), Mode::Stuck);
        // Back and forth between two places.
        assert_eq!(mode(&episode(shuttle(), "step_limit")), Mode::Looping);
        // Saw the goal at 4 m, never got nearer.
        assert_eq!(
            mode(&episode(walk(40, 4.0, 0.0, Some(5)), "step_limit")),
            Mode::RecognitionFailure
        );
        // Saw it, came 2 m nearer, never stopped.
        assert_eq!(
            mode(&episode(walk(40, 4.0, 0.05, Some(5)), "step_limit")),
            Mode::NoStop
        );
        assert_eq!(
            mode(&episode(walk(40, 6.0, 0.0, None), "step_limit")),
            Mode::Exploration
        );
    }

    /// An ImageNav episode: distances to the goal pose, `goal_visible` the goal view's overlap.
    fn image_episode(steps: Vec<StepRecord>, outcome: &str) -> EpisodeRecord {
        let mut ep = episode(steps, outcome);
        ep.start.task = "imagenav".into();
        ep.start.goal = "image goal".into();
        ep.start.goal_category = None;
        ep
    }

    /// `walk` with the goal view's overlap `overlap` from step `seen_at`.
    fn image_walk(
        n: u32,
        d0: f32,
        gain: f32,
        seen_at: Option<u32>,
        overlap: f32,
    ) -> Vec<StepRecord> {
        let mut s = walk(n, d0, gain, seen_at);
        for st in &mut s {
            st.goal_visible = st.goal_visible.map(|v| if v > 0.0 { overlap } else { 0.0 });
        }
        s
    }

    #[test]
    fn each_imagenav_rule_on_hand_built_steps() {
        let m = |ep: EpisodeRecord| mode(&ep);
        // Stopped 0.6 m from the goal (a success by distance) but facing wrong.
        let mut ep = image_episode(image_walk(10, 3.0, 0.27, Some(2), 0.9), "success");
        ep.outcome.success = 1.0;
        assert_eq!(m(ep.clone()), Mode::AngleFailure);
        ep.outcome.angle_success = 1.0;
        assert!(classify(&ep).is_none(), "angle success is success");
        // Came within 1 m, then stopped 3 m away.
        let mut s = image_walk(10, 2.0, 0.12, Some(1), 0.9);
        s.push(step(10, 3.0, 3.0, 0.1, false));
        assert_eq!(m(image_episode(s, "stopped_outside")), Mode::StopFailure);
        // Stopped 1.5 m short, whether or not it saw the goal's view.
        for seen in [Some(2), None] {
            let s = image_walk(10, 3.0, 0.15, seen, 0.8);
            assert_eq!(m(image_episode(s, "stopped_outside")), Mode::StopShort);
        }
        // Stopped 4 m away after seeing the goal view: too far; a glimpse (overlap 0.3) is not
        // seeing it, so the same stop is a misidentification.
        let far = |overlap| {
            image_episode(
                image_walk(10, 6.0, 0.2, Some(3), overlap),
                "stopped_outside",
            )
        };
        assert_eq!(m(far(0.7)), Mode::StopTooFar);
        assert_eq!(m(far(0.3)), Mode::Misidentification);
        assert_eq!(classify(&far(0.3)).unwrap().confusion, None);
        // The step-limit modes read the same signal.
        let s: Vec<_> = (0..30)
            .map(|k| step(k, 1.0, 4.0, 0.0, (5..15).contains(&k)))
            .collect();
        assert_eq!(m(image_episode(s, "step_limit")), Mode::Stuck);
        assert_eq!(m(image_episode(shuttle(), "step_limit")), Mode::Looping);
        let limit = |gain, seen| image_episode(image_walk(40, 4.0, gain, seen, 0.6), "step_limit");
        assert_eq!(m(limit(0.0, Some(5))), Mode::RecognitionFailure);
        assert_eq!(m(limit(0.05, Some(5))), Mode::NoStop);
        assert_eq!(m(limit(0.0, None)), Mode::Exploration);
        // The ImageNav-only modes never apply to ObjectNav: 1.5 m short is too far there.
        let s = walk(10, 3.0, 0.15, Some(2));
        assert_eq!(mode(&episode(s, "stopped_outside")), Mode::StopTooFar);
    }

    #[test]
    fn successes_are_not_failures_and_flags_stack() {
        let mut ok = episode(walk(5, 1.0, 0.25, Some(0)), "success");
        ok.outcome.success = 1.0;
        assert!(classify(&ok).is_none());
        // Stopped without seeing the goal after getting stuck: primary misidentification, flagged.
        let s: Vec<_> = (0..30).map(|k| step(k, 1.0, 4.0, 0.0, k < 12)).collect();
        let f = classify(&episode(s, "stopped_outside")).unwrap();
        assert_eq!(
            (f.mode, f.flags.clone()),
            (Mode::Misidentification, vec![Mode::Stuck])
        );
        let t = table(&[f], 2);
        assert!(
            t.contains("1 failed of 2") && t.contains("misidentification"),
            "{t}"
        );
    }

    /// The episode as `task` records it: ImageNav has no goal category and no goal room.
    fn as_task(mut ep: EpisodeRecord, task: &str) -> EpisodeRecord {
        ep.start.task = task.into();
        if task == "imagenav" {
            ep.start.goal = "image".into();
            ep.start.goal_category = None;
            ep.start.goal_room = None;
        }
        ep
    }

    /// Every mode, on hand-built episodes, under both tasks. The tasks differ in their success
    /// radius (ImageNav 1 m from the goal, ObjectNav 0.1 m from a view point) and in ImageNav
    /// having no category (so no wrong room, and any object counts as the confusion).
    #[test]
    fn every_mode_under_both_tasks_with_its_closest_distance() {
        let stuck_steps = |n: u32| -> Vec<StepRecord> {
            (0..n)
                .map(|k| step(k, 1.0, 4.0, 0.0, (5..15).contains(&k)))
                .collect()
        };
        let mut reached = walk(10, 1.0, 0.1, Some(2));
        reached.push(step(10, 3.0, 0.05, 0.2, false));
        reached.push(step(11, 3.2, 0.6, 0.2, false));
        // The stop at x = 2.25 with a bed 0.54 m off and a dresser 0.7 m off (footprint
        // distances: centre distance less 0.3).
        let mut beside_bed = episode(walk(10, 3.0, 0.1, None), "stopped_outside");
        beside_bed.start.boxes = vec![object("bed", 2.25, 0.84), object("dresser", 2.25, 1.0)];
        let mut wrong_room = beside_bed.clone();
        wrong_room.start.goal_room = Some("bedroom".into());
        wrong_room.steps.last_mut().unwrap().room = Some("hallway".into());
        use Mode::*;
        // (what, episode, ObjectNav's mode, ImageNav's mode, closest, confusion ObjectNav / ImageNav)
        type Case<'a> = (
            &'a str,
            EpisodeRecord,
            Mode,
            Mode,
            f32,
            [Option<&'a str>; 2],
        );
        let cases: Vec<Case> = vec![
            // 0.05 m at step 10: inside both areas.
            (
                "reached",
                episode(reached, "stopped_outside"),
                StopFailure,
                StopFailure,
                0.05,
                [None; 2],
            ),
            // 2.0 − 0.15·11 = 0.35 m: inside ImageNav's 1 m, outside ObjectNav's 0.1 m.
            (
                "near stop",
                episode(walk(12, 2.0, 0.15, Some(3)), "stopped_outside"),
                StopTooFar,
                StopFailure,
                0.35,
                [None; 2],
            ),
            // 3.0 − 0.1·9 = 2.1 m, seen from step 3 (covering 5% of the view: an object seen, an
            // image goal's view not, which takes half its objects).
            (
                "far stop",
                episode(walk(10, 3.0, 0.1, Some(3)), "stopped_outside"),
                StopTooFar,
                Misidentification,
                2.1,
                [None; 2],
            ),
            // Never seen: the nearest other object; ObjectNav leaves out the goal's category, an
            // image goal names none.
            (
                "blind stop",
                beside_bed.clone(),
                Misidentification,
                Misidentification,
                2.1,
                [Some("dresser"), None],
            ),
            // Beside a bed, in the hallway, for "bedroom bed".
            (
                "wrong room",
                wrong_room,
                WrongRoom,
                Misidentification,
                2.1,
                [Some("dresser"), None],
            ),
            // Ten collisions in a row (steps 5–14) at 4 m, no nearer.
            (
                "stuck",
                episode(stuck_steps(30), "step_limit"),
                Stuck,
                Stuck,
                4.0,
                [None; 2],
            ),
            // 72 of the 100 steps (9 of each 10-step leg from step 21) revisit a place from 20+
            // steps before: 40% is 40.
            (
                "shuttle",
                episode(shuttle(), "step_limit"),
                Looping,
                Looping,
                4.0,
                [None; 2],
            ),
            // Seen at 4 m from step 5, never nearer.
            (
                "stares",
                episode(walk(40, 4.0, 0.0, Some(5)), "step_limit"),
                RecognitionFailure,
                Exploration,
                4.0,
                [None; 2],
            ),
            // Seen at 3.75 m, came to 4.0 − 0.05·39 = 2.05 m.
            (
                "no stop",
                episode(walk(40, 4.0, 0.05, Some(5)), "step_limit"),
                NoStop,
                Exploration,
                2.05,
                [None; 2],
            ),
            // Came to 4.0 − 0.08·39 = 0.88 m without stopping: inside ImageNav's area only.
            (
                "passed by",
                episode(walk(40, 4.0, 0.08, Some(5)), "step_limit"),
                NoStop,
                StopFailure,
                0.88,
                [None; 2],
            ),
            (
                "wanders",
                episode(walk(40, 6.0, 0.0, None), "step_limit"),
                Exploration,
                Exploration,
                6.0,
                [None; 2],
            ),
        ];
        let mut seen = std::collections::BTreeSet::new();
        for (what, ep, obj_mode, img_mode, closest, confusion) in cases {
            for (task, want, conf) in [
                ("objectnav", obj_mode, confusion[0]),
                ("imagenav", img_mode, confusion[1]),
            ] {
                let f = classify(&as_task(ep.clone(), task)).unwrap();
                assert_eq!(f.mode, want, "{what} under {task}");
                assert!(
                    (f.closest - closest).abs() < 1e-4,
                    "{what}: closest {}",
                    f.closest
                );
                assert_eq!(f.confusion.as_deref(), conf, "{what} under {task}");
                assert!(f.flags.is_empty(), "{what} under {task}: {:?}", f.flags);
                let category = if task == "imagenav" {
                    "imagenav"
                } else {
                    "bed"
                };
                assert_eq!(f.category, category);
                seen.insert(f.mode);
            }
        }
        assert_eq!(seen.len(), 9, "every mode: {seen:?}");
    }

    #[test]
    fn the_table_counts_shares_and_orders_by_closest() {
        let mut blind = episode(walk(10, 3.0, 0.1, None), "stopped_outside");
        blind.start.boxes = vec![object("dresser", 2.25, 1.0)];
        let mut far = episode(walk(10, 3.0, 0.1, Some(3)), "stopped_outside");
        far.start.episode_id = "7".into();
        let mut near = episode(walk(12, 2.0, 0.15, Some(3)), "stopped_outside");
        near.start.episode_id = "8".into();
        near.start.goal_category = Some("sofa".into());
        let wander = episode(walk(40, 6.0, 0.0, None), "step_limit");
        let failures: Vec<Failure> = [blind, far, near, wander]
            .iter()
            .map(|e| classify(e).unwrap())
            .collect();
        // 4 of 10 failed: 2 stopped too far (one bed at 2.10 m, one sofa at 0.35 m: 50%), one
        // misidentification (25%) and one exploration (25%).
        let want = "\
4 failed of 10 episodes
mode                        n   share  by category
stop_too_far                2   50.0%  bed 1, sofa 1
misidentification           1   25.0%  bed 1
exploration                 1   25.0%  bed 1

misidentification confusions (goal → object stopped at):
  bed → dresser: 1

stop_too_far (closest first):
  s ep 8 (sofa): closest 0.35 m
  s ep 7 (bed): closest 2.10 m

misidentification (closest first):
  s ep e (bed): closest 2.10 m

exploration (closest first):
  s ep e (bed): closest 6.00 m
";
        assert_eq!(table(&failures, 10), want);
    }

    fn object(label: &str, x: f32, z: f32) -> zson_record::schema::SceneBox {
        zson_record::schema::SceneBox {
            label: label.into(),
            center: [x, 0.5, z],
            half_size: [0.3, 0.5, 0.3],
            yaw: 0.0,
            color: [0; 3],
        }
    }

    #[test]
    fn misidentification_records_the_nearest_other_object_and_wrong_room_needs_a_room() {
        // Stops at x = 2.25 (ten steps) without seeing the bed: a dresser 1 m away, a wall and
        // a far sofa do not count.
        let mut ep = episode(walk(10, 6.0, 0.1, None), "stopped_outside");
        ep.start.boxes = vec![
            object("wall", 2.25, 0.2),
            object("dresser", 2.25, 1.3),
            object("sofa", 9.0, 0.0),
        ];
        let f = classify(&ep).unwrap();
        assert_eq!(f.mode, Mode::Misidentification);
        assert_eq!(f.confusion.as_deref(), Some("dresser"));
        let t = table(&[f], 1);
        assert!(t.contains("bed → dresser: 1"), "{t}");
        // The same stop beside a bed, for "bedroom bed", while in the hallway: wrong_room.
        ep.start.boxes.push(object("bed", 2.0, -1.0));
        ep.start.goal_room = Some("bedroom".into());
        ep.steps.last_mut().unwrap().room = Some("hallway".into());
        assert_eq!(classify(&ep).unwrap().mode, Mode::WrongRoom);
        // In the named room it is not.
        ep.steps.last_mut().unwrap().room = Some("bedroom".into());
        assert_eq!(classify(&ep).unwrap().mode, Mode::Misidentification);
        // Nor without a room in the goal.
        ep.start.goal_room = None;
        ep.steps.last_mut().unwrap().room = Some("hallway".into());
        assert_eq!(classify(&ep).unwrap().mode, Mode::Misidentification);
    }
}
