//! Agent motion: Habitat's discrete actions on a disc-shaped body, with collisions against walls and
//! furniture computed by parry (shape casting a ball against the prisms' footprints).

use parry2d::math::Pose;
use parry2d::query::{self, ShapeCastOptions};
use parry2d::shape::{Ball, Cuboid};

use crate::geom::{Rect, Vec2, heading_forward, wrap_angle};
use crate::geometry::SceneGeometry;
use crate::nav::STEP_HEIGHT;

/// Habitat's discrete action space, in Habitat's order: the ids are the values (0 STOP,
/// 1 MOVE_FORWARD, 2 TURN_LEFT, 3 TURN_RIGHT). This is the one definition zson uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[repr(u8)]
pub enum Action {
    /// End the episode, declaring the goal reached.
    Stop = 0,
    /// Move forward by the configured step (0.25 m).
    MoveForward = 1,
    /// Turn left by the configured angle (30°).
    TurnLeft = 2,
    /// Turn right by the configured angle (30°).
    TurnRight = 3,
}

impl Action {
    /// All actions in id order.
    pub const ALL: [Action; 4] = [
        Action::Stop,
        Action::MoveForward,
        Action::TurnLeft,
        Action::TurnRight,
    ];
    /// Number of actions.
    pub const COUNT: usize = 4;

    /// The action's id.
    pub fn id(self) -> u8 {
        self as u8
    }

    /// The action with this id.
    pub fn from_id(id: u8) -> Option<Action> {
        Action::ALL.get(id as usize).copied()
    }

    /// Habitat's upper-case name.
    pub fn name(self) -> &'static str {
        match self {
            Action::Stop => "STOP",
            Action::MoveForward => "MOVE_FORWARD",
            Action::TurnLeft => "TURN_LEFT",
            Action::TurnRight => "TURN_RIGHT",
        }
    }
}

impl std::fmt::Display for Action {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Where the agent is: a floor point and a heading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AgentState {
    /// Position on the floor `[x, z]`.
    pub position: Vec2,
    /// Heading about +y, radians (0 looks along −z).
    pub heading: f32,
}

/// The result of moving.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MoveResult {
    /// The new state.
    pub state: AgentState,
    /// True when an obstacle cut the motion short.
    pub collided: bool,
}

/// Collision geometry for one body: the footprints of obstacles lower than the agent.
#[derive(Debug, Clone)]
pub struct Collider {
    radius: f32,
    boxes: Vec<(Cuboid, Pose, Rect)>,
}

/// Clearance kept from obstacles after a collision, metres.
const SKIN: f32 = 1e-3;

impl Collider {
    /// The obstacles of `geo` for a body of `radius` and `height`.
    pub fn new(geo: &SceneGeometry, radius: f32, height: f32) -> Self {
        let boxes = geo
            .prisms
            .iter()
            .zip(&geo.prism_aabbs)
            .filter(|(p, _)| p.part.y0 < height && p.part.y1 > STEP_HEIGHT)
            .map(|(p, aabb)| {
                let fp = &p.part.footprint;
                // parry's rotation is counter-clockwise in (x, z); our yaw turns +x towards −z.
                let pose = Pose::new(fp.center, -fp.yaw);
                (Cuboid::new(fp.half), pose, *aabb)
            })
            .collect();
        Self { radius, boxes }
    }

    /// Applies an action. Turning never collides; moving stops at the first contact (or slides
    /// along it once when `allow_sliding`).
    pub fn apply(
        &self,
        state: AgentState,
        action: Action,
        step: f32,
        turn_rad: f32,
        allow_sliding: bool,
    ) -> MoveResult {
        match action {
            Action::Stop => MoveResult {
                state,
                collided: false,
            },
            Action::TurnLeft => MoveResult {
                state: AgentState {
                    heading: wrap_angle(state.heading + turn_rad),
                    ..state
                },
                collided: false,
            },
            Action::TurnRight => MoveResult {
                state: AgentState {
                    heading: wrap_angle(state.heading - turn_rad),
                    ..state
                },
                collided: false,
            },
            Action::MoveForward => {
                let motion = heading_forward(state.heading) * step;
                let (p, hit) = self.sweep(state.position, motion);
                let mut pos = p;
                if let (Some(normal), true) = (hit, allow_sliding) {
                    let rest = state.position + motion - p;
                    let tangent = rest - normal * rest.dot(normal);
                    // normal1 points from the body into the obstacle: step back off the contact
                    // skin first, or the tangential sweep would stop at once.
                    pos = self.sweep(p - normal * SKIN, tangent).0;
                }
                MoveResult {
                    state: AgentState {
                        position: pos,
                        ..state
                    },
                    collided: hit.is_some(),
                }
            }
        }
    }

    /// Moves the ball from `from` by `motion`, stopping at the first obstacle. Returns the end point
    /// and the contact normal when something was hit.
    pub fn sweep(&self, from: Vec2, motion: Vec2) -> (Vec2, Option<Vec2>) {
        let len = motion.length();
        if len <= 0.0 {
            return (from, None);
        }
        let ball = Ball::new(self.radius);
        let swept = Rect::new(from, from + motion).inflate(self.radius + SKIN);
        let ball_pose = Pose::from_translation(from);
        let mut best: Option<(f32, Vec2)> = None;
        for (cuboid, pose, aabb) in &self.boxes {
            if !aabb.overlaps(&swept) {
                continue;
            }
            let opts = ShapeCastOptions {
                max_time_of_impact: 1.0,
                target_distance: SKIN,
                stop_at_penetration: false,
                compute_impact_geometry_on_penetration: true,
            };
            if let Ok(Some(hit)) =
                query::cast_shapes(&ball_pose, motion, &ball, pose, Vec2::ZERO, cuboid, opts)
                && best.is_none_or(|(t, _)| hit.time_of_impact < t)
            {
                best = Some((hit.time_of_impact, hit.normal1));
            }
        }
        match best {
            Some((t, n)) => (from + motion * t, Some(n)),
            None => (from + motion, None),
        }
    }

    /// True when the body at `p` overlaps no obstacle.
    pub fn is_clear(&self, p: Vec2) -> bool {
        let ball = Ball::new(self.radius);
        let ball_pose = Pose::from_translation(p);
        self.boxes.iter().all(|(cuboid, pose, aabb)| {
            !aabb.inflate(self.radius).contains(p)
                || !query::intersection_test(&ball_pose, &ball, pose, cuboid)
                    .is_ok_and(|i| i.intersecting)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::tests::two_rooms;

    fn setup() -> Collider {
        let g = SceneGeometry::new(two_rooms()).unwrap();
        Collider::new(&g, 0.1, 1.5)
    }

    #[test]
    fn action_ids_are_habitats() {
        assert_eq!(Action::Stop.id(), 0);
        assert_eq!(Action::MoveForward.id(), 1);
        assert_eq!(Action::TurnLeft.id(), 2);
        assert_eq!(Action::TurnRight.id(), 3);
        for a in Action::ALL {
            assert_eq!(Action::from_id(a.id()), Some(a));
        }
        assert_eq!(Action::from_id(4), None);
    }

    #[test]
    fn free_move_is_a_quarter_metre_and_turns_are_thirty_degrees() {
        let c = setup();
        let s = AgentState {
            position: Vec2::new(2.0, 1.5),
            heading: 0.0,
        };
        let r = c.apply(s, Action::MoveForward, 0.25, 30f32.to_radians(), false);
        assert!(!r.collided);
        assert!((r.state.position - Vec2::new(2.0, 1.25)).length() < 1e-5);
        let t = c.apply(s, Action::TurnLeft, 0.25, 30f32.to_radians(), false);
        assert!((t.state.heading - 30f32.to_radians()).abs() < 1e-6);
        let t = c.apply(s, Action::TurnRight, 0.25, 30f32.to_radians(), false);
        assert!((t.state.heading + 30f32.to_radians()).abs() < 1e-6);
    }

    #[test]
    fn walls_stop_motion_without_sliding() {
        let c = setup();
        // Facing the wall at z = 0 (its face at z = 0.05), 0.2 m away: contact after 0.05 m.
        let s = AgentState {
            position: Vec2::new(2.0, 0.25),
            heading: 0.0,
        };
        let r = c.apply(s, Action::MoveForward, 0.25, 0.5, false);
        assert!(r.collided);
        assert!(
            (r.state.position.y - 0.15).abs() < 2e-3,
            "{:?}",
            r.state.position
        );
        assert!(c.is_clear(r.state.position));
        // At 30° to the wall, no sliding: stays on the straight line.
        let s = AgentState {
            position: Vec2::new(2.0, 0.25),
            heading: 60f32.to_radians(),
        };
        let r = c.apply(s, Action::MoveForward, 0.25, 0.5, false);
        let d = r.state.position - s.position;
        let dir = heading_forward(s.heading);
        assert!(r.collided && (d.perp_dot(dir)).abs() < 1e-4);
        // With sliding: ends further along x (it slides along the wall).
        let slid = c.apply(s, Action::MoveForward, 0.25, 0.5, true);
        assert!(slid.collided && slid.state.position.x < r.state.position.x - 0.01);
        assert!(c.is_clear(slid.state.position));
    }

    #[test]
    fn the_doorway_lets_the_agent_through() {
        let c = setup();
        let mut s = AgentState {
            position: Vec2::new(3.5, 1.5),
            heading: -std::f32::consts::FRAC_PI_2,
        };
        for _ in 0..4 {
            let r = c.apply(s, Action::MoveForward, 0.25, 0.5, false);
            assert!(!r.collided, "{:?}", r.state);
            s = r.state;
        }
        assert!(s.position.x > 4.4);
    }
}
