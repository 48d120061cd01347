//! Procedural houses. A house is a rectangle split into rooms (guillotine cuts, sometimes around a
//! hallway), typed by size and adjacency, joined by doorways (a spanning tree plus a few extra doors
//! for loops), and furnished by the priors table of [`crate::category`]. Everything is drawn from a
//! [`Rng`] seeded by the scene id, so the same id and [`GENERATOR_VERSION`] give the same house.

use crate::category::{Category, PRIORS, Placement};
use crate::geom::{OrientedBox, Rect, Vec2};
use crate::geometry::SceneGeometry;
use crate::material::Material;
use crate::nav::unreachable_room;
use crate::rng::{Rng, seed_for};
use crate::room::RoomType;
use crate::scene::{Door, Object, Room, SCENE_FORMAT_VERSION, Scene, SceneError};

/// Version of the generator; part of every generated scene. Changing what a seed produces means
/// bumping it.
pub const GENERATOR_VERSION: u32 = 1;

/// A named set of houses with its own seeds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Split {
    /// 800 houses, like HM3D's 800 training scans.
    Train,
    /// 20 houses.
    Val,
    /// 20 houses.
    Test,
}

impl Split {
    /// The three splits.
    pub const ALL: [Split; 3] = [Split::Train, Split::Val, Split::Test];

    /// The split's name.
    pub fn name(self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Val => "val",
            Split::Test => "test",
        }
    }

    /// Parses "train", "val" or "test".
    pub fn from_name(s: &str) -> Option<Split> {
        Split::ALL
            .into_iter()
            .find(|x| x.name() == s.trim().to_ascii_lowercase())
    }

    /// Number of houses in the split.
    pub fn len(self) -> usize {
        match self {
            Split::Train => 800,
            Split::Val | Split::Test => 20,
        }
    }

    /// Always false: no split is empty.
    pub fn is_empty(self) -> bool {
        false
    }

    /// The scene id of house `index`: `synth/<split>/<index>`.
    pub fn scene_id(self, index: usize) -> String {
        format!("synth/{}/{index}", self.name())
    }
}

/// Parses a generated scene id `synth/<split>/<index>`.
pub fn parse_scene_id(id: &str) -> Option<(Split, usize)> {
    let mut it = id.split('/');
    if it.next()? != "synth" {
        return None;
    }
    let split = Split::from_name(it.next()?)?;
    let index: usize = it.next()?.parse().ok()?;
    (it.next().is_none() && index < split.len()).then_some((split, index))
}

/// Generator parameters. The defaults give houses of 40–200 m² with 3–10 rooms.
#[derive(Debug, Clone, PartialEq)]
pub struct GeneratorParams {
    /// Floor area range, m².
    pub area: (f32, f32),
    /// Wall height range, metres.
    pub wall_height: (f32, f32),
    /// Wall thickness, metres.
    pub wall_thickness: f32,
    /// Door width range, metres.
    pub door_width: (f32, f32),
    /// Chance that a non-tree adjacency gets an extra door (loops).
    pub extra_door_chance: f32,
    /// Multiplier on the priors' expected object counts.
    pub furniture_density: f32,
}

impl Default for GeneratorParams {
    fn default() -> Self {
        Self {
            area: (40.0, 200.0),
            wall_height: (2.5, 3.0),
            wall_thickness: 0.1,
            door_width: (0.8, 1.0),
            extra_door_chance: 0.35,
            furniture_density: 1.0,
        }
    }
}

/// Builds houses.
#[derive(Debug, Clone, Default)]
pub struct SceneGenerator {
    /// Parameters.
    pub params: GeneratorParams,
}

const MIN_ROOM_SIDE: f32 = 1.8;
const SNAP: f32 = 0.05;

fn snap(v: f32) -> f32 {
    (v / SNAP).round() * SNAP
}

impl SceneGenerator {
    /// A generator with default parameters.
    pub fn new() -> Self {
        Self::default()
    }

    /// The house of a named split.
    pub fn split_scene(&self, split: Split, index: usize) -> Result<Scene, SceneError> {
        let id = split.scene_id(index);
        self.generate(&id, seed_for(u64::from(GENERATOR_VERSION), &id))
    }

    /// Rebuilds a generated house from its id (`synth/<split>/<index>`).
    pub fn from_scene_id(&self, id: &str) -> Option<Result<Scene, SceneError>> {
        parse_scene_id(id).map(|(s, i)| self.split_scene(s, i))
    }

    /// Builds a house from a seed. Fails only if no valid layout came out of several attempts.
    pub fn generate(&self, id: &str, seed: u64) -> Result<Scene, SceneError> {
        let mut last = None;
        for attempt in 0..8u64 {
            let mut rng = Rng::new(seed ^ attempt.wrapping_mul(0x9E37_79B9));
            match self.try_generate(id, &mut rng) {
                Ok(s) => return Ok(s),
                Err(e) => last = Some(e),
            }
        }
        Err(last.unwrap_or_else(|| SceneError::Invalid {
            scene: id.into(),
            message: "generation failed".into(),
        }))
    }

    fn try_generate(&self, id: &str, rng: &mut Rng) -> Result<Scene, SceneError> {
        let p = &self.params;
        let area = rng.range(p.area.0, p.area.1);
        let aspect = rng.range(1.0, 1.6);
        let w = snap((area * aspect).sqrt());
        let d = snap(area / w);
        let n_rooms = ((area / 20.0).round() as usize + rng.below(3))
            .saturating_sub(1)
            .clamp(3, 10);
        let house = Rect::new(Vec2::ZERO, Vec2::new(w, d));
        let (rects, hallway) = split_house(house, n_rooms, rng);
        let kinds = assign_types(&rects, hallway, rng);
        let rooms: Vec<Room> = rects
            .iter()
            .zip(&kinds)
            .map(|(r, &kind)| room_style(kind, *r, rng))
            .collect();
        let mut scene = Scene {
            id: id.to_string(),
            format: SCENE_FORMAT_VERSION,
            generator_version: GENERATOR_VERSION,
            wall_height: snap(rng.range(p.wall_height.0, p.wall_height.1)),
            wall_thickness: p.wall_thickness,
            door_height: 2.1,
            rooms,
            doors: Vec::new(),
            free_walls: Vec::new(),
            objects: Vec::new(),
        };
        scene.doors = place_doors(&scene, p, rng);
        furnish(&mut scene, p, rng);
        scene.validate()?;
        make_reachable(scene)
    }
}

/// Splits the house rectangle into `n` rooms; returns the rectangles and the hallway's index.
fn split_house(house: Rect, n: usize, rng: &mut Rng) -> (Vec<Rect>, Option<usize>) {
    let mut rects = vec![house];
    let mut hallway = None;
    // Larger houses often have a hallway strip across the middle.
    if n >= 6 && rng.chance(0.6) {
        let along_x = house.width() >= house.depth();
        let hw = snap(rng.range(1.2, 1.6));
        let (a, b, c) = if along_x {
            let z0 = snap(house.min.y + house.depth() * rng.range(0.4, 0.6) - hw * 0.5);
            (
                Rect::new(house.min, Vec2::new(house.max.x, z0)),
                Rect::new(Vec2::new(house.min.x, z0), Vec2::new(house.max.x, z0 + hw)),
                Rect::new(Vec2::new(house.min.x, z0 + hw), house.max),
            )
        } else {
            let x0 = snap(house.min.x + house.width() * rng.range(0.4, 0.6) - hw * 0.5);
            (
                Rect::new(house.min, Vec2::new(x0, house.max.y)),
                Rect::new(Vec2::new(x0, house.min.y), Vec2::new(x0 + hw, house.max.y)),
                Rect::new(Vec2::new(x0 + hw, house.min.y), house.max),
            )
        };
        if a.width().min(a.depth()) >= MIN_ROOM_SIDE && c.width().min(c.depth()) >= MIN_ROOM_SIDE {
            rects = vec![a, c, b];
            hallway = Some(2);
        }
    }
    let target = n.max(rects.len());
    let mut guard = 0;
    while rects.len() < target && guard < 200 {
        guard += 1;
        // Split the largest splittable room (never the hallway).
        let mut order: Vec<usize> = (0..rects.len()).filter(|&i| Some(i) != hallway).collect();
        order.sort_by(|&a, &b| rects[b].area().total_cmp(&rects[a].area()).then(a.cmp(&b)));
        let mut done = false;
        for &i in &order {
            let r = rects[i];
            let vertical = if (r.width() - r.depth()).abs() < 0.5 {
                rng.chance(0.5)
            } else {
                r.width() > r.depth()
            };
            let len = if vertical { r.width() } else { r.depth() };
            if len < 2.0 * MIN_ROOM_SIDE {
                continue;
            }
            let lo = MIN_ROOM_SIDE / len;
            let t = rng.range(lo.max(0.3), (1.0 - lo).min(0.7)).max(lo);
            let cut = snap(if vertical {
                r.min.x + len * t
            } else {
                r.min.y + len * t
            });
            let (a, b) = if vertical {
                (
                    Rect::new(r.min, Vec2::new(cut, r.max.y)),
                    Rect::new(Vec2::new(cut, r.min.y), r.max),
                )
            } else {
                (
                    Rect::new(r.min, Vec2::new(r.max.x, cut)),
                    Rect::new(Vec2::new(r.min.x, cut), r.max),
                )
            };
            if a.width().min(a.depth()) < MIN_ROOM_SIDE - 1e-3
                || b.width().min(b.depth()) < MIN_ROOM_SIDE - 1e-3
            {
                continue;
            }
            rects[i] = a;
            rects.push(b);
            done = true;
            break;
        }
        if !done {
            break;
        }
    }
    (rects, hallway)
}

/// A stretch of wall two rooms share: `(vertical, across, lo, hi)`.
type SharedEdge = (bool, f32, f32, f32);

/// The boundary stretch two rectangles share, if any.
fn shared_edge(a: &Rect, b: &Rect) -> Option<SharedEdge> {
    let eps = 1e-3;
    for (x, vertical) in [
        (a.max.x, true),
        (a.min.x, true),
        (a.max.y, false),
        (a.min.y, false),
    ] {
        let (on, lo, hi) = if vertical {
            (
                (b.min.x - x).abs() < eps || (b.max.x - x).abs() < eps,
                a.min.y.max(b.min.y),
                a.max.y.min(b.max.y),
            )
        } else {
            (
                (b.min.y - x).abs() < eps || (b.max.y - x).abs() < eps,
                a.min.x.max(b.min.x),
                a.max.x.min(b.max.x),
            )
        };
        if on && hi - lo > eps {
            return Some((vertical, x, lo, hi));
        }
    }
    None
}

fn assign_types(rects: &[Rect], hallway: Option<usize>, rng: &mut Rng) -> Vec<RoomType> {
    let n = rects.len();
    let mut kinds: Vec<Option<RoomType>> = vec![None; n];
    if let Some(h) = hallway {
        kinds[h] = Some(RoomType::Hallway);
    }
    let mut by_area: Vec<usize> = (0..n).filter(|&i| kinds[i].is_none()).collect();
    by_area.sort_by(|&a, &b| rects[b].area().total_cmp(&rects[a].area()).then(a.cmp(&b)));
    let required: &[RoomType] = if by_area.len() >= 4 {
        &[
            RoomType::LivingRoom,
            RoomType::Kitchen,
            RoomType::Bedroom,
            RoomType::Bathroom,
        ]
    } else {
        &[RoomType::Kitchen, RoomType::Bedroom, RoomType::Bathroom]
    };
    // Living room: the largest; bathroom: the smallest; kitchen: the largest left that touches the
    // living room, if any; bedroom: the next largest.
    let mut free: Vec<usize> = by_area.clone();
    for &kind in required {
        let pick = match kind {
            RoomType::LivingRoom => free.first().copied(),
            RoomType::Bathroom => free.last().copied(),
            RoomType::Kitchen => {
                let living = kinds.iter().position(|k| *k == Some(RoomType::LivingRoom));
                free.iter()
                    .copied()
                    .find(|&i| living.is_some_and(|l| shared_edge(&rects[i], &rects[l]).is_some()))
                    .or(free.first().copied())
            }
            _ => free.first().copied(),
        };
        if let Some(i) = pick {
            kinds[i] = Some(kind);
            free.retain(|&x| x != i);
        }
    }
    let extra = [
        (RoomType::Bedroom, 0.4),
        (RoomType::Office, 0.2),
        (RoomType::DiningRoom, 0.2),
        (RoomType::Bathroom, 0.15),
        (RoomType::LivingRoom, 0.05),
    ];
    for i in free {
        let small = rects[i].area() < 7.0;
        let weights: Vec<f32> = extra
            .iter()
            .map(|(k, w)| {
                let taken = kinds.contains(&Some(*k));
                match k {
                    RoomType::DiningRoom | RoomType::LivingRoom if taken => 0.0,
                    RoomType::Bathroom if small => 1.0,
                    _ => *w,
                }
            })
            .collect();
        kinds[i] = Some(extra[rng.weighted(&weights)].0);
    }
    kinds
        .into_iter()
        .map(|k| k.unwrap_or(RoomType::Bedroom))
        .collect()
}

fn room_style(kind: RoomType, r: Rect, rng: &mut Rng) -> Room {
    let (floors, floor_colors): (&[Material], &[[u8; 3]]) = match kind {
        RoomType::Kitchen | RoomType::Bathroom => (
            &[Material::Tiles],
            &[
                [225, 222, 215],
                [190, 195, 200],
                [170, 150, 130],
                [235, 235, 235],
            ],
        ),
        RoomType::Bedroom | RoomType::Office => (
            &[Material::Carpet, Material::Wood],
            &[
                [150, 140, 130],
                [120, 130, 150],
                [160, 120, 85],
                [185, 170, 150],
            ],
        ),
        RoomType::Hallway => (
            &[Material::Wood, Material::Tiles],
            &[[165, 125, 85], [200, 195, 185]],
        ),
        _ => (
            &[Material::Wood, Material::Carpet],
            &[[160, 115, 75], [130, 95, 60], [175, 165, 150]],
        ),
    };
    let (walls, wall_colors): (&[Material], &[[u8; 3]]) = match kind {
        RoomType::Bathroom | RoomType::Kitchen => (
            &[Material::Tiles, Material::Paint],
            &[[240, 240, 236], [210, 225, 230], [235, 230, 210]],
        ),
        RoomType::Bedroom | RoomType::LivingRoom => (
            &[Material::Paint, Material::Wallpaper],
            &[
                [230, 225, 210],
                [205, 215, 225],
                [225, 210, 200],
                [215, 225, 205],
            ],
        ),
        _ => (
            &[Material::Paint],
            &[[235, 232, 225], [220, 220, 215], [230, 220, 200]],
        ),
    };
    let vary = |c: [u8; 3], rng: &mut Rng| {
        c.map(|v| (f32::from(v) * rng.range(0.92, 1.06)).clamp(0.0, 255.0) as u8)
    };
    let floor_color = vary(*rng.pick(floor_colors).unwrap_or(&[180, 180, 180]), rng);
    let wall_color = vary(*rng.pick(wall_colors).unwrap_or(&[230, 230, 230]), rng);
    Room {
        kind,
        min: [r.min.x, r.min.y],
        max: [r.max.x, r.max.y],
        floor: *rng.pick(floors).unwrap_or(&Material::Wood),
        floor_color,
        wall: *rng.pick(walls).unwrap_or(&Material::Paint),
        wall_color,
    }
}

fn place_doors(scene: &Scene, p: &GeneratorParams, rng: &mut Rng) -> Vec<Door> {
    let rects: Vec<Rect> = scene.rooms.iter().map(Room::rect).collect();
    let n = rects.len();
    let mut edges: Vec<(usize, usize, SharedEdge, f32)> = Vec::new();
    for i in 0..n {
        for j in i + 1..n {
            if let Some(e) = shared_edge(&rects[i], &rects[j])
                && e.3 - e.2 >= p.door_width.1 + 0.8
            {
                let (ki, kj) = (scene.rooms[i].kind, scene.rooms[j].kind);
                let hub = |k: RoomType| {
                    matches!(
                        k,
                        RoomType::Hallway
                            | RoomType::LivingRoom
                            | RoomType::DiningRoom
                            | RoomType::Kitchen
                    )
                };
                let mut cost = rng.range(0.0, 1.0);
                if hub(ki) || hub(kj) {
                    cost -= 1.0;
                }
                if ki == RoomType::Bathroom || kj == RoomType::Bathroom {
                    cost += 1.5;
                }
                if ki == RoomType::Hallway || kj == RoomType::Hallway {
                    cost -= 0.5;
                }
                edges.push((i, j, e, cost));
            }
        }
    }
    edges.sort_by(|a, b| a.3.total_cmp(&b.3).then((a.0, a.1).cmp(&(b.0, b.1))));
    // Kruskal over the adjacency graph; bathrooms get a single door.
    let mut parent: Vec<usize> = (0..n).collect();
    fn find(p: &mut [usize], x: usize) -> usize {
        let mut x = x;
        while p[x] != x {
            p[x] = p[p[x]];
            x = p[x];
        }
        x
    }
    let mut doors = Vec::new();
    let mut degree = vec![0usize; n];
    let mut extra = Vec::new();
    let make_door = |e: &(bool, f32, f32, f32), rng: &mut Rng| {
        let (vertical, across, lo, hi) = *e;
        let width = snap(rng.range(p.door_width.0, p.door_width.1));
        let margin = 0.35 + width * 0.5;
        let along = snap(rng.range(lo + margin, (hi - margin).max(lo + margin)));
        Door {
            center: if vertical {
                [across, along]
            } else {
                [along, across]
            },
            width,
        }
    };
    for (i, j, e, _) in &edges {
        let bath = |k: usize| scene.rooms[k].kind == RoomType::Bathroom;
        let (ri, rj) = (find(&mut parent, *i), find(&mut parent, *j));
        if ri != rj {
            if (bath(*i) && degree[*i] > 0) || (bath(*j) && degree[*j] > 0) {
                extra.push((*i, *j, *e));
                continue;
            }
            parent[ri] = rj;
            degree[*i] += 1;
            degree[*j] += 1;
            doors.push(make_door(e, rng));
        } else {
            extra.push((*i, *j, *e));
        }
    }
    // Bathrooms reached only through another bathroom, or left out: connect them anyway.
    for (i, j, e) in &extra {
        let (ri, rj) = (find(&mut parent, *i), find(&mut parent, *j));
        if ri != rj {
            parent[ri] = rj;
            degree[*i] += 1;
            degree[*j] += 1;
            doors.push(make_door(e, rng));
        }
    }
    // Loops: extra doors between non-bathrooms.
    for (i, j, e) in &extra {
        let bath = |k: usize| scene.rooms[k].kind == RoomType::Bathroom;
        let already = doors.iter().any(|d| {
            let c = Vec2::from(d.center);
            let (vertical, across, lo, hi) = *e;
            let (a, b) = if vertical { (c.x, c.y) } else { (c.y, c.x) };
            (a - across).abs() < 1e-3 && b > lo && b < hi
        });
        if !already && !bath(*i) && !bath(*j) && rng.chance(p.extra_door_chance) {
            doors.push(make_door(e, rng));
        }
    }
    doors
}

/// Keep-out zones in front of doors, on both sides.
fn door_zones(scene: &Scene) -> Vec<OrientedBox> {
    scene
        .doors
        .iter()
        .filter_map(|d| {
            let (_, _, vertical) = scene.door_rooms(d)?;
            let half = if vertical {
                Vec2::new(1.0, d.width * 0.5 + 0.25)
            } else {
                Vec2::new(d.width * 0.5 + 0.25, 1.0)
            };
            Some(OrientedBox {
                center: Vec2::from(d.center),
                half,
                yaw: 0.0,
            })
        })
        .collect()
}

fn vary_color(c: [u8; 3], rng: &mut Rng) -> [u8; 3] {
    c.map(|v| (f32::from(v) * rng.range(0.85, 1.12)).clamp(0.0, 255.0) as u8)
}

fn furnish(scene: &mut Scene, p: &GeneratorParams, rng: &mut Rng) {
    let zones = door_zones(scene);
    let t = scene.wall_thickness;
    for ri in 0..scene.rooms.len() {
        let kind = scene.rooms[ri].kind;
        let inner = scene.rooms[ri].rect().inflate(-t * 0.5 - 0.01);
        // Order: big floor furniture first, then what goes on top of or beside it.
        let mut wanted: Vec<Category> = Vec::new();
        for prior in PRIORS
            .iter()
            .filter(|pr| !matches!(pr.placement, Placement::OnTop(_) | Placement::OnWall { .. }))
        {
            wanted.extend(std::iter::repeat_n(
                prior.category,
                count_for(prior.rooms, kind, p.furniture_density, inner.area(), rng),
            ));
        }
        wanted.sort_by_key(|c| {
            let pr = c.prior();
            std::cmp::Reverse(((pr.width.1 * pr.depth.1) * 100.0) as i64)
        });
        for prior in PRIORS
            .iter()
            .filter(|pr| matches!(pr.placement, Placement::OnTop(_) | Placement::OnWall { .. }))
        {
            wanted.extend(std::iter::repeat_n(
                prior.category,
                count_for(prior.rooms, kind, p.furniture_density, inner.area(), rng),
            ));
        }
        for cat in wanted {
            place_object(scene, ri, cat, inner, &zones, rng);
        }
    }
}

fn count_for(
    rooms: &[(RoomType, f32)],
    kind: RoomType,
    density: f32,
    area: f32,
    rng: &mut Rng,
) -> usize {
    let Some(&(_, expected)) = rooms.iter().find(|(r, _)| *r == kind) else {
        return 0;
    };
    // Expected counts are for a room of about 14 m²; small rooms get fewer things.
    let e = expected * density * (area / 14.0).clamp(0.5, 1.4);
    let base = e.floor();
    base as usize + usize::from(rng.chance(e - base))
}

fn sample_size(cat: Category, rng: &mut Rng) -> [f32; 3] {
    let pr = cat.prior();
    [
        rng.range(pr.width.0, pr.width.1),
        rng.range(pr.height.0, pr.height.1),
        rng.range(pr.depth.0, pr.depth.1),
    ]
}

/// The four walls of a room: (inner edge point a, b, heading facing into the room).
fn walls_of(inner: Rect) -> [(Vec2, Vec2, f32); 4] {
    use std::f32::consts::{FRAC_PI_2, PI};
    [
        (inner.min, Vec2::new(inner.max.x, inner.min.y), PI), // z = min, face +z
        (Vec2::new(inner.min.x, inner.max.y), inner.max, 0.0), // z = max, face −z
        (inner.min, Vec2::new(inner.min.x, inner.max.y), -FRAC_PI_2), // x = min, face +x
        (Vec2::new(inner.max.x, inner.min.y), inner.max, FRAC_PI_2), // x = max, face −x
    ]
}

fn fits(
    scene: &Scene,
    fp: &OrientedBox,
    inner: Rect,
    zones: &[OrientedBox],
    margin: f32,
    ignore_zones: bool,
) -> bool {
    if fp.corners().iter().any(|c| !inner.contains(*c)) {
        return false;
    }
    if !ignore_zones && zones.iter().any(|z| z.intersects(fp)) {
        return false;
    }
    let grown = OrientedBox {
        half: fp.half + Vec2::splat(margin),
        ..*fp
    };
    !scene
        .objects
        .iter()
        .any(|o| o.base < 0.3 && o.footprint().intersects(&grown))
}

fn place_object(
    scene: &mut Scene,
    ri: usize,
    cat: Category,
    inner: Rect,
    zones: &[OrientedBox],
    rng: &mut Rng,
) {
    let prior = cat.prior();
    let color = vary_color(*rng.pick(prior.palette).unwrap_or(&[128, 128, 128]), rng);
    let variant = rng.next_u32();
    let mut obj = Object {
        category: cat,
        room: ri,
        center: [0.0; 2],
        yaw: 0.0,
        size: sample_size(cat, rng),
        base: 0.0,
        color,
        variant,
    };
    match prior.placement {
        Placement::AgainstWall | Placement::Corner => {
            let walls = walls_of(inner);
            for _ in 0..24 {
                let (a, b, yaw) = walls[rng.weighted(&walls.map(|(a, b, _)| (b - a).length()))];
                let len = (b - a).length();
                let (w, d) = (obj.size[0], obj.size[2]);
                if w + 0.1 > len {
                    continue;
                }
                let along = if prior.placement == Placement::Corner {
                    if rng.chance(0.5) {
                        w * 0.5 + 0.02
                    } else {
                        len - w * 0.5 - 0.02
                    }
                } else {
                    rng.range(w * 0.5 + 0.05, len - w * 0.5 - 0.05)
                };
                let dir = (b - a) / len;
                let inward = crate::geom::heading_forward(yaw);
                let center = a + dir * along + inward * (d * 0.5 + 0.01);
                let fp = OrientedBox {
                    center,
                    half: Vec2::new(w * 0.5, d * 0.5),
                    yaw,
                };
                if fits(scene, &fp, inner, zones, 0.05, false) {
                    obj.center = [center.x, center.y];
                    obj.yaw = yaw;
                    scene.objects.push(obj);
                    return;
                }
            }
        }
        Placement::Free => {
            // Chairs gather around a table or face a desk when the room has one.
            let anchor = scene
                .objects
                .iter()
                .filter(|o| o.room == ri && matches!(o.category, Category::Table | Category::Desk))
                .map(|o| o.footprint())
                .collect::<Vec<_>>();
            for attempt in 0..30 {
                let (center, yaw) = if cat == Category::Chair && !anchor.is_empty() && attempt < 20
                {
                    let t = anchor[rng.below(anchor.len())];
                    let side = rng.below(4);
                    let (sx, sz) = [(0.0, -1.0), (0.0, 1.0), (-1.0, 0.0), (1.0, 0.0)][side];
                    let off = Vec2::new(
                        sx * (t.half.x + obj.size[2] * 0.5 - 0.1),
                        sz * (t.half.y + obj.size[2] * 0.5 - 0.1),
                    );
                    let along = if sx == 0.0 {
                        Vec2::new(rng.range(-t.half.x, t.half.x) * 0.6, 0.0)
                    } else {
                        Vec2::new(0.0, rng.range(-t.half.y, t.half.y) * 0.6)
                    };
                    let c = t.to_world(off + along);
                    // Face the table.
                    (c, crate::geom::heading_of(t.center - c))
                } else {
                    let m = 0.5;
                    if inner.width() < 2.0 * m + obj.size[0]
                        || inner.depth() < 2.0 * m + obj.size[2]
                    {
                        return;
                    }
                    let c = Vec2::new(
                        rng.range(inner.min.x + m, inner.max.x - m),
                        rng.range(inner.min.y + m, inner.max.y - m),
                    );
                    let yaw =
                        (rng.below(4) as f32) * std::f32::consts::FRAC_PI_2 + rng.range(-0.2, 0.2);
                    (c, yaw)
                };
                let fp = OrientedBox {
                    center,
                    half: Vec2::new(obj.size[0] * 0.5, obj.size[2] * 0.5),
                    yaw,
                };
                let margin = if cat == Category::Chair { 0.02 } else { 0.4 };
                let others_ok = scene
                    .objects
                    .iter()
                    .filter(|o| {
                        o.base < 0.3
                            && !(cat == Category::Chair
                                && matches!(o.category, Category::Table | Category::Desk))
                    })
                    .all(|o| {
                        !o.footprint().intersects(&OrientedBox {
                            half: fp.half + Vec2::splat(margin),
                            ..fp
                        })
                    });
                let table_ok = anchor
                    .iter()
                    .all(|t| !t.intersects(&fp) || cat != Category::Chair);
                if (fits(scene, &fp, inner, zones, 0.0, false)
                    || (cat == Category::Chair
                        && fp.corners().iter().all(|c| inner.contains(*c))
                        && !zones.iter().any(|z| z.intersects(&fp))))
                    && others_ok
                    && table_ok
                {
                    obj.center = [center.x, center.y];
                    obj.yaw = yaw;
                    scene.objects.push(obj);
                    return;
                }
            }
        }
        Placement::OnWall { bottom } => {
            let walls = walls_of(inner);
            let door_gaps: Vec<(Vec2, f32)> = scene
                .doors
                .iter()
                .map(|d| (Vec2::from(d.center), d.width * 0.5 + 0.1))
                .collect();
            for _ in 0..20 {
                let (a, b, yaw) = walls[rng.below(4)];
                let len = (b - a).length();
                let w = obj.size[0];
                if w + 0.2 > len {
                    continue;
                }
                let along = rng.range(w * 0.5 + 0.1, len - w * 0.5 - 0.1);
                let dir = (b - a) / len;
                let inward = crate::geom::heading_forward(yaw);
                let center = a + dir * along + inward * (obj.size[2] * 0.5 + 0.005);
                let over_door = door_gaps.iter().any(|(c, hw)| {
                    let rel = *c - center;
                    rel.dot(dir).abs() < hw + w * 0.5 && rel.dot(inward).abs() < 0.3
                });
                let base = bottom + rng.range(-0.05, 0.15);
                let fp = OrientedBox {
                    center,
                    half: Vec2::new(w * 0.5, obj.size[2] * 0.5),
                    yaw,
                };
                // Not over furniture taller than the hanging height.
                let blocked = scene.objects.iter().any(|o| {
                    o.top() > base - 0.05
                        && o.footprint().intersects(&OrientedBox {
                            half: fp.half + Vec2::new(0.0, 0.2),
                            ..fp
                        })
                });
                if !over_door && !blocked && fp.corners().iter().all(|c| inner.contains(*c)) {
                    obj.center = [center.x, center.y];
                    obj.yaw = yaw;
                    obj.base = base;
                    scene.objects.push(obj);
                    return;
                }
            }
        }
        Placement::OnTop(support) => {
            let mut supports: Vec<usize> = scene
                .objects
                .iter()
                .enumerate()
                .filter(|(_, o)| {
                    o.room == ri
                        && o.category == support
                        && o.base == 0.0
                        && (support != Category::Cabinet || o.size[1] < 1.0)
                })
                .map(|(i, _)| i)
                .collect();
            if supports.is_empty() && support == Category::Cabinet {
                // A TV needs a stand: a low cabinet against a wall.
                let before = scene.objects.len();
                place_object(scene, ri, Category::Cabinet, inner, zones, rng);
                if scene.objects.len() > before {
                    let stand = scene.objects.len() - 1;
                    scene.objects[stand].size[1] = rng.range(0.45, 0.6);
                    scene.objects[stand].size[0] =
                        scene.objects[stand].size[0].max(obj.size[0] + 0.1).min(1.6);
                    let fp = scene.objects[stand].footprint();
                    if fp.corners().iter().any(|c| !inner.contains(*c))
                        || scene.objects[..stand]
                            .iter()
                            .any(|o| o.base < 0.3 && o.footprint().intersects(&fp))
                    {
                        scene.objects.pop();
                    } else {
                        supports.push(stand);
                    }
                }
            }
            let Some(&si) = rng.pick(&supports) else {
                return;
            };
            let s = scene.objects[si].clone();
            let sfp = s.footprint();
            if obj.size[0] > s.size[0] {
                obj.size[0] = s.size[0] * 0.9;
            }
            let (local, base) = match cat {
                Category::Cushion => {
                    let x = rng.range(-sfp.half.x * 0.6, sfp.half.x * 0.6);
                    (Vec2::new(x, sfp.half.y * 0.3), 0.42)
                }
                _ => (Vec2::new(0.0, sfp.half.y * 0.3), s.size[1]),
            };
            let c = sfp.to_world(local);
            obj.center = [c.x, c.y];
            obj.yaw = s.yaw;
            obj.base = s.base + base;
            obj.size[2] = obj.size[2].min(s.size[2] * 0.8);
            scene.objects.push(obj);
        }
    }
}

/// Removes furniture, last placed first, until every room is reachable for the widest agent
/// (radius 0.18 m, height 0.88 m) from one main navigable area, and the house has no pockets
/// larger than a few cells.
fn make_reachable(mut scene: Scene) -> Result<Scene, SceneError> {
    loop {
        let geo = SceneGeometry::new(scene.clone())?;
        match unreachable_room(&geo) {
            None => return Ok(scene),
            Some(r) => {
                let Some(k) = scene
                    .objects
                    .iter()
                    .rposition(|o| o.room == r && o.base < 0.3)
                else {
                    return Err(SceneError::Invalid {
                        scene: scene.id.clone(),
                        message: format!("room {r} is unreachable"),
                    });
                };
                let removed = scene.objects.remove(k).footprint();
                // Objects standing on the removed one go too.
                scene.objects.retain(|o| {
                    !(o.base > 0.3 && o.room == r && removed.contains(Vec2::from(o.center)))
                });
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_house_whatever_the_thread() {
        let here = SceneGenerator::new()
            .split_scene(Split::Train, 17)
            .unwrap()
            .to_json();
        let others: Vec<String> = (0..3)
            .map(|_| {
                std::thread::spawn(|| {
                    SceneGenerator::new()
                        .split_scene(Split::Train, 17)
                        .unwrap()
                        .to_json()
                })
            })
            .map(|h| h.join().unwrap())
            .collect();
        assert!(others.iter().all(|o| *o == here));
    }

    #[test]
    fn same_seed_same_house() {
        let g = SceneGenerator::new();
        let a = g.split_scene(Split::Val, 3).unwrap();
        let b = g.split_scene(Split::Val, 3).unwrap();
        assert_eq!(a.to_json(), b.to_json());
        let c = g.split_scene(Split::Val, 4).unwrap();
        assert_ne!(a.to_json(), c.to_json());
    }

    #[test]
    fn houses_follow_the_rules() {
        let g = SceneGenerator::new();
        for i in 0..20 {
            let s = g.split_scene(Split::Val, i).unwrap();
            let area = s.area();
            assert!((38.0..=205.0).contains(&area), "{}: area {area}", s.id);
            assert!(
                (3..=10).contains(&s.rooms.len()),
                "{}: {} rooms",
                s.id,
                s.rooms.len()
            );
            assert!((2.5..=3.0).contains(&s.wall_height));
            if s.rooms.len() >= 4 {
                for k in [
                    RoomType::Kitchen,
                    RoomType::Bathroom,
                    RoomType::Bedroom,
                    RoomType::LivingRoom,
                ] {
                    assert!(s.rooms.iter().any(|r| r.kind == k), "{}: no {k}", s.id);
                }
            }
            for d in &s.doors {
                assert!((0.8..=1.0 + 1e-4).contains(&d.width));
            }
            assert!(
                s.doors.len() + 1 >= s.rooms.len(),
                "{}: rooms cannot all be joined",
                s.id
            );
            let geo = SceneGeometry::new(s.clone()).unwrap();
            assert_eq!(unreachable_room(&geo), None, "{}", s.id);
            assert!(
                s.objects.len() >= s.rooms.len(),
                "{}: only {} objects",
                s.id,
                s.objects.len()
            );
            // Room priors hold: stoves only in kitchens, toilets only in bathrooms.
            for o in &s.objects {
                let room = s.rooms[o.room].kind;
                match o.category {
                    Category::Stove | Category::Refrigerator | Category::Counter => {
                        assert_eq!(room, RoomType::Kitchen)
                    }
                    Category::Toilet | Category::Bathtub | Category::Shower => {
                        assert_eq!(room, RoomType::Bathroom)
                    }
                    Category::Bed => assert_eq!(room, RoomType::Bedroom),
                    _ => {}
                }
            }
        }
    }

    #[test]
    fn some_houses_have_loops() {
        let g = SceneGenerator::new();
        let loops = (0..20)
            .filter(|&i| {
                let s = g.split_scene(Split::Val, i).unwrap();
                s.doors.len() >= s.rooms.len()
            })
            .count();
        assert!(loops >= 3, "only {loops} of 20 houses have a loop");
    }

    #[test]
    fn scene_ids_parse_and_splits_are_disjoint() {
        assert_eq!(parse_scene_id("synth/val/3"), Some((Split::Val, 3)));
        assert_eq!(parse_scene_id("synth/val/20"), None);
        assert_eq!(parse_scene_id("synth/dev/1"), None);
        assert_eq!(parse_scene_id("hm3d/val/1"), None);
        let mut seeds = std::collections::HashSet::new();
        for s in Split::ALL {
            for i in 0..s.len() {
                assert!(seeds.insert(seed_for(u64::from(GENERATOR_VERSION), &s.scene_id(i))));
            }
        }
        assert_eq!(seeds.len(), 840);
    }
}
