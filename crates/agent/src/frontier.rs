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
use zson_sim::task::{Env, Observation};

use crate::concept::{ConceptEncoder, ConceptParams};
use crate::encoder::{EncoderError, GoalEncoder, View, similarity};
use crate::policy::{Body, Decision, GoalSpec, Policy, PolicyError};
use crate::vocab::{Meaning, lookup, words};
use zson_sim::category::Category;
use zson_sim::room::RoomType;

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
    /// And its similarity to the goal must exceed its similarity to every other label by this
    /// much: the names of the object categories and room types the goal text does not name
    /// (CLIP's zero-shot classification over a label set). Negative infinity: off.
    pub label_margin: f32,
    /// STOP once this close to the localised goal, metres.
    pub stop_distance: f32,
    /// A waypoint this far along the planned path is steered to, metres.
    pub lookahead: f32,
}

impl FrontierParams {
    /// The defaults for the goal encoder named `encoder`. `concept`'s levels are constants, so an
    /// absolute threshold localises with it; a learned encoder's cosines differ by category (zclip's
    /// matched level runs from 0.34 for toilets to 0.51 for gym equipment), so the goal must also
    /// beat the other labels. zclip's values were chosen on train houses (docs/ARCHITECTURE.md,
    /// "Agents").
    pub fn for_encoder(encoder: &str) -> Self {
        let d = Self::default();
        if encoder == "concept" {
            d
        } else {
            Self {
                threshold: ZCLIP_THRESHOLD,
                label_margin: ZCLIP_LABEL_MARGIN,
                ..d
            }
        }
    }
}

/// [`FrontierParams::for_encoder`]'s absolute threshold for learned encoders.
pub const ZCLIP_THRESHOLD: f32 = 0.35;
/// [`FrontierParams::for_encoder`]'s label margin for learned encoders.
pub const ZCLIP_LABEL_MARGIN: f32 = 0.04;

/// The labels a text goal is told apart from: the names of every object category and room type
/// that none of its words names.
pub fn other_labels(goal: &str) -> Vec<String> {
    let named: Vec<Meaning> = words(goal).iter().filter_map(|w| lookup(w)).collect();
    Category::ALL
        .iter()
        .map(|&c| Meaning::Object(c))
        .chain(RoomType::ALL.iter().map(|&r| Meaning::Room(r)))
        .filter(|m| !named.contains(m))
        .map(|m| m.name().replace('_', " "))
        .collect()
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
            label_margin: f32::NEG_INFINITY,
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
    /// The embeddings of [`other_labels`] of the goal (only with a finite label margin).
    others: Vec<Vec<f32>>,
    target: Option<Vec2>,
    spin_left: u32,
    map: Vec<u8>,
    n: usize,
    origin: Vec2,
    /// Where the episode started (set by the first observation).
    start: Option<Vec2>,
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
            others: Vec::new(),
            target: None,
            spin_left: 0,
            map: vec![UNKNOWN; n * n],
            n,
            origin: Vec2::ZERO,
            start: None,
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
    fn integrate(&mut self, frame: &Frame, pos: Vec2, heading: f32, body: &Body) {
        let cfg = body.config;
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
    fn traversable(&self, body: &Body) -> Vec<bool> {
        let r = ((body.config.radius + self.params.margin) / self.params.cell).ceil() as isize;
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
    fn localise(
        &self,
        frame: &Frame,
        pos: Vec2,
        heading: f32,
        body: &Body,
    ) -> Result<Option<Vec2>, EncoderError> {
        let Some(goal) = self.goal.as_ref() else {
            return Ok(None);
        };
        let (w, h) = (frame.width, frame.height);
        let k = self.params.patches.max(1);
        let (pw, ph) = (w / k, h / k);
        if pw == 0 || ph == 0 || frame.depth.len() != w * h {
            return Ok(None);
        }
        let view = View {
            frame,
            labels: body.labels,
        };
        let patches = self.encoder.embed_patches(view, k)?;
        let mut best: Option<(f32, usize, usize)> = None;
        for (i, p) in patches.iter().enumerate() {
            let (px, py) = (i % k, i / k);
            let s = similarity(p, goal);
            let beats_others = self.others.is_empty()
                || self
                    .others
                    .iter()
                    .all(|o| s - similarity(p, o) >= self.params.label_margin);
            if s >= self.params.threshold && beats_others && best.is_none_or(|(b, _, _)| s > b) {
                best = Some((s, px * pw + pw / 2, py * ph + ph / 2));
            }
        }
        let Some((_, u, v)) = best else {
            return Ok(None);
        };
        let z = frame.depth[v * w + u];
        if !z.is_finite() {
            return Ok(None);
        }
        let cam = &body.config.camera;
        let lateral = (u as f32 + 0.5 - cam.principal().0) / cam.focal();
        let fwd = heading_forward(heading);
        let right = Vec2::new(-fwd.y, fwd.x);
        Ok(Some(pos + (fwd + right * lateral) * z))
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
        // Depth for the map; whatever the goal encoder reads for goal localisation.
        let depth = Outputs {
            depth: true,
            ..Outputs::NONE
        };
        depth.union(self.encoder.outputs())
    }

    fn reset(
        &mut self,
        goal: GoalSpec<'_>,
        _body: &Body<'_>,
        _seed: u64,
    ) -> Result<(), PolicyError> {
        self.start = None;
        self.map.iter_mut().for_each(|c| *c = UNKNOWN);
        self.target = None;
        self.last = None;
        // 360° in 30° turns.
        self.spin_left = 12;
        self.goal = match goal {
            GoalSpec::Text(text) => Some(self.encoder.embed_text(text)?),
            // The baseline localises object goals; an image goal leaves it exploring.
            GoalSpec::Image(_) => None,
        };
        self.others.clear();
        if let GoalSpec::Text(text) = goal
            && self.params.label_margin.is_finite()
        {
            for label in other_labels(text) {
                self.others.push(self.encoder.embed_text(&label)?);
            }
        }
        Ok(())
    }

    fn act(
        &mut self,
        obs: &Observation,
        body: &Body<'_>,
        _sim: Option<&Env>,
    ) -> Result<Decision, PolicyError> {
        if self.start.is_none() {
            // The map is centred on where the agent starts (its odometry's origin).
            let start = Vec2::new(obs.position[0], obs.position[2]);
            self.origin = start - Vec2::splat(self.params.map_size * 0.5);
            self.start = Some(start);
        }
        let pos = Vec2::new(obs.position[0], obs.position[2]);
        let heading = quaternion_heading(obs.rotation);
        // A forward move that did not move the agent hit something: mark it.
        if let Some((prev, Action::MoveForward)) = self.last
            && (pos - prev).length() < 0.01
        {
            let ahead = pos + heading_forward(heading) * (body.config.radius + 0.1);
            self.mark(ahead, OCCUPIED);
        }
        self.integrate(&obs.frame, pos, heading, body);
        if self.target.is_none() {
            self.target = self.localise(&obs.frame, pos, heading, body)?;
        }
        let action = self.choose(pos, heading, body);
        self.last = Some((pos, action));
        Ok(Decision {
            action,
            probs: None,
            value: None,
        })
    }
}

impl FrontierPolicy {
    fn choose(&mut self, pos: Vec2, heading: f32, body: &Body) -> Action {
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
        let mut ok = self.traversable(body);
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
    use crate::encoder::EncoderError;
    use std::f32::consts::FRAC_PI_2;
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
    fn a_goal_is_told_apart_from_every_label_it_does_not_name() {
        let all = Category::ALL.len() + RoomType::ALL.len();
        let sink = other_labels("kitchen sink");
        assert_eq!(sink.len(), all - 2);
        assert!(!sink.contains(&"sink".into()) && !sink.contains(&"kitchen".into()));
        assert!(sink.contains(&"bed".into()) && sink.contains(&"bathroom".into()));
        // Synonyms name their category; multi-word names keep their spaces.
        let couch = other_labels("a couch");
        assert!(!couch.contains(&"sofa".into()) && couch.contains(&"tv monitor".into()));
        assert_eq!(other_labels("a sink and a stove").len(), all - 2);
        assert_eq!(other_labels("something else").len(), all);
        let d = FrontierParams::for_encoder("concept");
        assert_eq!(d.label_margin, f32::NEG_INFINITY);
        assert_eq!(
            FrontierParams::for_encoder("zclip").label_margin,
            ZCLIP_LABEL_MARGIN
        );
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
        p.integrate(&frame, start, 0.0, &Body::of(&env));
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

    // A goal encoder that sees only semantic id 7: a view whose fraction c of pixels are 7
    // embeds as [c, 1 - c] normalised, and every text as [1, 0], so a patch's similarity to the
    // goal is c / sqrt(c² + (1 - c)²): 1 for a patch all 7, 0 for one with none.
    struct SevenEncoder;

    impl GoalEncoder for SevenEncoder {
        fn name(&self) -> String {
            "seven".into()
        }

        fn dim(&self) -> usize {
            2
        }

        fn outputs(&self) -> Outputs {
            Outputs::SEMANTIC
        }

        fn fingerprint(&self) -> String {
            "test".into()
        }

        fn embed_view(&self, view: View<'_>) -> Result<Vec<f32>, EncoderError> {
            let s = &view.frame.semantic;
            let c = if s.is_empty() {
                0.0
            } else {
                s.iter().filter(|&&id| id == 7).count() as f32 / s.len() as f32
            };
            let norm = (c * c + (1.0 - c) * (1.0 - c)).sqrt();
            Ok(vec![c / norm, (1.0 - c) / norm])
        }

        fn embed_text(&self, _text: &str) -> Result<Vec<f32>, EncoderError> {
            Ok(vec![1.0, 0.0])
        }
    }

    // Side of the hand-made maps: 6 m of 0.5 m cells (both exact in binary).
    const N: usize = 12;

    fn at(x: usize, z: usize) -> usize {
        z * N + x
    }

    // A 12×12 map with its origin at (0, 0), every cell free.
    fn open_policy(min_cluster: usize) -> FrontierPolicy {
        let mut p = FrontierPolicy::new(
            FrontierParams {
                map_size: 6.0,
                cell: 0.5,
                min_cluster,
                ..Default::default()
            },
            Box::new(SevenEncoder),
        );
        assert_eq!(p.n, N);
        assert_eq!(p.origin, Vec2::ZERO);
        p.map.iter_mut().for_each(|c| *c = FREE);
        p
    }

    // A `w`×`h` frame, id 0 at depth 5 everywhere but in the listed patches (px, py, rows,
    // depth) of the 3×3 grid: their top `rows` rows are id 7, and the whole patch is at `depth`.
    fn frame_with(w: usize, h: usize, patches: &[(usize, usize, usize, f32)]) -> Frame {
        let mut frame = Frame {
            width: w,
            height: h,
            depth: vec![5.0; w * h],
            semantic: vec![0; w * h],
            ..Default::default()
        };
        let (pw, ph) = (w / 3, h / 3);
        for &(px, py, rows, depth) in patches {
            for y in py * ph..(py + 1) * ph {
                for x in px * pw..(px + 1) * pw {
                    frame.depth[y * w + x] = depth;
                    if y < py * ph + rows {
                        frame.semantic[y * w + x] = 7;
                    }
                }
            }
        }
        frame
    }

    #[test]
    fn frontier_is_the_nearest_cell_of_the_nearest_large_enough_cluster() {
        let env = env();
        let mut p = open_policy(5);
        // Unknown pockets (x, z) in an otherwise free map, start at (5, 8):
        // near: (4..=6, 5); frontier (3,5), (7,5), (4..=6, 4), (4..=6, 6): one 8-cluster of 8.
        // far: (4..=6, 1); frontier (3,1), (7,1), (4..=6, 0), (4..=6, 2): 8 cells.
        // small: (5, 10); frontier (5,9), (4,10), (6,10), (5,11): 4 cells < min_cluster 5.
        for x in 4..=6 {
            p.map[at(x, 5)] = UNKNOWN;
            p.map[at(x, 1)] = UNKNOWN;
        }
        p.map[at(5, 10)] = UNKNOWN;
        let start = at(5, 8);
        // No obstacles: traversable is exactly the free cells.
        let ok = p.traversable(&Body::of(&env));
        assert_eq!(ok.iter().filter(|&&o| o).count(), N * N - 7);
        let (_, dist) = p.search(start, &ok);
        // Straight up or down column 5: the small cluster's (5,9) is 1 step, the near one's (5,6)
        // 2; (4,6) and (6,6) are 3.
        assert_eq!(dist[at(5, 9)], 1);
        assert_eq!(dist[at(5, 6)], 2);
        assert_eq!(dist[at(4, 6)], 3);
        // The nearer small cluster is skipped: (5, 6) = 6 * 12 + 5 = 77.
        assert_eq!(p.frontier(&ok, &dist), Some(77));
        // It is skipped for its size alone: at min_cluster 4 its (5, 9) = 9 * 12 + 5 = 113 wins.
        p.params.min_cluster = 4;
        assert_eq!(p.frontier(&ok, &dist), Some(113));
        // The near cluster has exactly 8 cells (and so has the far one): kept at 8, none at 9.
        p.params.min_cluster = 8;
        assert_eq!(p.frontier(&ok, &dist), Some(77));
        p.params.min_cluster = 9;
        assert_eq!(p.frontier(&ok, &dist), None);

        // Without the near pocket, the far cluster's (5, 2) = 2 * 12 + 5 = 29, 6 steps straight
        // up column 5, is chosen ((4,2) and (6,2) are 7, (3,1) and (7,1) 9).
        p.params.min_cluster = 5;
        for x in 4..=6 {
            p.map[at(x, 5)] = FREE;
        }
        let ok = p.traversable(&Body::of(&env));
        let (_, dist) = p.search(start, &ok);
        assert_eq!(dist[at(5, 2)], 6);
        assert_eq!(p.frontier(&ok, &dist), Some(29));

        // With nothing unknown there is no frontier at all.
        p.map.iter_mut().for_each(|c| *c = FREE);
        let ok = p.traversable(&Body::of(&env));
        let (_, dist) = p.search(start, &ok);
        assert_eq!(p.frontier(&ok, &dist), None);
    }

    fn near(q: Vec2, x: f32, z: f32) -> bool {
        (q.x - x).abs() < 1e-4 && (q.y - z).abs() < 1e-4
    }

    /// An encoder whose model always fails.
    struct Broken;

    impl GoalEncoder for Broken {
        fn name(&self) -> String {
            "broken".into()
        }

        fn dim(&self) -> usize {
            2
        }

        fn outputs(&self) -> Outputs {
            Outputs::SEMANTIC
        }

        fn fingerprint(&self) -> String {
            "test".into()
        }

        fn embed_view(&self, _view: View<'_>) -> Result<Vec<f32>, EncoderError> {
            Err(EncoderError::Model("out of memory".into()))
        }

        fn embed_text(&self, _text: &str) -> Result<Vec<f32>, EncoderError> {
            Ok(vec![1.0, 0.0])
        }
    }

    #[test]
    fn an_encoder_failure_is_an_error_not_a_goal_unseen() {
        let env = env();
        let cam = env.config().camera;
        let frame = frame_with(cam.width, cam.height, &[(2, 1, 160, 2.0)]);
        let mut p = FrontierPolicy::new(FrontierParams::default(), Box::new(Broken));
        p.goal = Some(vec![1.0, 0.0]);
        let e = p
            .localise(&frame, Vec2::new(1.0, 1.0), 0.0, &Body::of(&env))
            .unwrap_err();
        assert!(e.to_string().contains("out of memory"), "{e}");
    }

    #[test]
    fn localise_projects_the_best_patch_centre_along_its_ray_at_its_depth() {
        let env = env();
        let cam = env.config().camera;
        let (w, h) = (cam.width, cam.height);
        // Camera B: 640×480, 79° hfov, so 3×3 patches of 213×160 pixels and
        // f = 320 / tan(39.5°) = 388.191, principal point (320, 240).
        assert_eq!((w, h), (640, 480));
        // Patch (2, 1) all 7 at depth 2: similarity 1. Patch (0, 0) 60% 7 (96 of 160 rows) at
        // depth 5: [0.6, 0.4] / 0.7211, similarity 0.832, above the threshold but not the best.
        let frame = frame_with(w, h, &[(0, 0, 96, 5.0), (2, 1, 160, 2.0)]);
        let mut p = FrontierPolicy::new(FrontierParams::default(), Box::new(SevenEncoder));
        p.goal = Some(vec![1.0, 0.0]);
        let pos = Vec2::new(1.0, 1.0);
        // Patch (2, 1)'s centre pixel: u = 2 * 213 + 213 / 2 = 532, v = 160 + 80 = 240, so
        // lateral = (532 + 0.5 - 320) / 388.191 = 0.547411.
        let lateral = (532.5 - cam.principal().0) / cam.focal();
        assert!((lateral - 0.547411).abs() < 1e-5, "{lateral}");
        // Heading 0: forward (0, -1), right (1, 0): pos + 2 * (lateral, -1) = (2.094822, -1).
        let q = p
            .localise(&frame, pos, 0.0, &Body::of(&env))
            .unwrap()
            .unwrap();
        assert!(near(q, 2.094822, -1.0), "{q:?}");
        // Heading π/2: forward (-1, 0), right (0, -1): pos + 2 * (-1, -lateral) = (-1, -0.094822).
        let q = p
            .localise(&frame, pos, FRAC_PI_2, &Body::of(&env))
            .unwrap()
            .unwrap();
        assert!(near(q, -1.0, -0.094822), "{q:?}");

        // The threshold is inclusive: at exactly the best similarity (1) it still localises.
        p.params.threshold = 1.0;
        let q = p
            .localise(&frame, pos, 0.0, &Body::of(&env))
            .unwrap()
            .unwrap();
        assert!(near(q, 2.094822, -1.0), "{q:?}");
        // Above the best similarity: nothing.
        p.params.threshold = 1.5;
        assert_eq!(p.localise(&frame, pos, 0.0, &Body::of(&env)).unwrap(), None);

        // With only the 60% patch: it wins at the default threshold. Its centre pixel is
        // u = 106, v = 80 at depth 5: lateral = (106.5 - 320) / 388.191 = -0.549987, so at
        // heading 0: pos + 5 * (lateral, -1) = (1 - 2.749935, -4) = (-1.749935, -4).
        let frame = frame_with(w, h, &[(0, 0, 96, 5.0)]);
        p.params.threshold = 0.25;
        let q = p
            .localise(&frame, pos, 0.0, &Body::of(&env))
            .unwrap()
            .unwrap();
        assert!(near(q, -1.749935, -4.0), "{q:?}");
        // Its similarity 0.832 is under a threshold of 0.9.
        p.params.threshold = 0.9;
        assert_eq!(p.localise(&frame, pos, 0.0, &Body::of(&env)).unwrap(), None);

        // No goal embedding (an image goal): nothing.
        p.params.threshold = 0.25;
        p.goal = None;
        assert_eq!(p.localise(&frame, pos, 0.0, &Body::of(&env)).unwrap(), None);
    }

    #[test]
    fn stops_within_stop_distance_of_the_target_even_while_spinning() {
        let env = env();
        let mut p = open_policy(4);
        p.spin_left = 5;
        // The centre of cell (5, 8); the target 0.5 m ahead, within stop_distance 0.8.
        let pos = Vec2::new(2.75, 4.25);
        p.target = Some(Vec2::new(2.75, 3.75));
        assert_eq!(p.choose(pos, 0.0, &Body::of(&env)), Action::Stop);
        assert_eq!(p.spin_left, 5);
        // 0.9 m away it is not there yet: the spin goes on, one turn fewer to go.
        p.target = Some(Vec2::new(2.75, 3.35));
        assert_eq!(p.choose(pos, 0.0, &Body::of(&env)), Action::TurnLeft);
        assert_eq!(p.spin_left, 4);
    }

    #[test]
    fn steers_along_free_cells_to_a_reachable_target_beyond_stop_distance() {
        let env = env();
        let mut p = open_policy(4);
        // From the centre of (5, 8), (2.75, 4.25), to the centre of (5, 2), (2.75, 1.25): 3 m
        // along -z. The path runs straight up column 5 and the lookahead, 0.5 m = 1 cell, steers
        // to the centre of (5, 7), (2.75, 3.75): dead ahead at heading 0.
        let pos = Vec2::new(2.75, 4.25);
        let t = Vec2::new(2.75, 1.25);
        p.target = Some(t);
        assert_eq!(p.choose(pos, 0.0, &Body::of(&env)), Action::MoveForward);
        // Facing -x (heading π/2) the waypoint is 90° to the right; facing +x, 90° to the left.
        assert_eq!(p.choose(pos, FRAC_PI_2, &Body::of(&env)), Action::TurnRight);
        assert_eq!(p.choose(pos, -FRAC_PI_2, &Body::of(&env)), Action::TurnLeft);
        // The target is kept.
        assert_eq!(p.target(), Some(t));
    }

    #[test]
    fn gives_up_an_unreachable_target_then_explores_or_stops() {
        let env = env();
        let mut p = open_policy(4);
        // A wall along row z = 4, grown by ceil((0.18 + 0.05) / 0.5) = 1 cell (the plus of
        // radius 1): rows 3 to 5 are not traversable, rows 0 to 2 cannot be reached from row 6.
        for x in 0..N {
            p.map[at(x, 4)] = OCCUPIED;
        }
        let ok = p.traversable(&Body::of(&env));
        assert!(!ok[at(5, 3)] && !ok[at(5, 4)] && !ok[at(5, 5)]);
        assert!(ok[at(5, 2)] && ok[at(5, 6)]);
        // At the centre of (5, 6), (2.75, 3.25), with the target at the centre of (5, 1),
        // (2.75, 0.75), 2.5 m away beyond the wall: the reachable cell nearest it is the start
        // itself, farther than stop_distance, so the target is dropped; nothing is unknown, so
        // there is no frontier either: STOP.
        let pos = Vec2::new(2.75, 3.25);
        let t = Vec2::new(2.75, 0.75);
        p.target = Some(t);
        assert_eq!(p.choose(pos, 0.0, &Body::of(&env)), Action::Stop);
        assert_eq!(p.target(), None);

        // With the bottom row unknown, row 10 is a frontier cluster of 12 whose nearest cell is
        // (5, 10), 4 steps down column 5: after dropping the target it goes exploring, towards
        // the centre of (5, 7), (2.75, 3.75), along +z: to the left when facing -x (heading π/2).
        for x in 0..N {
            p.map[at(x, 11)] = UNKNOWN;
        }
        p.target = Some(t);
        assert_eq!(p.choose(pos, FRAC_PI_2, &Body::of(&env)), Action::TurnLeft);
        assert_eq!(p.target(), None);
        // And to the right facing +x.
        assert_eq!(
            p.choose(pos, -FRAC_PI_2, &Body::of(&env)),
            Action::TurnRight
        );
    }
}
