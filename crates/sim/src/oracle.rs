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
    use crate::geom::Vec2;
    use crate::geometry::SceneGeometry;
    use crate::motion::Collider;
    use crate::nav::NavGrid;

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
}
