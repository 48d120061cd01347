//! Episode generation: view points of object instances, and ObjectNav / ImageNav episodes sampled
//! on a scene's main navigable area, each random choice seeded by the run seed and episode key.

use crate::category::Category;
use crate::geom::Vec2;
use crate::geometry::{SceneGeometry, Surface};
use crate::nav::{DistanceField, NAV_RES, NavGrid};
use crate::rng::{Rng, seed_for};
use crate::room::RoomType;
use crate::task::{Episode, Goal, GoalInstance, ObjectGoal};

/// View points are navigable places within this distance of the object, metres.
pub const VIEW_POINT_RADIUS: f32 = 1.0;
/// Spacing of view points, metres (the success radius of 0.1 m then covers the area).
pub const VIEW_POINT_SPACING: f32 = 0.1;

/// True when the object `target` can be seen from floor point `p`: the straight line from `p` to the
/// object's footprint centre crosses no wall and no part of another object at least as tall.
pub fn visible_from(geo: &SceneGeometry, p: Vec2, target: usize) -> bool {
    let obj = &geo.scene.objects[target];
    let c = Vec2::from(obj.center);
    let fp = obj.footprint();
    let dir = c - p;
    let top = obj.top();
    let mut blocked = false;
    // Only the stretch up to where the ray enters the target's footprint matters.
    let s_end = fp.ray(p, dir).map_or(1.0, |h| h.s_in.max(0.0));
    geo.walk_ray(p, dir, |pi, s_cell| {
        if pi == u32::MAX {
            return s_cell < s_end && !blocked;
        }
        let prism = &geo.prisms[pi as usize];
        let occludes = match prism.surface {
            Surface::Wall => prism.part.y0 <= 0.0,
            Surface::Object(i) => {
                i as usize != target && prism.part.y1 >= top.min(1.0) && prism.part.y0 < 0.5
            }
        };
        if occludes
            && let Some(h) = prism.ray(p, dir)
            && h.s_in > 0.0
            && h.s_in < s_end
        {
            blocked = true;
            return false;
        }
        true
    });
    !blocked
}

/// View points of object `i` on `nav`'s main area.
pub fn view_points(geo: &SceneGeometry, nav: &NavGrid, i: usize) -> Vec<[f32; 2]> {
    let Some(main) = nav.main_component() else {
        return Vec::new();
    };
    let fp = geo.scene.objects[i].footprint();
    let area = fp.aabb().inflate(VIEW_POINT_RADIUS);
    let stride = (VIEW_POINT_SPACING / NAV_RES).round().max(1.0) as usize;
    let (w, _) = nav.dims();
    nav.free_cells_in_rect(&area)
        .into_iter()
        .filter(|&c| (c % w) % stride == 0 && (c / w) % stride == 0)
        .filter(|&c| nav.component_of(c) == Some(main))
        .map(|c| nav.cell_center(c))
        .filter(|&p| fp.distance(p) <= VIEW_POINT_RADIUS && visible_from(geo, p, i))
        .map(|p| [p.x, p.y])
        .collect()
}

/// The goal text of a category ("chest_of_drawers" → "chest of drawers").
pub fn category_text(c: Category) -> String {
    c.name().replace('_', " ")
}

/// Builds an object goal: a category, optionally qualified by a room type or a second category
/// that must share the room. `None` when no instance in the scene qualifies or none has a view
/// point.
pub fn object_goal(
    geo: &SceneGeometry,
    nav: &NavGrid,
    category: Category,
    room: Option<RoomType>,
    with: Option<Category>,
) -> Option<ObjectGoal> {
    let objects = &geo.scene.objects;
    let instances: Vec<u32> = objects
        .iter()
        .enumerate()
        .filter(|(_, o)| o.category == category)
        .filter(|(_, o)| room.is_none_or(|r| geo.scene.rooms[o.room].kind == r))
        .filter(|(_, o)| {
            with.is_none_or(|w| objects.iter().any(|x| x.category == w && x.room == o.room))
        })
        .map(|(i, _)| i as u32)
        .collect();
    let mut kept = Vec::new();
    for &i in &instances {
        let v = view_points(geo, nav, i as usize);
        if !v.is_empty() {
            kept.push(GoalInstance {
                object: i,
                position: objects[i as usize].center,
                view_points: v,
            });
        }
    }
    if kept.is_empty() {
        return None;
    }
    let text = match (room, with) {
        (Some(r), _) => format!("{} {}", r.name().replace('_', " "), category_text(category)),
        (None, Some(w)) => format!("a {} and a {}", category_text(category), category_text(w)),
        (None, None) => category_text(category),
    };
    Some(ObjectGoal {
        text,
        category,
        room,
        with,
        instances: kept,
    })
}

/// Samples `count` ObjectNav episodes for one scene, goals drawn uniformly from `categories`
/// present in it, starts on the main area between `min_distance` and 30 m (geodesic) from the goal.
pub fn objectnav_episodes(
    geo: &SceneGeometry,
    nav: &NavGrid,
    categories: &[Category],
    count: usize,
    seed: u64,
    min_distance: f32,
) -> Vec<Episode> {
    let goals: Vec<ObjectGoal> = categories
        .iter()
        .filter_map(|&c| object_goal(geo, nav, c, None, None))
        .collect();
    episodes_for_goals(geo, nav, goals, count, seed, min_distance)
}

/// The open-world goals zson can measure: room-qualified and compound goals of the kind the ZSON
/// paper's qualitative study uses.
pub const OPEN_WORLD_GOALS: [(Category, Option<RoomType>, Option<Category>); 9] = [
    (Category::Sink, Some(RoomType::Kitchen), None),
    (Category::Sink, Some(RoomType::Bathroom), None),
    (Category::Sink, None, Some(Category::Stove)),
    (Category::Sink, None, Some(Category::Toilet)),
    (Category::Chair, Some(RoomType::Office), None),
    (Category::Chair, Some(RoomType::Kitchen), None),
    (Category::Cabinet, Some(RoomType::Bathroom), None),
    (Category::TvMonitor, Some(RoomType::Bedroom), None),
    (Category::Plant, None, Some(Category::Sofa)),
];

/// Samples `count` ObjectNav episodes with open-world goals ([`OPEN_WORLD_GOALS`]) present in the
/// scene.
pub fn open_world_episodes(
    geo: &SceneGeometry,
    nav: &NavGrid,
    count: usize,
    seed: u64,
    min_distance: f32,
) -> Vec<Episode> {
    let goals: Vec<ObjectGoal> = OPEN_WORLD_GOALS
        .iter()
        .filter_map(|&(c, r, w)| object_goal(geo, nav, c, r, w))
        .collect();
    episodes_for_goals(geo, nav, goals, count, seed ^ 0x0FE0_0FE0, min_distance)
}

/// The same start with the goal's bare category ("sink" for "kitchen sink" or "a sink and a
/// stove"): the open-world study's control, which tells whether the qualifier changed where the
/// agent went. `None` for an unqualified goal, an image goal, or a category the house cannot
/// reach from the start, or reaches within `min_distance` (another instance beside the start: no
/// episode to speak of).
pub fn unqualified_twin(
    geo: &SceneGeometry,
    nav: &NavGrid,
    ep: &Episode,
    min_distance: f32,
) -> Option<Episode> {
    let Goal::Object(g) = &ep.goal else {
        return None;
    };
    if g.room.is_none() && g.with.is_none() {
        return None;
    }
    let plain = object_goal(geo, nav, g.category, None, None)?;
    let points: Vec<Vec2> = plain.view_points().map(Vec2::from).collect();
    let d = DistanceField::new(nav, &points).distance(nav, Vec2::from(ep.start_position));
    (d.is_finite() && d >= min_distance).then(|| Episode {
        goal: Goal::Object(plain),
        geodesic_distance: d,
        ..ep.clone()
    })
}

/// Samples `count` episodes among `goals` (uniformly), starts between `min_distance` and 30 m.
pub fn episodes_for_goals(
    geo: &SceneGeometry,
    nav: &NavGrid,
    goals: Vec<ObjectGoal>,
    count: usize,
    seed: u64,
    min_distance: f32,
) -> Vec<Episode> {
    if goals.is_empty() {
        return Vec::new();
    }
    let fields: Vec<DistanceField> = goals
        .iter()
        .map(|g| DistanceField::new(nav, &g.view_points().map(Vec2::from).collect::<Vec<_>>()))
        .collect();
    sample_starts(
        geo,
        nav,
        count,
        seed,
        "objectnav",
        |rng| {
            let k = rng.below(goals.len());
            (
                Goal::Object(goals[k].clone()),
                GoalField::Shared(&fields[k]),
            )
        },
        (min_distance, 30.0),
    )
}

/// Samples `count` ImageNav episodes for one scene with geodesic start–goal distance in
/// `[min, max]` (the difficulty bin).
pub fn imagenav_episodes(
    geo: &SceneGeometry,
    nav: &NavGrid,
    count: usize,
    seed: u64,
    min: f32,
    max: f32,
) -> Vec<Episode> {
    let Some(main) = nav.main_component() else {
        return Vec::new();
    };
    let cells: Vec<usize> = nav.cells_in(main).collect();
    sample_starts(
        geo,
        nav,
        count,
        seed,
        "imagenav",
        |rng| {
            let goal = nav.cell_center(cells[rng.below(cells.len())]);
            let heading = rng.range(-std::f32::consts::PI, std::f32::consts::PI);
            (
                Goal::Image {
                    position: [goal.x, goal.y],
                    heading,
                },
                GoalField::Point(goal),
            )
        },
        (min, max),
    )
}

/// The distance field an attempt measures its start with.
enum GoalField<'a> {
    /// A field shared by the attempts with the same goal.
    Shared(&'a DistanceField),
    /// One goal point (a free cell's centre) whose field is built only when the start could be
    /// near enough.
    Point(Vec2),
}

/// Slack of the straight-line test (metres): the geodesic distance is a sum of segment lengths,
/// at least the straight line less f32 rounding (under 1e-5 m across a house).
const STRAIGHT_LINE_SLACK: f32 = 1e-3;

impl GoalField<'_> {
    /// The geodesic distance from `start`, or a value above `max` (possibly infinite) where it
    /// exceeds `max`: a start farther than `max` in a straight line is rejected without a sweep,
    /// which gives the same episodes as measuring it (the geodesic is never shorter than the
    /// straight line).
    fn distance(&self, nav: &NavGrid, start: Vec2, max: f32) -> f32 {
        match self {
            GoalField::Shared(f) => f.distance(nav, start),
            GoalField::Point(g) if (start - *g).length() > max + STRAIGHT_LINE_SLACK => {
                f32::INFINITY
            }
            // The sweep stops a metre past `max` (`BOUND_SLACK`): a farther start had been swept
            // out to wherever it lay, often across the house.
            GoalField::Point(g) => DistanceField::new(nav, &[*g]).distance_within(nav, start, max),
        }
    }
}

fn sample_starts<'a>(
    geo: &SceneGeometry,
    nav: &NavGrid,
    count: usize,
    seed: u64,
    task: &str,
    mut pick_goal: impl FnMut(&mut Rng) -> (Goal, GoalField<'a>),
    (min, max): (f32, f32),
) -> Vec<Episode> {
    let Some(main) = nav.main_component() else {
        return Vec::new();
    };
    let cells: Vec<usize> = nav.cells_in(main).collect();
    let mut out = Vec::new();
    let mut attempt = 0;
    while out.len() < count && attempt < count * 50 {
        let key = format!("{}/{task}/{}/{attempt}", geo.scene.id, out.len());
        attempt += 1;
        let mut rng = Rng::new(seed_for(seed, &key));
        let (goal, field) = pick_goal(&mut rng);
        let start = nav.cell_center(cells[rng.below(cells.len())]);
        let d = field.distance(nav, start, max);
        if d.is_finite() && d >= min && d <= max {
            out.push(Episode {
                episode_id: out.len().to_string(),
                scene_id: geo.scene.id.clone(),
                start_position: [start.x, start.y],
                start_heading: rng.range(-std::f32::consts::PI, std::f32::consts::PI),
                goal,
                geodesic_distance: d,
            });
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::AgentConfig;
    use crate::generator::{SceneGenerator, Split};
    use crate::motion::Action;
    use crate::task::Env;
    use std::sync::Arc;

    fn scene(i: usize) -> Arc<SceneGeometry> {
        Arc::new(
            SceneGeometry::new(SceneGenerator::new().split_scene(Split::Val, i).unwrap()).unwrap(),
        )
    }

    #[test]
    fn the_bounds_reject_only_starts_the_whole_sweep_rejects() {
        let (mut straight, mut swept_past, mut kept) = (0, 0, 0);
        for (house, radius, height) in [(1, 0.1, 1.5), (3, 0.18, 0.88), (5, 0.18, 0.88)] {
            let geo = scene(house);
            let nav = NavGrid::new(&geo, radius, height);
            let cells: Vec<usize> = nav.cells_in(nav.main_component().unwrap()).collect();
            let mut rng = Rng::new(11);
            for _ in 0..150 {
                let goal = nav.cell_center(cells[rng.below(cells.len())]);
                let start = nav.cell_center(cells[rng.below(cells.len())]);
                let whole = DistanceField::new(&nav, &[goal]);
                whole.complete(&nav);
                let want = whole.distance(&nav, start);
                // Bounds at which these houses have starts on every side of both tests.
                for max in [3.0, 6.0, 10.0] {
                    let got = GoalField::Point(goal).distance(&nav, start, max);
                    if got > max {
                        assert!(
                            want > max,
                            "{start:?} is {want} m from {goal:?}, within {max}"
                        );
                        if got.is_infinite() && (start - goal).length() > max {
                            straight += 1;
                        } else {
                            swept_past += 1;
                        }
                    } else {
                        kept += 1;
                        assert_eq!(got.to_bits(), want.to_bits(), "{start:?} to {goal:?}");
                    }
                }
            }
        }
        assert!(
            straight > 20 && swept_past > 20 && kept > 20,
            "{straight} rejected in a straight line, {swept_past} by the sweep, {kept} kept"
        );
    }

    #[test]
    fn view_points_are_near_visible_and_navigable() {
        let geo = scene(0);
        let nav = NavGrid::new(&geo, 0.18, 0.88);
        let g = object_goal(&geo, &nav, geo.scene.objects[0].category, None, None).unwrap();
        assert!(g.view_points().next().is_some());
        for inst in &g.instances {
            let fp = geo.scene.objects[inst.object as usize].footprint();
            for vp in &inst.view_points {
                let p = Vec2::from(*vp);
                assert!(nav.is_navigable(p));
                assert!(fp.distance(p) <= VIEW_POINT_RADIUS + 1e-4);
                assert!(visible_from(&geo, p, inst.object as usize));
            }
        }
    }

    #[test]
    fn room_qualified_goals_only_count_matching_rooms() {
        let (mut kitchen_sinks, mut with_stove) = (0, 0);
        for i in 0..6 {
            let geo = scene(i);
            let nav = NavGrid::new(&geo, 0.18, 0.88);
            if let Some(g) = object_goal(&geo, &nav, Category::Sink, Some(RoomType::Kitchen), None)
            {
                kitchen_sinks += 1;
                assert!(g.object_ids().next().is_some());
                assert_eq!(g.text, "kitchen sink");
                for k in g.object_ids() {
                    let o = &geo.scene.objects[k as usize];
                    assert_eq!(geo.scene.rooms[o.room].kind, RoomType::Kitchen);
                }
            }
            if let Some(g) = object_goal(&geo, &nav, Category::Sink, None, Some(Category::Stove)) {
                with_stove += 1;
                assert!(g.object_ids().next().is_some());
                assert_eq!(g.text, "a sink and a stove");
                for k in g.object_ids() {
                    let room = geo.scene.objects[k as usize].room;
                    assert!(
                        geo.scene
                            .objects
                            .iter()
                            .any(|o| o.room == room && o.category == Category::Stove)
                    );
                }
            }
        }
        // Both kinds of goal were found and checked, not skipped.
        assert!(
            kitchen_sinks > 0 && with_stove > 0,
            "{kitchen_sinks} kitchen sinks, {with_stove} sinks with a stove"
        );
    }

    #[test]
    fn open_world_episodes_carry_their_qualifiers_and_twins_drop_them() {
        let (mut seen, mut twins) = (0, 0);
        for i in 0..6 {
            let geo = scene(i);
            let nav = NavGrid::new(&geo, 0.18, 0.88);
            for e in open_world_episodes(&geo, &nav, 4, 1, 1.0) {
                let Goal::Object(g) = &e.goal else {
                    panic!("object goal expected")
                };
                assert!(g.room.is_some() || g.with.is_some(), "{}", g.text);
                seen += 1;
                let Some(t) = unqualified_twin(&geo, &nav, &e, 1.0) else {
                    continue;
                };
                let Goal::Object(p) = &t.goal else {
                    panic!("object goal expected")
                };
                // The same start, the bare category: its instances include the qualified ones,
                // so it is never farther.
                assert_eq!(
                    (t.start_position, t.start_heading),
                    (e.start_position, e.start_heading)
                );
                assert_eq!((p.category, p.room, p.with), (g.category, None, None));
                assert_eq!(p.text, category_text(g.category));
                assert!((1.0..=e.geodesic_distance + 1e-4).contains(&t.geodesic_distance));
                assert!(p.instances.len() >= g.instances.len());
                twins += 1;
            }
        }
        assert!(seen > 0 && twins > 0, "{seen} episodes, {twins} twins");
    }

    #[test]
    fn an_image_goal_is_visible_as_the_share_of_its_views_objects_in_sight() {
        use crate::render::Outputs;
        use crate::task::{Goal, image_goal_overlap};
        // The overlap itself: each object counted up to the goal view's share of it.
        let goal = [(3u16, 0.2f32), (5, 0.1), (9, 0.1)];
        assert_eq!(image_goal_overlap(&goal, &goal), 1.0);
        assert_eq!(image_goal_overlap(&goal, &[(4, 0.5)]), 0.0);
        let half = image_goal_overlap(&goal, &[(3, 0.5), (7, 0.3)]);
        assert!((half - 0.5).abs() < 1e-6, "{half}");
        let part = image_goal_overlap(&goal, &[(5, 0.05), (9, 0.4)]);
        assert!((part - 0.375).abs() < 1e-6, "{part}");
        assert_eq!(image_goal_overlap(&[], &goal), 0.0);
        // In an episode that starts on its goal pose, the view is the goal view; turned away,
        // it shows less of it.
        let geo = scene(0);
        let mut env = Env::new(geo.clone(), AgentConfig::A, Some(Outputs::SEMANTIC));
        let mut checked = 0;
        for mut ep in imagenav_episodes(&geo, env.nav(), 8, 3, 1.5, 5.0) {
            let Goal::Image { position, heading } = ep.goal else {
                unreachable!()
            };
            (ep.start_position, ep.start_heading) = (position, heading);
            env.reset(&ep).unwrap();
            env.step(Action::TurnLeft).unwrap();
            let back = env.step(Action::TurnRight).unwrap();
            let Some(at_goal) = back.info.goal_visible else {
                continue; // a goal view of bare walls: no object to judge by
            };
            assert!((at_goal - 1.0).abs() < 1e-5, "{}: {at_goal}", ep.episode_id);
            for _ in 0..6 {
                env.step(Action::TurnLeft).unwrap();
            }
            let away = env.info().unwrap().goal_visible.unwrap();
            assert!(away < 0.5, "{}: facing away {away}", ep.episode_id);
            checked += 1;
        }
        assert!(checked >= 4, "{checked} goal views with objects");
    }

    #[test]
    fn steps_end_terminated_or_truncated_with_their_outcome() {
        use crate::task::Outcome;
        let geo = scene(0);
        let mut env = Env::new(geo.clone(), AgentConfig::B, None);
        let ep = objectnav_episodes(&geo, env.nav(), &Category::HM3D, 1, 7, 1.0).remove(0);
        env.max_steps = 3;
        // A turn: neither; STOP far from the goal: terminated, stopped outside.
        env.reset(&ep).unwrap();
        let r = env.step(Action::TurnLeft).unwrap();
        assert!(!r.terminated && !r.truncated && !r.done() && r.outcome().is_none());
        let r = env.step(Action::Stop).unwrap();
        assert!(r.terminated && !r.truncated);
        assert_eq!(r.outcome(), Some(Outcome::StoppedOutside));
        // Three turns: truncated at the limit.
        env.reset(&ep).unwrap();
        for _ in 0..2 {
            assert!(!env.step(Action::TurnLeft).unwrap().done());
        }
        let r = env.step(Action::TurnLeft).unwrap();
        assert!(!r.terminated && r.truncated);
        assert_eq!(r.outcome(), Some(Outcome::StepLimit));
        // STOP outside on the last step: both, and the step limit is the outcome.
        env.reset(&ep).unwrap();
        env.step(Action::TurnLeft).unwrap();
        env.step(Action::TurnLeft).unwrap();
        let r = env.step(Action::Stop).unwrap();
        assert!(r.terminated && r.truncated);
        assert_eq!(r.outcome(), Some(Outcome::StepLimit));
        // The oracle's STOP: success.
        env.max_steps = 500;
        env.reset(&ep).unwrap();
        let r = loop {
            let r = env.step(env.oracle_action()).unwrap();
            if r.done() {
                break r;
            }
        };
        assert!(r.terminated && !r.truncated);
        assert_eq!(r.outcome(), Some(Outcome::Success));
        for o in Outcome::ALL {
            assert_eq!(Outcome::from_name(o.name()), Some(o));
            assert_eq!(serde_json::to_string(&o).unwrap(), format!("\"{o}\""));
        }
    }

    #[test]
    fn oracle_succeeds_on_objectnav_and_imagenav() {
        let mut successes = 0;
        let mut spl_sum = 0.0;
        let mut n = 0;
        for i in 0..4 {
            let geo = scene(i);
            let cfg = AgentConfig::B;
            let mut env = Env::new(geo.clone(), cfg, None);
            let mut eps = objectnav_episodes(&geo, env.nav(), &Category::HM3D, 3, 7, 1.0);
            eps.extend(imagenav_episodes(&geo, env.nav(), 2, 7, 1.5, 5.0));
            for ep in &eps {
                env.reset(ep).unwrap();
                loop {
                    let r = env.step(env.oracle_action()).unwrap();
                    if r.done() {
                        if !r.info.success {
                            eprintln!(
                                "{} {} {}: d={} steps={} geo={} coll={}",
                                ep.scene_id,
                                ep.episode_id,
                                ep.task_name(),
                                r.info.distance_to_goal,
                                r.info.num_steps,
                                ep.geodesic_distance,
                                r.info.collisions
                            );
                        }
                        n += 1;
                        successes += usize::from(r.info.success);
                        spl_sum += r.info.spl;
                        break;
                    }
                }
            }
        }
        assert!(n >= 10);
        assert_eq!(successes, n, "the oracle must always succeed");
        assert!(
            spl_sum / n as f32 > 0.9,
            "oracle SPL {}",
            spl_sum / n as f32
        );
    }

    #[test]
    fn episodes_are_deterministic_and_random_agent_collides_sometimes() {
        let geo = scene(1);
        let nav = NavGrid::new(&geo, 0.18, 0.88);
        let a = objectnav_episodes(&geo, &nav, &Category::ALL, 5, 3, 1.0);
        let b = objectnav_episodes(&geo, &nav, &Category::ALL, 5, 3, 1.0);
        assert_eq!(a, b);
        let mut env = Env::new(geo.clone(), AgentConfig::B, None);
        env.reset(&a[0]).unwrap();
        let mut rng = Rng::new(1);
        let mut collisions = 0;
        for _ in 0..200 {
            let act = Action::from_id(1 + rng.below(3) as u8).unwrap();
            let r = env.step(act).unwrap();
            collisions = r.info.collisions;
            if r.done() {
                break;
            }
            assert!(r.info.distance_to_goal.is_finite());
        }
        assert!(collisions > 0);
    }
}
