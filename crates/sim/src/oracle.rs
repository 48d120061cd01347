//! The shortest-path oracle's planner: a search over the states the body can actually reach,
//! stepped by the simulator's own motion ([`Collider::apply`], with its collision and sliding
//! rules), as Habitat's `GreedyGeodesicFollower` steps the real agent. A path the geodesic field
//! suggests but the body cannot walk (a corner cut, a gap the grid thinks free) is walked around,
//! not pushed into.
//!
//! A* over (position to 1 cm, heading index), minimising what SPL measures: a move costs the
//! distance it covers (in forward steps), a turn [`TURN_COST`], and a move that touches an
//! obstacle [`COLLISION_COST`] more, so contact is made only when nothing else gets there. The
//! heuristic is the geodesic distance left beyond the success radius, in forward steps. The
//! goal is a state within the success distance (and, for an image goal, facing its heading to
//! within half a turn), followed by STOP.

use std::cmp::Ordering;
use std::collections::{BinaryHeap, HashMap};

use crate::geom::wrap_angle;
use crate::motion::{Action, AgentState, Collider};
use crate::nav::{DistanceField, NavGrid};

/// Extra cost of a move that touches an obstacle, in steps.
pub const COLLISION_COST: f32 = 4.0;

/// Cost of a turn, in steps: small, as a turn adds nothing to the path, but not nothing, so that
/// of two paths of one length the one with fewer turns is taken.
pub const TURN_COST: f32 = 0.05;

/// Weight of the heuristic (weighted A*): above 1 the search expands far fewer states and its
/// paths may be longer than the shortest by at most this factor.
pub const HEURISTIC_WEIGHT: f32 = 1.1;

/// States the search may expand before it gives up (the oracle then falls back to its greedy rule).
pub const MAX_EXPANSIONS: usize = 400_000;

/// What the planner needs of the world and the body.
pub struct Planner<'a> {
    /// The body's collisions.
    pub collider: &'a Collider,
    /// The navigable grid the field was built on.
    pub nav: &'a NavGrid,
    /// Geodesic distance to the goal.
    pub field: &'a DistanceField,
    /// Forward step, metres.
    pub step: f32,
    /// Turn, radians.
    pub turn: f32,
    /// Whether a blocked move slides along the obstacle.
    pub sliding: bool,
    /// Success distance, metres.
    pub success_distance: f32,
    /// The heading to face before stopping (image goals).
    pub heading: Option<f32>,
}

/// A queued state: lowest `f` first, then lowest `h` (deeper), then insertion order.
#[derive(PartialEq)]
struct Open {
    f: f32,
    h: f32,
    order: u32,
    node: u32,
}

impl Eq for Open {}

impl Ord for Open {
    fn cmp(&self, o: &Self) -> Ordering {
        o.f.total_cmp(&self.f)
            .then(o.h.total_cmp(&self.h))
            .then(o.order.cmp(&self.order))
    }
}

impl PartialOrd for Open {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}

struct Node {
    state: AgentState,
    turns: i32,
    g: f32,
    parent: u32,
    action: Action,
}

impl Planner<'_> {
    fn distance(&self, s: &AgentState) -> f32 {
        self.field.distance(self.nav, s.position)
    }

    fn at_goal(&self, s: &AgentState, d: f32) -> bool {
        d <= self.success_distance * 0.999
            && self
                .heading
                .is_none_or(|h| wrap_angle(h - s.heading).abs() <= self.turn * 0.5)
    }

    fn h(&self, d: f32) -> f32 {
        HEURISTIC_WEIGHT * ((d - self.success_distance).max(0.0) / self.step)
    }

    /// The actions from `start` to a state at the goal, each with the state it is taken in,
    /// ending with STOP; `None` when no reachable state within the budget is at the goal.
    pub fn plan(&self, start: AgentState) -> Option<Vec<(AgentState, Action)>> {
        let n = (std::f32::consts::TAU / self.turn).round().max(1.0) as i32;
        let key = |s: &AgentState, turns: i32| {
            (
                (s.position.x * 100.0).round() as i32,
                (s.position.y * 100.0).round() as i32,
                turns.rem_euclid(n),
            )
        };
        let mut nodes = vec![Node {
            state: start,
            turns: 0,
            g: 0.0,
            parent: u32::MAX,
            action: Action::Stop,
        }];
        let mut best: HashMap<(i32, i32, i32), u32> = HashMap::new();
        best.insert(key(&start, 0), 0);
        let mut open = BinaryHeap::new();
        let d0 = self.distance(&start);
        open.push(Open {
            f: self.h(d0),
            h: self.h(d0),
            order: 0,
            node: 0,
        });
        let mut order = 1u32;
        let mut expanded = 0usize;
        while let Some(Open { node, .. }) = open.pop() {
            let (state, turns, g) = {
                let n = &nodes[node as usize];
                (n.state, n.turns, n.g)
            };
            if best.get(&key(&state, turns)) != Some(&node) {
                continue; // a cheaper way here was found after this one was queued
            }
            if self.at_goal(&state, self.distance(&state)) {
                return Some(self.path(&nodes, node));
            }
            expanded += 1;
            if expanded > MAX_EXPANSIONS {
                return None;
            }
            for action in [Action::MoveForward, Action::TurnLeft, Action::TurnRight] {
                let moved = self
                    .collider
                    .apply(state, action, self.step, self.turn, self.sliding);
                let next_turns = match action {
                    Action::TurnLeft => turns + 1,
                    Action::TurnRight => turns - 1,
                    _ => turns,
                };
                if action == Action::MoveForward
                    && (moved.state.position - state.position).length() < 1e-4
                {
                    continue; // blocked: a step that goes nowhere
                }
                let cost = match action {
                    Action::MoveForward => {
                        (moved.state.position - state.position).length() / self.step
                    }
                    _ => TURN_COST,
                } + if moved.collided { COLLISION_COST } else { 0.0 };
                let k = key(&moved.state, next_turns);
                let ng = g + cost;
                if best.get(&k).is_some_and(|&i| nodes[i as usize].g <= ng) {
                    continue;
                }
                let h = self.h(self.distance(&moved.state));
                if !h.is_finite() {
                    continue; // off the field: nowhere the goal can be reached from
                }
                let id = nodes.len() as u32;
                nodes.push(Node {
                    state: moved.state,
                    turns: next_turns,
                    g: ng,
                    parent: node,
                    action,
                });
                best.insert(k, id);
                open.push(Open {
                    f: ng + h,
                    h,
                    order,
                    node: id,
                });
                order += 1;
            }
        }
        None
    }

    fn path(&self, nodes: &[Node], end: u32) -> Vec<(AgentState, Action)> {
        let mut out = vec![(nodes[end as usize].state, Action::Stop)];
        let mut i = end;
        while nodes[i as usize].parent != u32::MAX {
            let n = &nodes[i as usize];
            out.push((nodes[n.parent as usize].state, n.action));
            i = n.parent;
        }
        out.reverse();
        out
    }
}

#[cfg(test)]
mod tests {
    use crate::category::Category;
    use crate::config::AgentConfig;
    use crate::episodes::{imagenav_episodes, objectnav_episodes};
    use crate::generator::{SceneGenerator, Split};
    use crate::geom::{Rect, Vec2};
    use crate::geometry::SceneGeometry;
    use crate::motion::{Action, AgentState, Collider};
    use crate::nav::{DistanceField, NAV_RES, NavGrid};
    use crate::scene::tests::two_rooms;

    use super::Planner;

    /// The navigable area and the geodesic fields are built for the body that collides: every
    /// free cell of the main area is a place that body can stand, at both configurations.
    #[test]
    fn every_navigable_cell_is_clear_for_the_colliding_body() {
        let g = SceneGenerator::new();
        for cfg in [AgentConfig::A, AgentConfig::B] {
            let mut bad = Vec::new();
            let mut cells = 0usize;
            for i in 0..Split::Val.len() {
                let geo = SceneGeometry::new(g.split_scene(Split::Val, i).unwrap()).unwrap();
                let nav = NavGrid::new(&geo, cfg.radius, cfg.height);
                let collider = Collider::new(&geo, cfg.radius, cfg.height);
                let main = nav.main_component().unwrap();
                for c in nav.cells_in(main) {
                    cells += 1;
                    let p = nav.cell_center(c);
                    if !collider.is_clear(p) {
                        bad.push((i, p));
                    }
                }
            }
            assert!(cells > 10_000);
            // Starts, image goals and view points are only placed where that body can stand.
            for i in 0..4 {
                let geo = SceneGeometry::new(g.split_scene(Split::Val, i).unwrap()).unwrap();
                let nav = NavGrid::new(&geo, cfg.radius, cfg.height);
                let collider = Collider::new(&geo, cfg.radius, cfg.height);
                let mut eps = objectnav_episodes(&geo, &nav, &Category::HM3D, 5, 3, 1.0);
                eps.extend(imagenav_episodes(&geo, &nav, 5, 3, 1.5, 10.0));
                assert!(eps.len() >= 8);
                for e in &eps {
                    let mut points = vec![Vec2::from(e.start_position)];
                    points.extend(e.goal_points());
                    for p in points {
                        if !collider.is_clear(p) {
                            bad.push((i, p));
                        }
                    }
                }
            }
            assert!(
                bad.is_empty(),
                "configuration {}: {} of {cells} navigable cells overlap an obstacle, e.g. {:?}",
                cfg.name,
                bad.len(),
                &bad[..bad.len().min(5)]
            );
        }
    }

    /// The plan is judged by lengths computed by hand, not by the field it follows. In
    /// `two_rooms` (rooms x 0–4 and 4–8, z 0–3; the wall between them is centred on x = 4, 0.1
    /// thick, so x 3.95–4.05, with a 0.9 m door centred at z = 1.5: opening z 1.05–1.95; below it
    /// the wall runs from z = −0.05, through the outer wall, so there is no way round below), the
    /// start S = (1.0, 0.5) and goal G = (7.0, 0.5) cannot see each other. For a disc of radius r
    /// the free space is everything at least r from the walls; the lower jamb's top corners
    /// C1 = (3.95, 1.05) and C2 = (4.05, 1.05) are rounded to quarter circles of radius r, so the
    /// shortest path is: the tangent from S to the circle about C1, the arc over it, the straight
    /// 0.1 m across the jamb's top at z = 1.05 + r, the arc about C2, the tangent down to G.
    /// With d = |C1 − S| = √(2.95² + 0.55²) = 3.000833, α = atan2(0.55, 2.95) = 0.184324 (the
    /// corner's elevation seen from S) and β = asin(r / d) (the tangent's extra rise), the tangent
    /// leaves S at elevation α + β, is √(d² − r²) long and meets the circle where its normal is
    /// (−sin(α+β), cos(α+β)), on the corner's upper-left quarter as 0 < α+β < 90°; the arc turns
    /// that heading back to level, α + β radians. G is S mirrored in x = 4, so
    ///   L = 2·√(d² − r²) + 2·r·(α + β) + 0.1:
    ///   A (r = 0.10): β = 0.033330, L = 2·2.999167 + 0.2·0.217654 + 0.1 = 6.141864;
    ///   B (r = 0.18): β = 0.060019, L = 2·2.995430 + 0.36·0.244344 + 0.1 = 6.178823
    /// (the test computes both sides with the general formula, not assuming the symmetry). The
    /// corners are where it bends only if the door is wide enough for the disc (0.9 − 2r > 0) and
    /// the path over the lower jamb, at z = 1.05 + r, stays r clear of the upper one's corners at
    /// z = 1.95 (1.05 + r < 1.95 − r); S and G are ≥ 0.45 m from every wall, more than r.
    #[test]
    fn the_plan_walks_the_hand_computed_shortest_path_round_a_door() {
        let scene = two_rooms();
        let t = scene.wall_thickness;
        let door = scene.doors[0].clone();
        assert_eq!((door.center, door.width, t), ([4.0, 1.5], 0.9, 0.1));
        let (lo, hi) = (
            door.center[1] - door.width * 0.5,
            door.center[1] + door.width * 0.5,
        );
        let c1 = Vec2::new(door.center[0] - t * 0.5, lo);
        let c2 = Vec2::new(door.center[0] + t * 0.5, lo);
        // The wall pieces either side of the opening, as wall_boxes makes them.
        let jambs = [
            Rect::new(Vec2::new(c1.x, -0.05), Vec2::new(c2.x, lo)),
            Rect::new(Vec2::new(c1.x, hi), Vec2::new(c2.x, 3.05)),
        ];
        let geo = SceneGeometry::new(scene).unwrap();
        let (start, goal) = (Vec2::new(1.0, 0.5), Vec2::new(7.0, 0.5));
        let success_distance = 0.2;
        for cfg in [AgentConfig::A, AgentConfig::B] {
            let r = cfg.radius;
            assert!(door.width - 2.0 * r > 0.0 && lo + r < hi - r);
            let tangent = |p: Vec2, c: Vec2| ((p - c).length_squared() - r * r).sqrt();
            // The tangent's elevation, which the arc about the corner turns back to level.
            let turned = |p: Vec2, c: Vec2| {
                let d = c - p;
                let a = d.y.atan2(d.x.abs()) + (r / d.length()).asin();
                assert!(a > 0.0 && a < std::f32::consts::FRAC_PI_2);
                a
            };
            let shortest = tangent(start, c1)
                + tangent(goal, c2)
                + r * (turned(start, c1) + turned(goal, c2))
                + (c2.x - c1.x);
            let by_hand = if r < 0.15 { 6.141864 } else { 6.178823 };
            assert!(
                (shortest - by_hand).abs() < 1e-4,
                "configuration {}: formula {shortest} vs the hand value {by_hand}",
                cfg.name
            );

            // The oracle's planner, built as Env builds it.
            let nav = NavGrid::new(&geo, cfg.radius, cfg.height);
            let collider = Collider::new(&geo, cfg.radius, cfg.height);
            let field = DistanceField::new(&nav, &[goal]);
            // The field itself against the hand computation, to a cell.
            let from_field = field.distance(&nav, start);
            assert!(
                (from_field - shortest).abs() <= NAV_RES,
                "configuration {}: field {from_field} vs exact {shortest}",
                cfg.name
            );
            let planner = Planner {
                collider: &collider,
                nav: &nav,
                field: &field,
                step: cfg.forward_step,
                turn: cfg.turn_deg.to_radians(),
                sliding: cfg.allow_sliding,
                success_distance,
                heading: None,
            };
            // Heading −90° faces +x (heading_forward(θ) = (−sin θ, −cos θ)).
            let s0 = AgentState {
                position: start,
                heading: -std::f32::consts::FRAC_PI_2,
            };
            let plan = planner
                .plan(s0)
                .unwrap_or_else(|| panic!("configuration {}: no plan", cfg.name));
            assert_eq!(plan.last().map(|(_, a)| *a), Some(Action::Stop));
            assert!(
                plan[..plan.len() - 1]
                    .iter()
                    .all(|(_, a)| *a != Action::Stop)
            );

            // Replay the actions through the collider, keeping our own account of the walk.
            let mut state = s0;
            let mut walked = 0.0f32;
            let mut crossings = 0;
            for (planned, action) in &plan {
                assert_eq!(*planned, state, "configuration {}: off the plan", cfg.name);
                let moved = collider.apply(
                    state,
                    *action,
                    cfg.forward_step,
                    cfg.turn_deg.to_radians(),
                    cfg.allow_sliding,
                );
                assert!(
                    !moved.collided,
                    "configuration {}: {action} at {state:?} collides",
                    cfg.name
                );
                let (a, b) = (state.position, moved.state.position);
                walked += (b - a).length();
                // Where a straight move crosses the wall's centre line x = 4, the disc's centre
                // must be in the opening, r clear of both jambs.
                if (a.x - door.center[0]) * (b.x - door.center[0]) <= 0.0 && a.x != b.x {
                    let z = a.y + (door.center[0] - a.x) / (b.x - a.x) * (b.y - a.y);
                    assert!(
                        z >= lo + r - 1e-3 && z <= hi - r + 1e-3,
                        "configuration {}: crosses the wall at z = {z}",
                        cfg.name
                    );
                    crossings += 1;
                }
                for j in &jambs {
                    assert!(
                        j.distance(b) >= r - 1e-4,
                        "configuration {}: {b:?} in a jamb",
                        cfg.name
                    );
                }
                state = moved.state;
            }
            assert!(
                crossings >= 1,
                "configuration {}: never went through the door",
                cfg.name
            );
            // Success judged by Euclidean distance, not by the field.
            let miss = (state.position - goal).length();
            assert!(
                miss <= success_distance + 1e-3,
                "configuration {}: stops {miss} m from the goal",
                cfg.name
            );
            // Lower bound: the walk is a path the disc can take from S to the final point F, and
            // F sees G (within 0.2 m of G, ≥ 0.25 m from any wall), so walked + |F − G| ≥ L.
            assert!(
                walked >= shortest - success_distance - 1e-3,
                "configuration {}: walked {walked} < {shortest} − {success_distance}",
                cfg.name
            );
            // Upper bound, from the action space: with headings 30° apart any straight segment
            // can be walked as steps along the two headings either side of it (the nearer a ≤ 15°
            // from it), for (sin a + sin(30° − a)) / sin 30° ≤ 1 / cos 15° = 1.0353 of its
            // length (the worst case a = 15°); the arcs too, kept a hair further out; rounding
            // the step counts to whole steps costs about one step more. This is what an optimal
            // plan meets. The planner is weighted A* (HEURISTIC_WEIGHT), which formally promises
            // only a cost within 1.1 of the optimal plan's, so this bound is tighter than its
            // worst case; but on this walk (a 6.14–6.18 m path; a model of the search walks 25
            // steps, 6.25 m, against a bound of 6.61–6.65 m) a plan past it spends more than a
            // step beyond what the action space forces, which is worth knowing about.
            let detour = 1.0 / (cfg.turn_deg * 0.5).to_radians().cos();
            let upper = detour * shortest + cfg.forward_step;
            assert!(
                walked <= upper,
                "configuration {}: walked {walked} > {detour} × {shortest} + {} = {upper}",
                cfg.name,
                cfg.forward_step
            );
        }
    }
}
