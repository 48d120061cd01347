//! `frontier`: a CoW-style zero-shot baseline (Gadre et al. 2022, "CLIP on Wheels").
//!
//! It sees only what a real robot would: depth, its own odometry (the pose it reports), whether
//! a move collided, and what the goal encoder makes of its view. It first spins 360°; it builds
//! an occupancy map by projecting depth; it explores by going to the nearest cluster of
//! frontier cells (free cells next to unknown ones); it localises the goal by the goal encoder's
//! similarity between the goal and patches of the view, and when a patch passes the threshold
//! projects the patch's centre with its depth onto the map; then it goes there and calls STOP
//! within `stop_distance`. With no frontier left and no goal seen it stops.

use std::collections::VecDeque;

use zson_sim::geom::{Vec2, heading_forward, heading_of, quaternion_heading};
use zson_sim::motion::Action;
use zson_sim::render::{Frame, Outputs};
use zson_sim::task::{Env, Episode, Goal, Observation};

use crate::concept::{ConceptEncoder, ConceptParams};
use crate::encoder::{GoalEncoder, View, patch_similarities};
use crate::policy::{Decision, Policy};

/// The frontier agent's parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct FrontierParams {
    /// Map cell size, metres.
    pub cell: f32,
    /// Map side, metres (centred on the start).
    pub map_size: f32,
    /// Depth beyond this is not mapped, metres.
    pub max_range: f32,
    /// Points this high above the floor or higher (up to the agent's height) are obstacles, metres.
    pub obstacle_min_height: f32,
    /// Obstacles are grown by the agent's radius plus this margin, metres.
    pub margin: f32,
    /// Frontier clusters smaller than this many cells are ignored.
    pub min_cluster: usize,
    /// The view is split into `patches × patches` for goal localisation.
    pub patches: usize,
    /// A patch whose similarity to the goal reaches this localises the goal.
    pub threshold: f32,
    /// STOP once this close to the localised goal, metres.
    pub stop_distance: f32,
    /// A waypoint this far along the planned path is steered to, metres.
    pub lookahead: f32,
}

impl Default for FrontierParams {
    fn default() -> Self {
        Self {
            cell: 0.1,
            map_size: 40.0,
            max_range: 4.0,
            obstacle_min_height: 0.1,
            margin: 0.05,
            min_cluster: 4,
            patches: 3,
            // The concept encoder's matched level is about 0.30 and unmatched 0.15 (±0.03).
            threshold: 0.25,
            stop_distance: 0.8,
            lookahead: 0.5,
        }
    }
}

const UNKNOWN: u8 = 0;
const FREE: u8 = 1;
const OCCUPIED: u8 = 2;

/// The CoW-style frontier explorer.
pub struct FrontierPolicy {
    params: FrontierParams,
    encoder: Box<dyn GoalEncoder>,
    goal: Option<Vec<f32>>,
    target: Option<Vec2>,
    spin_left: u32,
    map: Vec<u8>,
    n: usize,
    origin: Vec2,
    last: Option<(Vec2, Action)>,
}

impl std::fmt::Debug for FrontierPolicy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FrontierPolicy")
            .field("params", &self.params)
            .field("target", &self.target)
            .finish()
    }
}

impl Default for FrontierPolicy {
    fn default() -> Self {
        Self::new(
            FrontierParams::default(),
            Box::new(ConceptEncoder::new(ConceptParams::default())),
        )
    }
}

impl FrontierPolicy {
    /// An agent with `params`, localising goals with `encoder`.
    pub fn new(params: FrontierParams, encoder: Box<dyn GoalEncoder>) -> Self {
        let n = (params.map_size / params.cell).ceil() as usize;
        Self {
            params,
            encoder,
            goal: None,
            target: None,
            spin_left: 0,
            map: vec![UNKNOWN; n * n],
            n,
            origin: Vec2::ZERO,
            last: None,
        }
    }

    /// The localised goal, once seen.
    pub fn target(&self) -> Option<Vec2> {
        self.target
    }

    fn cell_of(&self, p: Vec2) -> Option<usize> {
        let q = (p - self.origin) / self.params.cell;
        if q.x < 0.0 || q.y < 0.0 {
            return None;
        }
        let (x, z) = (q.x as usize, q.y as usize);
        (x < self.n && z < self.n).then_some(z * self.n + x)
    }

    fn centre(&self, i: usize) -> Vec2 {
        let (x, z) = (i % self.n, i / self.n);
        self.origin + Vec2::new(x as f32 + 0.5, z as f32 + 0.5) * self.params.cell
    }

    fn mark(&mut self, p: Vec2, v: u8) {
        if let Some(i) = self.cell_of(p) {
            // Obstacles stay: a later free ray grazing a wall must not erase it.
            if v == OCCUPIED || self.map[i] != OCCUPIED {
                self.map[i] = v;
            }
        }
    }

    /// Projects the depth image into the map from pose (`pos`, `heading`).
    fn integrate(&mut self, frame: &Frame, pos: Vec2, heading: f32, env: &Env) {
        let cfg = env.config();
        let cam = &cfg.camera;
        let (w, h) = (frame.width, frame.height);
        if frame.depth.len() != w * h || w == 0 {
            return;
        }
        let f = cam.focal();
        let (cx, cy) = cam.principal();
        let fwd = heading_forward(heading);
        let right = Vec2::new(-fwd.y, fwd.x);
        let step = (w / 160).max(1);
        for u in (0..w).step_by(step) {
            let lateral = (u as f32 + 0.5 - cx) / f;
            // Nearest obstacle along this column, as a forward distance.
            let mut hit = f32::INFINITY;
            for v in 0..h {
                let z = frame.depth[v * w + u];
                if !z.is_finite() || z > self.params.max_range {
                    continue;
                }
                let up = (cy - (v as f32 + 0.5)) / f * z;
                let height = cam.mount_height + up;
                if height >= self.params.obstacle_min_height && height <= cfg.height {
                    hit = hit.min(z);
                }
            }
            let reach = hit.min(self.params.max_range);
            // Free along the ray up to the obstacle, then the obstacle.
            let mut s = 0.0;
            while s < reach - self.params.cell * 0.5 {
                self.mark(pos + (fwd + right * lateral) * s, FREE);
                s += self.params.cell * 0.5;
            }
            if hit.is_finite() {
                self.mark(pos + (fwd + right * lateral) * hit, OCCUPIED);
            }
        }
    }

    /// Cells the agent's body may occupy: free, and clear of obstacles by its radius.
    fn traversable(&self, env: &Env) -> Vec<bool> {
        let r = ((env.config().radius + self.params.margin) / self.params.cell).ceil() as isize;
        let n = self.n as isize;
        let mut ok: Vec<bool> = self.map.iter().map(|&c| c == FREE).collect();
        for (i, &c) in self.map.iter().enumerate() {
            if c != OCCUPIED {
                continue;
            }
            let (x, z) = ((i % self.n) as isize, (i / self.n) as isize);
            for dz in -r..=r {
                for dx in -r..=r {
                    let (a, b) = (x + dx, z + dz);
                    if a >= 0 && b >= 0 && a < n && b < n && dx * dx + dz * dz <= r * r {
                        ok[(b * n + a) as usize] = false;
                    }
                }
            }
        }
        ok
    }

    /// Breadth-first search from `start` over traversable cells: parents and distances.
    fn search(&self, start: usize, ok: &[bool]) -> (Vec<u32>, Vec<u32>) {
        let mut parent = vec![u32::MAX; ok.len()];
        let mut dist = vec![u32::MAX; ok.len()];
        let mut queue = VecDeque::new();
        dist[start] = 0;
        parent[start] = start as u32;
        queue.push_back(start);
        let n = self.n as isize;
        while let Some(c) = queue.pop_front() {
            let (x, z) = ((c % self.n) as isize, (c / self.n) as isize);
            for (dx, dz) in [(1, 0), (-1, 0), (0, 1), (0, -1)] {
                let (a, b) = (x + dx, z + dz);
                if a < 0 || b < 0 || a >= n || b >= n {
                    continue;
                }
                let j = (b * n + a) as usize;
                if ok[j] && dist[j] == u32::MAX {
                    dist[j] = dist[c] + 1;
                    parent[j] = c as u32;
                    queue.push_back(j);
                }
            }
        }
        (parent, dist)
    }

    /// The nearest reachable cell of the nearest large enough frontier cluster.
    fn frontier(&self, ok: &[bool], dist: &[u32]) -> Option<usize> {
        let n = self.n as isize;
        let is_frontier = |i: usize| {
            if !ok[i] {
                return false;
            }
            let (x, z) = ((i % self.n) as isize, (i / self.n) as isize);
            [(1, 0), (-1, 0), (0, 1), (0, -1)].iter().any(|&(dx, dz)| {
                let (a, b) = (x + dx, z + dz);
                a >= 0 && b >= 0 && a < n && b < n && self.map[(b * n + a) as usize] == UNKNOWN
            })
        };
        let mut seen = vec![false; ok.len()];
        let mut best: Option<(u32, usize)> = None;
        for i in 0..ok.len() {
            if seen[i] || dist[i] == u32::MAX || !is_frontier(i) {
                continue;
            }
            // Flood the cluster (8-connected frontier cells).
            let mut cluster = vec![i];
            seen[i] = true;
            let mut k = 0;
            while k < cluster.len() {
                let c = cluster[k];
                k += 1;
                let (x, z) = ((c % self.n) as isize, (c / self.n) as isize);
                for dz in -1..=1 {
                    for dx in -1..=1 {
                        let (a, b) = (x + dx, z + dz);
                        if a < 0 || b < 0 || a >= n || b >= n {
                            continue;
                        }
                        let j = (b * n + a) as usize;
                        if !seen[j] && dist[j] != u32::MAX && is_frontier(j) {
                            seen[j] = true;
                            cluster.push(j);
                        }
                    }
                }
            }
            if cluster.len() < self.params.min_cluster {
                continue;
            }
            if let Some(&c) = cluster.iter().min_by_key(|&&c| (dist[c], c))
                && best.is_none_or(|(d, _)| dist[c] < d)
            {
                best = Some((dist[c], c));
            }
        }
        best.map(|(_, c)| c)
    }

    /// Localises the goal in this view: the best patch above the threshold, projected.
    fn localise(&self, frame: &Frame, pos: Vec2, heading: f32, env: &Env) -> Option<Vec2> {
        let goal = self.goal.as_ref()?;
        let (w, h) = (frame.width, frame.height);
        let k = self.params.patches.max(1);
        let (pw, ph) = (w / k, h / k);
        if pw == 0 || ph == 0 || frame.depth.len() != w * h {
            return None;
        }
        let view = View {
            frame,
            geometry: env.geometry(),
        };
        let sims = patch_similarities(self.encoder.as_ref(), view, goal, k).ok()?;
        let mut best: Option<(f32, usize, usize)> = None;
        for (i, &s) in sims.iter().enumerate() {
            let (px, py) = (i % k, i / k);
            if s >= self.params.threshold && best.is_none_or(|(b, _, _)| s > b) {
                best = Some((s, px * pw + pw / 2, py * ph + ph / 2));
            }
        }
        let (_, u, v) = best?;
        let z = frame.depth[v * w + u];
        if !z.is_finite() {
            return None;
        }
        let cam = &env.config().camera;
        let lateral = (u as f32 + 0.5 - cam.principal().0) / cam.focal();
        let fwd = heading_forward(heading);
        let right = Vec2::new(-fwd.y, fwd.x);
        Some(pos + (fwd + right * lateral) * z)
    }

    /// One step towards `goal_cell` along the searched path, or None when unreachable.
    fn steer(&self, parent: &[u32], goal_cell: usize, pos: Vec2, heading: f32) -> Option<Action> {
        let mut path = vec![goal_cell];
        let mut c = goal_cell;
        while parent[c] as usize != c {
            if parent[c] == u32::MAX {
                return None;
            }
            c = parent[c] as usize;
            path.push(c);
        }
        path.reverse();
        let ahead = ((self.params.lookahead / self.params.cell) as usize).min(path.len() - 1);
        let way = self.centre(path[ahead.max(1).min(path.len() - 1)]);
        Some(turn_or_go(pos, heading, way))
    }
}

/// Turn towards `to` when it is more than 15° off, else go forward.
fn turn_or_go(pos: Vec2, heading: f32, to: Vec2) -> Action {
    let want = heading_of(to - pos);
    let mut d = want - heading;
    while d > std::f32::consts::PI {
        d -= std::f32::consts::TAU;
    }
    while d < -std::f32::consts::PI {
        d += std::f32::consts::TAU;
    }
    if d > 15f32.to_radians() {
        Action::TurnLeft
    } else if d < -15f32.to_radians() {
        Action::TurnRight
    } else {
        Action::MoveForward
    }
}

impl Policy for FrontierPolicy {
    fn name(&self) -> &str {
        "frontier"
    }

    fn outputs(&self) -> Outputs {
        Outputs {
            rgb: false,
            depth: true,
            semantic: true,
        }
    }

    fn reset(&mut self, episode: &Episode, _seed: u64) {
        let start = Vec2::from(episode.start_position);
        self.origin = start - Vec2::splat(self.params.map_size * 0.5);
        self.map.iter_mut().for_each(|c| *c = UNKNOWN);
        self.target = None;
        self.last = None;
        // 360° in 30° turns.
        self.spin_left = 12;
        self.goal = match &episode.goal {
            Goal::Object(g) => self.encoder.embed_text(&g.text).ok(),
            // Image goals would need the goal view; the baseline is for object goals.
            Goal::Image { .. } => None,
        };
    }

    fn act(&mut self, obs: &Observation, env: &Env) -> Decision {
        let pos = Vec2::new(obs.position[0], obs.position[2]);
        let heading = quaternion_heading(obs.rotation);
        // A forward move that did not move the agent hit something: mark it.
        if let Some((prev, Action::MoveForward)) = self.last
            && (pos - prev).length() < 0.01
        {
            let ahead = pos + heading_forward(heading) * (env.config().radius + 0.1);
            self.mark(ahead, OCCUPIED);
        }
        self.integrate(&obs.frame, pos, heading, env);
        if self.target.is_none() {
            self.target = self.localise(&obs.frame, pos, heading, env);
        }
        let action = self.choose(pos, heading, env);
        self.last = Some((pos, action));
        Decision {
            action,
            probs: None,
            value: None,
        }
    }
}

impl FrontierPolicy {
    fn choose(&mut self, pos: Vec2, heading: f32, env: &Env) -> Action {
        if let Some(t) = self.target
            && (t - pos).length() <= self.params.stop_distance
        {
            return Action::Stop;
        }
        if self.spin_left > 0 {
            self.spin_left -= 1;
            return Action::TurnLeft;
        }
        let Some(start) = self.cell_of(pos) else {
            return Action::Stop;
        };
        let mut ok = self.traversable(env);
        // The agent stands where it stands, whatever the map says about its cell.
        ok[start] = true;
        let (parent, dist) = self.search(start, &ok);
        if let Some(t) = self.target {
            // The reachable cell nearest the goal.
            let best = (0..ok.len())
                .filter(|&i| dist[i] != u32::MAX)
                .min_by(|&a, &b| {
                    let (da, db) = ((self.centre(a) - t).length(), (self.centre(b) - t).length());
                    da.total_cmp(&db).then(a.cmp(&b))
                });
            if let Some(c) = best {
                if (self.centre(c) - t).length() <= self.params.stop_distance && c == start {
                    return Action::Stop;
                }
                if c != start
                    && let Some(a) = self.steer(&parent, c, pos, heading)
                {
                    return a;
                }
            }
            // The goal cannot be reached from here: keep exploring.
            self.target = None;
        }
        match self.frontier(&ok, &dist) {
            Some(c) if c != start => self.steer(&parent, c, pos, heading).unwrap_or(Action::Stop),
            _ => Action::Stop,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;
    use zson_sim::config::AgentConfig;
    use zson_sim::generator::{SceneGenerator, Split};
    use zson_sim::geometry::SceneGeometry;

    fn env() -> Env {
        let geo = Arc::new(
            SceneGeometry::new(SceneGenerator::new().split_scene(Split::Val, 0).unwrap()).unwrap(),
        );
        Env::new(geo, AgentConfig::B, None)
    }

    #[test]
    fn depth_of_a_wall_ahead_maps_free_floor_then_the_wall() {
        let env = env();
        let cam = env.config().camera;
        let mut p = FrontierPolicy::default();
        let start = Vec2::new(3.0, 4.0);
        p.origin = start - Vec2::splat(p.params.map_size * 0.5);
        // A flat wall 2 m ahead fills the view: depth along the optical axis is 2 everywhere.
        let frame = Frame {
            width: cam.width,
            height: cam.height,
            depth: vec![2.0; cam.width * cam.height],
            ..Default::default()
        };
        p.integrate(&frame, start, 0.0, &env);
        let at = |d: f32| p.map[p.cell_of(start + heading_forward(0.0) * d).unwrap()];
        assert_eq!(at(2.0), OCCUPIED);
        assert_eq!(at(1.0), FREE);
        assert_eq!(at(0.3), FREE);
        assert_eq!(
            p.map[p.cell_of(start - heading_forward(0.0)).unwrap()],
            UNKNOWN
        );
    }

    #[test]
    fn steering_turns_towards_the_waypoint_then_goes() {
        let pos = Vec2::new(0.0, 0.0);
        // Heading 0 looks along -z.
        assert_eq!(
            turn_or_go(pos, 0.0, Vec2::new(0.0, -2.0)),
            Action::MoveForward
        );
        assert_eq!(turn_or_go(pos, 0.0, Vec2::new(-2.0, 0.0)), Action::TurnLeft);
        assert_eq!(turn_or_go(pos, 0.0, Vec2::new(2.0, 0.0)), Action::TurnRight);
    }
}
