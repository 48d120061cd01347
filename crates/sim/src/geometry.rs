//! A scene compiled for use: every wall and object part as a vertical prism, a grid that finds the
//! prisms along a ray, a raster of which room each floor point belongs to, and the semantic ids.

use crate::category::Category;
use crate::geom::{OrientedBox, Rect, Vec2, floor_isize};
use crate::material::Material;
use crate::room::RoomType;
use crate::scene::{Scene, SceneError};
use crate::shapes::{self, Part};

/// What a prism is part of.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Surface {
    /// A wall; its face takes the colour and semantic id of the room it faces.
    Wall,
    /// Part of the object with this index in [`Scene::objects`].
    Object(u32),
}

/// A vertical prism: the unit of rendering and collision.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prism {
    /// Footprint, bottom and top, colour and material.
    pub part: Part,
    /// What it belongs to.
    pub surface: Surface,
    /// The footprint's axes, precomputed for ray casting.
    pub axes: (Vec2, Vec2),
}

impl Prism {
    /// A prism of `part` belonging to `surface`.
    pub fn new(part: Part, surface: Surface) -> Self {
        let axes = (part.footprint.axis_x(), part.footprint.axis_z());
        Self {
            part,
            surface,
            axes,
        }
    }

    /// Where the ray `origin + s·dir` crosses the footprint.
    #[inline]
    pub fn ray(&self, origin: Vec2, dir: Vec2) -> Option<crate::geom::RayHit> {
        self.part
            .footprint
            .ray_with_axes(self.axes.0, self.axes.1, origin, dir)
    }
}

/// What a semantic id stands for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SemanticKind {
    /// Nothing (outside the house).
    Void,
    /// A room's floor.
    Floor,
    /// A room's walls.
    Wall,
    /// A room's ceiling.
    Ceiling,
    /// An object of this category.
    Object(Category),
}

/// One row of the semantic table.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SemanticInfo {
    /// What kind of surface.
    pub kind: SemanticKind,
    /// The room it belongs to.
    pub room: Option<u16>,
    /// The object index, for objects.
    pub object: Option<u32>,
}

/// What the semantic sensor's ids stand for, as a simulator with semantic annotations gives them
/// (Habitat's semantic scene: each id's kind and object category, and its room's type). An agent
/// with a semantic sensor may read it: it says what an id is, not where anything is.
#[derive(Clone, Copy)]
pub struct SemanticLabels<'a> {
    geo: &'a SceneGeometry,
}

impl<'a> SemanticLabels<'a> {
    /// The labels of `geo`'s semantic ids.
    pub fn of(geo: &'a SceneGeometry) -> Self {
        Self { geo }
    }

    /// What id `id` is.
    pub fn info(&self, id: u16) -> Option<SemanticInfo> {
        self.geo.semantic_info(id)
    }

    /// Number of semantic ids.
    pub fn count(&self) -> usize {
        self.geo.semantic_count()
    }

    /// The type of room `room` (as [`SemanticInfo::room`] numbers them).
    pub fn room_type(&self, room: u16) -> Option<RoomType> {
        self.geo.scene.rooms.get(room as usize).map(|r| r.kind)
    }
}

/// Size of a room-raster cell, metres.
pub const ROOM_RASTER: f32 = 0.05;
/// The raster index `v` (in cells) falls in, truncating toward zero, if it lies in `0..len`: so
/// (−1, 0) is cell 0, and NaN is none. The range is tested on the float, so that the conversion
/// needs no saturation (the renderer looks a room up for every floor and ceiling pixel).
#[inline]
fn raster_index(v: f32, len: f32) -> Option<usize> {
    (v > -1.0 && v < len).then_some(v as u32 as usize)
}

/// The core of room `ri` in the raster (`w` cells wide; its rectangle may mark cells `xs` × `zs`):
/// that range shrunk by a cell on each side (the edge cells are those the room may share with a
/// neighbour, or whose centres fall outside it), and up to twice more while it holds a cell of
/// another room or none, as raster coordinates `[x0, x1, z0, z1]`. A point whose raster
/// coordinates (u, v) satisfy x0 ≤ u < x1 and z0 ≤ v < z1 lies in a cell of the core, since the
/// raster index is u and v truncated. Empty (no point inside) when no such rectangle is found.
fn room_core(
    raster: &[u8],
    w: usize,
    ri: usize,
    xs: std::ops::Range<usize>,
    zs: std::ops::Range<usize>,
) -> [f32; 4] {
    const EMPTY: [f32; 4] = [0.0, 0.0, 0.0, 0.0];
    // The raster marks rooms 254 and up all as 254 (255 is none): those get no core.
    let Some(id) = u8::try_from(ri).ok().filter(|&id| id < 254) else {
        return EMPTY;
    };
    let (mut x0, mut x1, mut z0, mut z1) = (xs.start, xs.end, zs.start, zs.end);
    // Rooms do not overlap (scene validation refuses that), so one shrink is all it takes; the
    // others are a fallback.
    for _ in 0..3 {
        (x0, x1, z0, z1) = (x0 + 1, x1.saturating_sub(1), z0 + 1, z1.saturating_sub(1));
        if x0 >= x1 || z0 >= z1 {
            return EMPTY;
        }
        let all_room = (z0..z1).all(|z| raster[z * w + x0..z * w + x1].iter().all(|&c| c == id));
        if all_room {
            return [x0 as f32, x1 as f32, z0 as f32, z1 as f32];
        }
    }
    EMPTY
}

/// Size of a ray-grid cell, metres.
pub const RAY_GRID: f32 = 0.5;

/// A scene ready to render and collide with.
#[derive(Debug, Clone)]
pub struct SceneGeometry {
    /// The scene itself.
    pub scene: Scene,
    /// Every prism: walls first, then object parts.
    pub prisms: Vec<Prism>,
    /// The footprint bounding box of each prism.
    pub prism_aabbs: Vec<Rect>,
    /// Bounds of the house, slightly grown.
    pub bounds: Rect,
    room_raster: Vec<u8>,
    raster_w: usize,
    /// The raster's size as f32, for the lookups' range tests.
    raster_size: (f32, f32),
    /// Per room: a rectangle of raster cells that all hold it, as raster coordinates
    /// `[x0, x1) × [z0, z1)` (see [`SceneGeometry::room_at_hinted`]).
    room_cores: Vec<[f32; 4]>,
    grid_w: usize,
    grid_h: usize,
    grid_start: Vec<u32>,
    grid_items: Vec<u32>,
    semantic: Vec<SemanticInfo>,
    room_types: Vec<RoomType>,
}

/// The wall boxes of a scene: `(footprint, y0, y1)`, derived from its rooms, doors and free walls.
pub fn wall_boxes(scene: &Scene) -> Vec<(OrientedBox, f32, f32)> {
    let t = scene.wall_thickness;
    let h = scene.wall_height;
    let eps = 1e-3;
    let mut out = Vec::new();
    // Each wall line: (vertical, coordinate across, from, to), deduplicated by owning pairs.
    let mut pieces: Vec<(bool, f32, f32, f32)> = Vec::new();
    for (i, room) in scene.rooms.iter().enumerate() {
        let r = room.rect();
        for (vertical, across, lo, hi) in [
            (true, r.min.x, r.min.y, r.max.y),
            (true, r.max.x, r.min.y, r.max.y),
            (false, r.min.y, r.min.x, r.max.x),
            (false, r.max.y, r.min.x, r.max.x),
        ] {
            // Intervals of this side shared with other rooms.
            let mut shared: Vec<(f32, f32, usize)> = Vec::new();
            for (j, other) in scene.rooms.iter().enumerate() {
                if j == i {
                    continue;
                }
                let o = other.rect();
                let (olo, ohi, on_line) = if vertical {
                    (
                        o.min.y,
                        o.max.y,
                        (o.min.x - across).abs() < eps || (o.max.x - across).abs() < eps,
                    )
                } else {
                    (
                        o.min.x,
                        o.max.x,
                        (o.min.y - across).abs() < eps || (o.max.y - across).abs() < eps,
                    )
                };
                let (a, b) = (lo.max(olo), hi.min(ohi));
                if on_line && b - a > eps {
                    shared.push((a, b, j));
                }
            }
            shared.sort_by(|a, b| a.0.total_cmp(&b.0));
            let mut cursor = lo;
            for &(a, b, j) in &shared {
                if a > cursor + eps {
                    pieces.push((vertical, across, cursor, a));
                }
                if i < j {
                    pieces.push((vertical, across, a, b));
                }
                cursor = cursor.max(b);
            }
            if hi > cursor + eps {
                pieces.push((vertical, across, cursor, hi));
            }
        }
    }
    let mut push = |vertical: bool, across: f32, a: f32, b: f32, y0: f32, y1: f32| {
        if b - a <= eps {
            return;
        }
        let mid = (a + b) * 0.5;
        let (center, half) = if vertical {
            (Vec2::new(across, mid), Vec2::new(t * 0.5, (b - a) * 0.5))
        } else {
            (Vec2::new(mid, across), Vec2::new((b - a) * 0.5, t * 0.5))
        };
        out.push((
            OrientedBox {
                center,
                half,
                yaw: 0.0,
            },
            y0,
            y1,
        ));
    };
    for &(vertical, across, lo, hi) in &pieces {
        // Door gaps on this piece.
        let mut gaps: Vec<(f32, f32)> = scene
            .doors
            .iter()
            .filter_map(|d| {
                let (dc_across, dc_along) = if vertical {
                    (d.center[0], d.center[1])
                } else {
                    (d.center[1], d.center[0])
                };
                ((dc_across - across).abs() < eps && dc_along > lo && dc_along < hi)
                    .then_some((dc_along - d.width * 0.5, dc_along + d.width * 0.5))
            })
            .collect();
        gaps.sort_by(|a, b| a.0.total_cmp(&b.0));
        // Walls reach half a thickness past their ends so that corners close.
        let mut cursor = lo - t * 0.5;
        for (ga, gb) in gaps {
            push(vertical, across, cursor, ga, 0.0, h);
            push(vertical, across, ga, gb, scene.door_height, h);
            cursor = gb;
        }
        push(vertical, across, cursor, hi + t * 0.5, 0.0, h);
    }
    for w in &scene.free_walls {
        let a = Vec2::from(w.from);
        let b = Vec2::from(w.to);
        let d = b - a;
        let len = d.length();
        if len > eps {
            // The box's local x axis (cos yaw, -sin yaw) runs along the wall.
            let yaw = (-d.y).atan2(d.x);
            out.push((
                OrientedBox {
                    center: (a + b) * 0.5,
                    half: Vec2::new(len * 0.5, t * 0.5),
                    yaw,
                },
                0.0,
                h,
            ));
        }
    }
    out
}

impl SceneGeometry {
    /// Compiles a scene (which must pass [`Scene::validate`]).
    pub fn new(scene: Scene) -> Result<Self, SceneError> {
        scene.validate()?;
        let mut prisms = Vec::new();
        for (fp, y0, y1) in wall_boxes(&scene) {
            prisms.push(Prism::new(
                Part {
                    footprint: fp,
                    y0,
                    y1,
                    color: [220, 220, 215],
                    material: Material::Paint,
                },
                Surface::Wall,
            ));
        }
        for (i, o) in scene.objects.iter().enumerate() {
            let room = scene.rooms[o.room].kind;
            for part in shapes::parts(o, room) {
                prisms.push(Prism::new(part, Surface::Object(i as u32)));
            }
        }
        let prism_aabbs: Vec<Rect> = prisms.iter().map(|p| p.part.footprint.aabb()).collect();
        let bounds = scene.bounds().inflate(scene.wall_thickness + 0.1);

        // Room raster.
        let raster_w = (bounds.width() / ROOM_RASTER).ceil() as usize + 1;
        let raster_h = (bounds.depth() / ROOM_RASTER).ceil() as usize + 1;
        let mut room_raster = vec![u8::MAX; raster_w * raster_h];
        // Per room, the raster cells its rectangle may mark.
        let mut room_spans = Vec::with_capacity(scene.rooms.len());
        for (ri, room) in scene.rooms.iter().enumerate() {
            let r = room.rect();
            let x0 = ((r.min.x - bounds.min.x) / ROOM_RASTER).floor().max(0.0) as usize;
            let x1 = (((r.max.x - bounds.min.x) / ROOM_RASTER).ceil() as usize).min(raster_w);
            let z0 = ((r.min.y - bounds.min.y) / ROOM_RASTER).floor().max(0.0) as usize;
            let z1 = (((r.max.y - bounds.min.y) / ROOM_RASTER).ceil() as usize).min(raster_h);
            room_spans.push((x0..x1, z0..z1));
            for z in z0..z1 {
                for x in x0..x1 {
                    let p = Vec2::new(
                        bounds.min.x + (x as f32 + 0.5) * ROOM_RASTER,
                        bounds.min.y + (z as f32 + 0.5) * ROOM_RASTER,
                    );
                    if r.contains(p) {
                        room_raster[z * raster_w + x] = ri.min(254) as u8;
                    }
                }
            }
        }

        let room_cores = room_spans
            .into_iter()
            .enumerate()
            .map(|(ri, (xs, zs))| room_core(&room_raster, raster_w, ri, xs, zs))
            .collect();

        // Ray grid: cell -> prisms whose bounding box touches it (CSR layout).
        let grid_w = (bounds.width() / RAY_GRID).ceil() as usize + 1;
        let grid_h = (bounds.depth() / RAY_GRID).ceil() as usize + 1;
        let mut cells: Vec<Vec<u32>> = vec![Vec::new(); grid_w * grid_h];
        for (pi, a) in prism_aabbs.iter().enumerate() {
            let x0 =
                (((a.min.x - bounds.min.x) / RAY_GRID).floor().max(0.0) as usize).min(grid_w - 1);
            let x1 =
                (((a.max.x - bounds.min.x) / RAY_GRID).floor().max(0.0) as usize).min(grid_w - 1);
            let z0 =
                (((a.min.y - bounds.min.y) / RAY_GRID).floor().max(0.0) as usize).min(grid_h - 1);
            let z1 =
                (((a.max.y - bounds.min.y) / RAY_GRID).floor().max(0.0) as usize).min(grid_h - 1);
            for z in z0..=z1 {
                for x in x0..=x1 {
                    cells[z * grid_w + x].push(pi as u32);
                }
            }
        }
        let mut grid_start = Vec::with_capacity(cells.len() + 1);
        let mut grid_items = Vec::new();
        for c in &cells {
            grid_start.push(grid_items.len() as u32);
            grid_items.extend_from_slice(c);
        }
        grid_start.push(grid_items.len() as u32);

        // Semantic table: 0 void, then objects, then floor/wall/ceiling per room.
        let mut semantic = vec![SemanticInfo {
            kind: SemanticKind::Void,
            room: None,
            object: None,
        }];
        for (i, o) in scene.objects.iter().enumerate() {
            semantic.push(SemanticInfo {
                kind: SemanticKind::Object(o.category),
                room: Some(o.room as u16),
                object: Some(i as u32),
            });
        }
        for r in 0..scene.rooms.len() {
            for kind in [
                SemanticKind::Floor,
                SemanticKind::Wall,
                SemanticKind::Ceiling,
            ] {
                semantic.push(SemanticInfo {
                    kind,
                    room: Some(r as u16),
                    object: None,
                });
            }
        }
        let room_types = scene.rooms.iter().map(|r| r.kind).collect();
        Ok(Self {
            scene,
            prisms,
            prism_aabbs,
            bounds,
            room_raster,
            raster_w,
            raster_size: (raster_w as f32, raster_h as f32),
            room_cores,
            grid_w,
            grid_h,
            grid_start,
            grid_items,
            semantic,
            room_types,
        })
    }

    /// The room index at a floor point (raster lookup, 5 cm cells).
    #[inline]
    pub fn room_at(&self, p: Vec2) -> Option<usize> {
        self.room_at_cell(self.room_column(p.x)?, self.room_row(p.y)?)
    }

    /// [`Self::room_at`], quicker when `p` is likely in room `hint` (the room of a nearby point):
    /// a point inside the hint's core, a rectangle of raster cells that all hold it, is in it
    /// without a raster lookup. The renderer looks up every floor and ceiling pixel this way.
    #[inline]
    pub fn room_at_hinted(&self, p: Vec2, hint: usize) -> Option<usize> {
        let (u, v) = (self.raster_x(p.x), self.raster_z(p.y));
        if let Some(&[x0, x1, z0, z1]) = self.room_cores.get(hint)
            && u >= x0
            && u < x1
            && v >= z0
            && v < z1
        {
            return Some(hint);
        }
        self.room_at_cell(
            raster_index(u, self.raster_size.0)?,
            raster_index(v, self.raster_size.1)?,
        )
    }

    /// Floor coordinate `x` in raster cells from the raster's edge.
    #[inline]
    fn raster_x(&self, x: f32) -> f32 {
        (x - self.bounds.min.x) * (1.0 / ROOM_RASTER)
    }

    /// Floor coordinate `z` in raster cells from the raster's edge.
    #[inline]
    fn raster_z(&self, z: f32) -> f32 {
        (z - self.bounds.min.y) * (1.0 / ROOM_RASTER)
    }

    /// The room raster's column holding floor coordinate `x` (None outside the raster): with
    /// [`Self::room_row`] and [`Self::room_at_cell`], [`Self::room_at`] for a whole grid of points
    /// at the cost of one lookup each.
    #[inline]
    pub fn room_column(&self, x: f32) -> Option<usize> {
        raster_index(self.raster_x(x), self.raster_size.0)
    }

    /// The room raster's row holding floor coordinate `z` (the point's `y`).
    #[inline]
    pub fn room_row(&self, z: f32) -> Option<usize> {
        raster_index(self.raster_z(z), self.raster_size.1)
    }

    /// The room of raster cell (`column`, `row`), both from the functions above.
    #[inline]
    pub fn room_at_cell(&self, column: usize, row: usize) -> Option<usize> {
        let v = self.room_raster[row * self.raster_w + column];
        (v != u8::MAX).then_some(v as usize)
    }

    /// The type of room `r`.
    pub fn room_type(&self, r: usize) -> RoomType {
        self.room_types[r]
    }

    /// The semantic id of object `i`.
    pub fn object_semantic_id(&self, i: usize) -> u16 {
        (1 + i) as u16
    }

    /// The semantic id of a room's floor, wall or ceiling (`which` 0, 1, 2).
    #[inline]
    pub fn room_semantic_id(&self, room: usize, which: usize) -> u16 {
        (1 + self.scene.objects.len() + 3 * room + which) as u16
    }

    /// What a semantic id stands for (`None` for an id not in this scene).
    pub fn semantic_info(&self, id: u16) -> Option<SemanticInfo> {
        self.semantic.get(id as usize).copied()
    }

    /// Number of semantic ids (ids run from 0 to this minus one).
    pub fn semantic_count(&self) -> usize {
        self.semantic.len()
    }

    /// Walks the ray grid from `origin` along `dir` (ray parameter `s`, forward depth when `dir`
    /// has unit forward component), calling `visit(prism index, s_enter_cell)` for each prism
    /// listed in each cell, in cell order. `visit` returns false to stop. Prisms in several cells
    /// are reported once per cell; callers dedupe.
    #[inline]
    pub fn walk_ray(&self, origin: Vec2, dir: Vec2, mut visit: impl FnMut(u32, f32) -> bool) {
        let inv = 1.0 / RAY_GRID;
        let gx = (origin.x - self.bounds.min.x) * inv;
        let gz = (origin.y - self.bounds.min.y) * inv;
        let mut cx = floor_isize(gx);
        let mut cz = floor_isize(gz);
        let step_x: isize = if dir.x > 0.0 { 1 } else { -1 };
        let step_z: isize = if dir.y > 0.0 { 1 } else { -1 };
        let dx = dir.x * inv;
        let dz = dir.y * inv;
        let t_delta_x = if dx != 0.0 {
            (1.0 / dx).abs()
        } else {
            f32::INFINITY
        };
        let t_delta_z = if dz != 0.0 {
            (1.0 / dz).abs()
        } else {
            f32::INFINITY
        };
        let mut t_max_x = if dx > 0.0 {
            ((cx + 1) as f32 - gx) / dx
        } else if dx < 0.0 {
            (cx as f32 - gx) / dx
        } else {
            f32::INFINITY
        };
        let mut t_max_z = if dz > 0.0 {
            ((cz + 1) as f32 - gz) / dz
        } else if dz < 0.0 {
            (cz as f32 - gz) / dz
        } else {
            f32::INFINITY
        };
        let mut t_enter = 0.0f32;
        let (w, h) = (self.grid_w as isize, self.grid_h as isize);
        loop {
            if cx < 0 || cz < 0 || cx >= w || cz >= h {
                return;
            }
            let cell = (cz * w + cx) as usize;
            let (a, b) = (
                self.grid_start[cell] as usize,
                self.grid_start[cell + 1] as usize,
            );
            for &pi in &self.grid_items[a..b] {
                if !visit(pi, t_enter) {
                    return;
                }
            }
            if t_max_x < t_max_z {
                t_enter = t_max_x;
                t_max_x += t_delta_x;
                cx += step_x;
            } else {
                t_enter = t_max_z;
                t_max_z += t_delta_z;
                cz += step_z;
            }
            // Tell the visitor where the next cell starts (prism index u32::MAX), so it can stop.
            if !visit(u32::MAX, t_enter) {
                return;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::tests::two_rooms;

    #[test]
    fn hinted_room_lookup_is_the_raster_lookup() {
        use crate::generator::{SceneGenerator, Split};
        let g = SceneGenerator::new();
        let mut rng = crate::rng::Rng::new(9);
        for i in 0..6 {
            let geo = SceneGeometry::new(g.split_scene(Split::Val, i).unwrap()).unwrap();
            let rooms = geo.scene.rooms.len();
            // Every generated room has a core, so the renderer's shortcut is taken.
            for (ri, core) in geo.room_cores.iter().enumerate() {
                assert!(
                    core[0] < core[1] && core[2] < core[3],
                    "house {i} room {ri}"
                );
            }
            let b = geo.bounds.inflate(0.3);
            for _ in 0..20_000 {
                let p = Vec2::new(rng.range(b.min.x, b.max.x), rng.range(b.min.y, b.max.y));
                let hint = rng.below(rooms + 1);
                assert_eq!(
                    geo.room_at_hinted(p, hint),
                    geo.room_at(p),
                    "{p:?} hint {hint}"
                );
            }
            // Points on raster cell edges, where truncation decides.
            for x in (0..geo.raster_w).step_by(7) {
                let p = Vec2::new(
                    geo.bounds.min.x + x as f32 * ROOM_RASTER,
                    geo.bounds.center().y,
                );
                for hint in 0..rooms {
                    assert_eq!(geo.room_at_hinted(p, hint), geo.room_at(p), "{p:?}");
                }
            }
        }
    }

    #[test]
    fn walls_of_two_rooms_leave_a_door_gap_with_a_lintel() {
        let s = two_rooms();
        let walls = wall_boxes(&s);
        // Outer boundary: 2 long walls split at x=4 into 4, plus 2 end walls; shared wall: 2 + lintel.
        let full: Vec<_> = walls.iter().filter(|w| w.1 == 0.0).collect();
        let lintels: Vec<_> = walls.iter().filter(|w| w.1 > 0.0).collect();
        assert_eq!(lintels.len(), 1);
        assert!((lintels[0].1 - 2.1).abs() < 1e-6);
        assert_eq!(full.len(), 8, "{walls:?}");
        // The door centre is free of full-height walls.
        let door = Vec2::new(4.0, 1.5);
        assert!(full.iter().all(|w| !w.0.contains(door)));
        // A point on the shared wall away from the door is inside a wall.
        assert!(full.iter().any(|w| w.0.contains(Vec2::new(4.0, 0.5))));
    }

    #[test]
    fn room_raster_and_semantic_table() {
        let g = SceneGeometry::new(two_rooms()).unwrap();
        assert_eq!(g.room_at(Vec2::new(1.0, 1.0)), Some(0));
        assert_eq!(g.room_at(Vec2::new(6.0, 2.0)), Some(1));
        assert_eq!(g.room_at(Vec2::new(-5.0, 2.0)), None);
        let id = g.room_semantic_id(1, 1);
        let info = g.semantic_info(id).unwrap();
        assert_eq!(info.kind, SemanticKind::Wall);
        assert_eq!(info.room, Some(1));
        assert_eq!(g.semantic_info(0).unwrap().kind, SemanticKind::Void);
    }

    #[test]
    fn ray_walk_finds_the_far_wall() {
        let g = SceneGeometry::new(two_rooms()).unwrap();
        let mut best = f32::INFINITY;
        g.walk_ray(Vec2::new(1.0, 1.5), Vec2::new(-1.0, 0.0), |pi, _| {
            if pi != u32::MAX
                && let Some(h) =
                    g.prisms[pi as usize].ray(Vec2::new(1.0, 1.5), Vec2::new(-1.0, 0.0))
                && h.s_in > 0.0
            {
                best = best.min(h.s_in);
            }
            true
        });
        assert!((best - 0.95).abs() < 1e-4, "{best}");
    }
}
