//! The navigable area of a scene for one agent body, and geodesic distances on it.
//!
//! The area is a 5 cm grid whose cells are free when a disc of the agent's radius centred there
//! touches no obstacle lower than the agent and lies inside a room. Geodesic distance fields are
//! any-angle: a Dijkstra sweep over the grid in which every cell remembers an *anchor* it sees in a
//! straight line (a goal point, or a cell at an obstacle corner) with the anchor's own distance, so
//! distances follow straight segments between corners as the true shortest path does, rather than
//! the 8 grid directions (which would be up to 8% long).

use std::cell::RefCell;
use std::cmp::Reverse;
use std::collections::BinaryHeap;

use crate::geom::{Rect, Vec2, floor_isize};
use crate::geometry::SceneGeometry;

/// Grid cell size, metres.
pub const NAV_RES: f32 = 0.05;

/// Obstacles lower than this are stepped over (rugs, the lowest trims).
pub const STEP_HEIGHT: f32 = 0.02;

/// The navigable area for one body (radius, height).
#[derive(Debug, Clone)]
pub struct NavGrid {
    /// Agent radius it was built for.
    pub radius: f32,
    /// Agent height it was built for.
    pub height: f32,
    origin: Vec2,
    w: usize,
    h: usize,
    free: Vec<bool>,
    /// True when no cell on the grid's edge is free: a cell walk from a cell inside then meets a
    /// blocked cell before it could leave the grid (see [`Self::line_of_sight`]).
    edge_blocked: bool,
    /// Blocked cells in columns `0..x`, rows `0..z`, at `z * (w + 1) + x`: a summed-area table,
    /// so that a rectangle of cells is known free from four reads (see [`Self::line_of_sight`]).
    blocked_before: Vec<u32>,
    component: Vec<u32>,
    component_sizes: Vec<u32>,
}

impl NavGrid {
    /// Builds the area of `geo` for a body of `radius` and `height`.
    pub fn new(geo: &SceneGeometry, radius: f32, height: f32) -> Self {
        let b = geo.bounds;
        let w = (b.width() / NAV_RES).ceil() as usize + 1;
        let h = (b.depth() / NAV_RES).ceil() as usize + 1;
        let origin = b.min;
        let mut free = vec![false; w * h];
        for z in 0..h {
            for x in 0..w {
                let p = origin + Vec2::new((x as f32 + 0.5) * NAV_RES, (z as f32 + 0.5) * NAV_RES);
                free[z * w + x] = geo.room_at(p).is_some();
            }
        }
        for (prism, aabb) in geo.prisms.iter().zip(&geo.prism_aabbs) {
            if prism.part.y0 >= height || prism.part.y1 <= STEP_HEIGHT {
                continue;
            }
            let a = aabb.inflate(radius);
            let x0 = (((a.min.x - origin.x) / NAV_RES).floor().max(0.0) as usize).min(w - 1);
            let x1 = (((a.max.x - origin.x) / NAV_RES).ceil().max(0.0) as usize).min(w - 1);
            let z0 = (((a.min.y - origin.y) / NAV_RES).floor().max(0.0) as usize).min(h - 1);
            let z1 = (((a.max.y - origin.y) / NAV_RES).ceil().max(0.0) as usize).min(h - 1);
            for z in z0..=z1 {
                for x in x0..=x1 {
                    let i = z * w + x;
                    if free[i] {
                        let p = origin
                            + Vec2::new((x as f32 + 0.5) * NAV_RES, (z as f32 + 0.5) * NAV_RES);
                        if prism.part.footprint.distance(p) < radius {
                            free[i] = false;
                        }
                    }
                }
            }
        }
        let edge_blocked = edge_blocked(&free, w, h);
        let blocked_before = blocked_before(&free, w, h);
        let mut grid = Self {
            radius,
            height,
            origin,
            w,
            h,
            free,
            edge_blocked,
            blocked_before,
            component: Vec::new(),
            component_sizes: Vec::new(),
        };
        grid.label_components();
        grid
    }

    fn label_components(&mut self) {
        let n = self.w * self.h;
        self.component = vec![u32::MAX; n];
        self.component_sizes.clear();
        let mut stack = Vec::new();
        for start in 0..n {
            if !self.free[start] || self.component[start] != u32::MAX {
                continue;
            }
            let label = self.component_sizes.len() as u32;
            let mut size = 0u32;
            self.component[start] = label;
            stack.push(start);
            while let Some(c) = stack.pop() {
                size += 1;
                for nb in self.neighbors4(c) {
                    if self.free[nb] && self.component[nb] == u32::MAX {
                        self.component[nb] = label;
                        stack.push(nb);
                    }
                }
            }
            self.component_sizes.push(size);
        }
    }

    /// The 4-neighbours of cell `c` inside the grid; the iterator holds no borrow of the grid,
    /// so the caller may update it while walking them.
    fn neighbors4(&self, c: usize) -> impl Iterator<Item = usize> + use<> {
        let (x, z) = (c % self.w, c / self.w);
        let w = self.w;
        [
            (x > 0).then(|| c - 1),
            (x + 1 < self.w).then(|| c + 1),
            (z > 0).then(|| c - w),
            (z + 1 < self.h).then(|| c + w),
        ]
        .into_iter()
        .flatten()
    }

    /// Grid width and height in cells.
    pub fn dims(&self) -> (usize, usize) {
        (self.w, self.h)
    }

    /// World position of the centre of cell `i`.
    #[inline]
    pub fn cell_center(&self, i: usize) -> Vec2 {
        self.center_at(i % self.w, i / self.w)
    }

    /// World position of the centre of the cell in column `x`, row `z` (no division, for the
    /// sweep's inner loop).
    #[inline]
    fn center_at(&self, x: usize, z: usize) -> Vec2 {
        self.origin + Vec2::new((x as f32 + 0.5) * NAV_RES, (z as f32 + 0.5) * NAV_RES)
    }

    /// The cell containing `p`, if inside the grid.
    #[inline]
    pub fn cell_of(&self, p: Vec2) -> Option<usize> {
        Some(self.cell_at(self.column_of(p.x)?, self.row_of(p.y)?))
    }

    /// The index of the cell in `column`, `row` (both inside the grid).
    #[inline]
    pub fn cell_at(&self, column: usize, row: usize) -> usize {
        row * self.w + column
    }

    /// The grid column holding floor coordinate `x`, if inside the grid (with
    /// [`Self::row_of`], [`Self::cell_of`] for a whole grid of points at one lookup each).
    #[inline]
    pub fn column_of(&self, x: f32) -> Option<usize> {
        axis_cell((x - self.origin.x) / NAV_RES, self.w)
    }

    /// The grid row holding floor coordinate `z` (a point's `y`), if inside the grid.
    #[inline]
    pub fn row_of(&self, z: f32) -> Option<usize> {
        axis_cell((z - self.origin.y) / NAV_RES, self.h)
    }

    /// True when cell `i` is navigable.
    #[inline]
    pub fn is_free_cell(&self, i: usize) -> bool {
        self.free[i]
    }

    /// True when the point's cell is navigable.
    pub fn is_navigable(&self, p: Vec2) -> bool {
        self.cell_of(p).is_some_and(|i| self.free[i])
    }

    /// The connected component (island) of a navigable cell.
    pub fn component_of(&self, i: usize) -> Option<u32> {
        let c = self.component[i];
        (c != u32::MAX).then_some(c)
    }

    /// The largest island, the house's main navigable area.
    pub fn main_component(&self) -> Option<u32> {
        self.component_sizes
            .iter()
            .enumerate()
            .max_by_key(|(i, s)| (**s, std::cmp::Reverse(*i)))
            .map(|(i, _)| i as u32)
    }

    /// Area of an island, m².
    pub fn component_area(&self, c: u32) -> f32 {
        self.component_sizes
            .get(c as usize)
            .map_or(0.0, |s| *s as f32 * NAV_RES * NAV_RES)
    }

    /// All navigable cells of an island.
    pub fn cells_in(&self, c: u32) -> impl Iterator<Item = usize> + '_ {
        (0..self.free.len()).filter(move |&i| self.component[i] == c)
    }

    /// Navigable cell centres within `rect`, for sampling.
    pub fn free_cells_in_rect(&self, rect: &Rect) -> Vec<usize> {
        let mut out = Vec::new();
        let x0 =
            (((rect.min.x - self.origin.x) / NAV_RES).floor().max(0.0) as usize).min(self.w - 1);
        let x1 =
            (((rect.max.x - self.origin.x) / NAV_RES).ceil().max(0.0) as usize).min(self.w - 1);
        let z0 =
            (((rect.min.y - self.origin.y) / NAV_RES).floor().max(0.0) as usize).min(self.h - 1);
        let z1 =
            (((rect.max.y - self.origin.y) / NAV_RES).ceil().max(0.0) as usize).min(self.h - 1);
        for z in z0..=z1 {
            for x in x0..=x1 {
                let i = z * self.w + x;
                if self.free[i] && rect.contains(self.cell_center(i)) {
                    out.push(i);
                }
            }
        }
        out
    }

    /// The nearest navigable cell to `p` within `max_cells` cells (Chebyshev), if any.
    pub fn nearest_free(&self, p: Vec2, max_cells: usize) -> Option<usize> {
        let x = floor_isize((p.x - self.origin.x) / NAV_RES);
        let z = floor_isize((p.y - self.origin.y) / NAV_RES);
        let mut best: Option<(f32, usize)> = None;
        let m = max_cells as isize;
        for dz in -m..=m {
            for dx in -m..=m {
                let (cx, cz) = (x + dx, z + dz);
                if cx < 0 || cz < 0 || cx as usize >= self.w || cz as usize >= self.h {
                    continue;
                }
                let i = cz as usize * self.w + cx as usize;
                if self.free[i] {
                    let d = (self.cell_center(i) - p).length_squared();
                    if best.is_none_or(|(bd, _)| d < bd) {
                        best = Some((d, i));
                    }
                }
            }
        }
        best.map(|(_, i)| i)
    }

    #[inline]
    fn inside(&self, x: isize, z: isize) -> bool {
        x >= 0 && z >= 0 && (x as usize) < self.w && (z as usize) < self.h
    }

    /// True when the cells of columns `x0..=x1`, rows `z0..=z1` (inside the grid) are all free.
    #[inline]
    fn rect_free(&self, x0: usize, x1: usize, z0: usize, z1: usize) -> bool {
        let s = &self.blocked_before;
        let row = self.w + 1;
        let (top, bottom) = (z0 * row, (z1 + 1) * row);
        s[bottom + x1 + 1] + s[top + x0] == s[bottom + x0] + s[top + x1 + 1]
    }

    /// True when the straight segment `a`–`b` crosses only navigable cells (exact cell walk).
    pub fn line_of_sight(&self, a: Vec2, b: Vec2) -> bool {
        let (ga, gb, first, last, n) = self.walk_ends(a, b);
        self.box_sees(ga, gb, first, last, n) || self.walk(ga, gb, first, last, n)
    }

    /// The segment `a`–`b` in grid coordinates, its first and last cells, and the number of
    /// steps of the cell walk between them.
    #[inline(always)]
    fn walk_ends(&self, a: Vec2, b: Vec2) -> (Vec2, Vec2, (isize, isize), (isize, isize), usize) {
        let inv = 1.0 / NAV_RES;
        let ga = (a - self.origin) * inv;
        let gb = (b - self.origin) * inv;
        let (x, z) = (floor_isize(ga.x), floor_isize(ga.y));
        let (xe, ze) = (floor_isize(gb.x), floor_isize(gb.y));
        let n = (xe - x).unsigned_abs() + (ze - z).unsigned_abs();
        (ga, gb, (x, z), (xe, ze), n)
    }

    /// True when the box of cells spanned by the first cell `(x, z)` and the last `(xe, ze)` of
    /// the walk from grid point `ga` to `gb` (`n` steps) is all free and the walk cannot leave
    /// it, so that [`Self::walk`] would answer "seen".
    ///
    /// The walk moves from the first cell to the last one, a column or a row a step, so it stays
    /// in the box they span, unless rounding carries it past the last column or row. That takes
    /// an end within the walk's rounding of a cell corner: its times' error is under 1.2e-7 a
    /// step, 3.7e-5 in all, while an end BOX_END_MARGIN clear of its cell's sides puts the times
    /// it compares there at least 2 * 0.02 / 300 = 1.3e-4 apart. (Tested against a walk checking
    /// every cell.) A third of a sweep's walks end here: 14% off a whole field.
    #[inline(always)]
    fn box_sees(
        &self,
        ga: Vec2,
        gb: Vec2,
        (x, z): (isize, isize),
        (xe, ze): (isize, isize),
        n: usize,
    ) -> bool {
        // (An end that is NaN or infinite fails the margin test below.)
        let start_finite = ga.x.is_finite() && ga.y.is_finite();
        if !(start_finite && self.inside(x, z) && self.inside(xe, ze) && n <= BOX_WALK_MAX) {
            return false;
        }
        let margin = |v: f32| {
            let f = v - floor_isize(v) as f32;
            f.min(1.0 - f) >= BOX_END_MARGIN
        };
        let (x0, x1) = (x.min(xe) as usize, x.max(xe) as usize);
        let (z0, z1) = (z.min(ze) as usize, z.max(ze) as usize);
        margin(gb.x) && margin(gb.y) && self.rect_free(x0, x1, z0, z1)
    }

    /// The cell walk of [`Self::line_of_sight`] from grid point `ga` (in cell `(x, z)`) to `gb`
    /// (in cell `(xe, ze)`), `n` steps.
    fn walk(
        &self,
        ga: Vec2,
        gb: Vec2,
        (mut x, mut z): (isize, isize),
        (xe, ze): (isize, isize),
        n: usize,
    ) -> bool {
        let d = gb - ga;
        let sx: isize = if d.x > 0.0 { 1 } else { -1 };
        let sz: isize = if d.y > 0.0 { 1 } else { -1 };
        let tdx = if d.x != 0.0 {
            (1.0 / d.x).abs()
        } else {
            f32::INFINITY
        };
        let tdz = if d.y != 0.0 {
            (1.0 / d.y).abs()
        } else {
            f32::INFINITY
        };
        let mut tx = if d.x > 0.0 {
            ((x + 1) as f32 - ga.x) / d.x
        } else if d.x < 0.0 {
            (x as f32 - ga.x) / d.x
        } else {
            f32::INFINITY
        };
        let mut tz = if d.y > 0.0 {
            ((z + 1) as f32 - ga.y) / d.y
        } else if d.y < 0.0 {
            (z as f32 - ga.y) / d.y
        } else {
            f32::INFINITY
        };
        if !self.inside(x, z) {
            return false;
        }
        // With a blocked edge only the first cell can be outside: each step moves one cell, and
        // a walk stops at the first blocked one, before it could step off the grid.
        let check_every_cell = !self.edge_blocked;
        for _ in 0..=n {
            if (check_every_cell && !self.inside(x, z))
                || !self.free[z as usize * self.w + x as usize]
            {
                return false;
            }
            if x == xe && z == ze {
                return true;
            }
            if tx < tz {
                tx += tdx;
                x += sx;
            } else {
                tz += tdz;
                z += sz;
            }
        }
        true
    }
}

/// The longest walk (in steps) that [`NavGrid::line_of_sight`] may answer from its box.
const BOX_WALK_MAX: usize = 300;

/// How far (in cells) a segment's end must be from its cell's sides for the box answer.
const BOX_END_MARGIN: f32 = 0.02;

/// The summed-area table of the blocked cells of the `w`×`h` grid `free`.
fn blocked_before(free: &[bool], w: usize, h: usize) -> Vec<u32> {
    let row = w + 1;
    let mut s = vec![0u32; row * (h + 1)];
    for z in 0..h {
        let mut run = 0;
        for x in 0..w {
            run += u32::from(!free[z * w + x]);
            s[(z + 1) * row + x + 1] = s[z * row + x + 1] + run;
        }
    }
    s
}

/// True when no cell on the edge of the `w`×`h` grid `free` is free.
fn edge_blocked(free: &[bool], w: usize, h: usize) -> bool {
    (0..w).all(|x| !free[x] && !free[(h - 1) * w + x])
        && (0..h).all(|z| !free[z * w] && !free[z * w + w - 1])
}

/// The cell of grid coordinate `v` along an axis of `n` cells, if inside. No floor() (a libm
/// call here): for v >= 0 truncation is the floor, and v < 0 exactly when floor(v) < 0; NaN and
/// infinities come out as they did with floor() (NaN as cell 0).
#[inline]
fn axis_cell(v: f32, n: usize) -> Option<usize> {
    (v >= 0.0 || v.is_nan())
        .then_some(v as usize)
        .filter(|&c| c < n)
}

/// Geodesic distances from every navigable cell to the nearest of a set of goal points.
///
/// The sweep runs lazily: a query continues it only until the cells around the queried point are
/// settled. Dijkstra settles cells in the same order however far it runs, so every answer equals
/// that of the finished sweep, bit for bit, while an episode whose agent stays near its start
/// pays only for the part of the house nearer the goal than the agent. Queries take the grid the
/// field was built on.
#[derive(Debug, Clone)]
pub struct DistanceField {
    sweep: RefCell<Sweep>,
}

/// The state of a (possibly unfinished) any-angle Dijkstra sweep.
#[derive(Debug, Clone)]
struct Sweep {
    dist: Vec<f32>,
    anchor: Vec<u32>,
    anchors: Vec<(Vec2, f32)>,
    /// The anchor made of a settled cell itself, once some cell needed it.
    /// (Sparse: few cells become anchors, and an unfinished sweep keeps this.)
    cell_anchor: std::collections::HashMap<u32, u32>,
    closed: Vec<bool>,
    /// Min-heap (by `Reverse`) of tentative cells.
    heap: BinaryHeap<Reverse<Item>>,
    /// Islands holding a goal: cells of other islands are never reached.
    goal_components: Vec<u32>,
    done: bool,
}

/// A heap entry: a cell's tentative distance in the high 32 bits (non-negative floats order
/// as their bits do) and the cell's index in the low ones, so that one integer comparison
/// orders by distance and breaks ties by index, for determinism.
#[derive(PartialEq, Eq, PartialOrd, Ord, Clone, Copy, Debug)]
struct Item(u64);

impl Item {
    fn new(d: f32, c: usize) -> Self {
        debug_assert!(d >= 0.0 && c <= u32::MAX as usize);
        Item((u64::from(d.to_bits()) << 32) | c as u64)
    }

    fn distance(self) -> f32 {
        f32::from_bits((self.0 >> 32) as u32)
    }

    fn cell(self) -> usize {
        (self.0 & u64::from(u32::MAX)) as usize
    }
}

const NEIGHBORS8: [(isize, isize); 8] = [
    (-1, 0),
    (1, 0),
    (0, -1),
    (0, 1),
    (-1, -1),
    (1, -1),
    (-1, 1),
    (1, 1),
];

/// How far around a queried point (in cells, Chebyshev) [`Sweep::best`] looks.
const QUERY_REACH: isize = 2;

impl DistanceField {
    /// The field of `grid` to the nearest of `goals`. Goals off the navigable area snap to the
    /// nearest navigable cell within 0.5 m; goals further off are ignored. Nothing beyond the
    /// goals' own cells is computed until a query needs it.
    pub fn new(grid: &NavGrid, goals: &[Vec2]) -> Self {
        let n = grid.w * grid.h;
        let mut sweep = Sweep {
            dist: vec![f32::INFINITY; n],
            anchor: vec![u32::MAX; n],
            anchors: Vec::new(),
            cell_anchor: std::collections::HashMap::new(),
            closed: vec![false; n],
            heap: BinaryHeap::new(),
            goal_components: Vec::new(),
            done: false,
        };
        for &g in goals {
            let Some(c) = grid
                .cell_of(g)
                .filter(|&c| grid.free[c])
                .or_else(|| grid.nearest_free(g, 10))
            else {
                continue;
            };
            let gp = if grid.free[grid.cell_of(g).unwrap_or(c)] {
                g
            } else {
                grid.cell_center(c)
            };
            let ai = sweep.anchors.len() as u32;
            sweep.anchors.push((gp, 0.0));
            let d = (grid.cell_center(c) - gp).length();
            if d < sweep.dist[c] {
                sweep.dist[c] = d;
                sweep.anchor[c] = ai;
                sweep.heap.push(Reverse(Item::new(d, c)));
            }
            if let Some(k) = grid.component_of(c)
                && !sweep.goal_components.contains(&k)
            {
                sweep.goal_components.push(k);
            }
        }
        Self {
            sweep: RefCell::new(sweep),
        }
    }

    /// Runs the sweep to the end, as a query far from the goals would.
    pub fn complete(&self, grid: &NavGrid) {
        let mut s = self.sweep.borrow_mut();
        while s.advance(grid) {}
    }

    /// Geodesic distance from `p` to the nearest goal (infinite when unreachable or off the area).
    pub fn distance(&self, grid: &NavGrid, p: Vec2) -> f32 {
        // Without a bound the sweep runs as far as the point needs.
        self.distance_within(grid, p, f32::INFINITY)
    }

    /// The geodesic distance from `p` when it is at most `max`, otherwise some value above `max`
    /// (possibly infinite); the sweep stops short of the cells farther than `max` +
    /// [`BOUND_SLACK`], so a far point costs no more than a near one. Never below what
    /// [`Self::distance`] gives (it reads a subset of the same settled cells); equal to it, bit
    /// for bit, when that is at most `max` and the sweep settled no cell more than the slack
    /// below cells already settled, which is not proven (see [`BOUND_SLACK`]) but held on every
    /// query tested. Later queries of the field answer as on a fresh one.
    pub fn distance_within(&self, grid: &NavGrid, p: Vec2, max: f32) -> f32 {
        let mut s = self.sweep.borrow_mut();
        s.settle_around_within(grid, p, max + BOUND_SLACK);
        s.best(grid, p, f32::INFINITY)
            .map_or(f32::INFINITY, |(d, _)| d)
    }

    /// The shortest path from `from` to the nearest goal: `from`, the obstacle corners it bends
    /// at, and the goal. Empty when the goal cannot be reached. Each point is the anchor the
    /// previous one sees; anchors' distances fall strictly, so the walk ends.
    pub fn shortest_path(&self, grid: &NavGrid, from: Vec2) -> Vec<Vec2> {
        let mut s = self.sweep.borrow_mut();
        s.settle_around(grid, from);
        let Some((_, mut a)) = s.best(grid, from, f32::INFINITY) else {
            return Vec::new();
        };
        let mut path = vec![from];
        for _ in 0..s.anchors.len() + 1 {
            let (pos, d) = s.anchors[a as usize];
            path.push(pos);
            if d <= 0.0 {
                break;
            }
            // The next anchor: the best one seen from here that is strictly nearer the goal.
            s.settle_around(grid, pos);
            match s.best(grid, pos, d) {
                Some((_, next)) => a = next,
                None => break,
            }
        }
        path
    }
}

/// How far past a bound [`DistanceField::distance_within`] sweeps (metres). The cell a point's
/// distance comes from lies within 0.18 m of it, so its own distance is at most the point's plus
/// 0.18 m, and a sweep that settles cells in order of distance has settled it. The rest is for
/// cells settled out of order: a cell whose line of sight is hidden takes a closed neighbour's
/// view, diagonal ones included, and can settle well below the cells before it where two blocked
/// cells pinch a diagonal. No such case is known to reach a metre; with 0.18 m alone, 10,800
/// queries in 12 val houses all gave the whole sweep's answers.
pub const BOUND_SLACK: f32 = 1.0;

impl Sweep {
    /// Continues the sweep until every cell [`best`](Self::best) reads for `p` is settled (or
    /// can never be).
    fn settle_around(&mut self, grid: &NavGrid, p: Vec2) {
        self.settle_around_within(grid, p, f32::INFINITY);
    }

    /// As [`Self::settle_around`], but stopping once the next cell is farther than `limit`.
    fn settle_around_within(&mut self, grid: &NavGrid, p: Vec2, limit: f32) {
        if self.done {
            return;
        }
        let x = floor_isize((p.x - grid.origin.x) / NAV_RES);
        let z = floor_isize((p.y - grid.origin.y) / NAV_RES);
        for cz in z - QUERY_REACH..=z + QUERY_REACH {
            for cx in x - QUERY_REACH..=x + QUERY_REACH {
                if !grid.inside(cx, cz) {
                    continue;
                }
                let i = cz as usize * grid.w + cx as usize;
                let reachable = grid.free[i]
                    && grid
                        .component_of(i)
                        .is_some_and(|k| self.goal_components.contains(&k));
                if !reachable {
                    continue;
                }
                while !self.closed[i] {
                    if self.heap.peek().is_some_and(|top| top.0.distance() > limit)
                        || !self.advance(grid)
                    {
                        return;
                    }
                }
            }
        }
    }

    /// Settles the next cell of the sweep; false once the sweep has ended.
    fn advance(&mut self, grid: &NavGrid) -> bool {
        if self.done {
            return false;
        }
        let w = grid.w as isize;
        loop {
            let Some(Reverse(item)) = self.heap.pop() else {
                self.finish();
                return false;
            };
            let (d, c) = (item.distance(), item.cell());
            if self.closed[c] || d > self.dist[c] {
                continue;
            }
            // One division per settled cell; neighbours' centres come from their coordinates.
            let (cx, cz) = ((c % grid.w) as isize, (c / grid.w) as isize);
            let pc = grid.center_at(cx as usize, cz as usize);
            let (ax, ad) = self.anchors[self.anchor[c] as usize];
            if !grid.line_of_sight(pc, ax) {
                // The optimistic anchor is hidden: take the best closed neighbour's view instead.
                let mut best = (f32::INFINITY, u32::MAX);
                for (dx, dz) in NEIGHBORS8 {
                    let (nx, nz) = (cx + dx, cz + dz);
                    if !grid.inside(nx, nz) {
                        continue;
                    }
                    let nb = (nz * w + nx) as usize;
                    if !self.closed[nb] {
                        continue;
                    }
                    let (nax, nad) = self.anchors[self.anchor[nb] as usize];
                    let via = nad + (pc - nax).length();
                    if via < best.0 && grid.line_of_sight(pc, nax) {
                        best = (via, self.anchor[nb]);
                    }
                    let nc = grid.center_at(nx as usize, nz as usize);
                    let direct = self.dist[nb] + (pc - nc).length();
                    if direct < best.0 {
                        let next = self.anchors.len() as u32;
                        let a = *self.cell_anchor.entry(nb as u32).or_insert(next);
                        if a == next {
                            self.anchors.push((nc, self.dist[nb]));
                        }
                        best = (direct, a);
                    }
                }
                if best.1 == u32::MAX {
                    continue;
                }
                self.dist[c] = best.0;
                self.anchor[c] = best.1;
                if self
                    .heap
                    .peek()
                    .is_some_and(|top| top.0.distance() < best.0)
                {
                    self.heap.push(Reverse(Item::new(best.0, c)));
                    continue;
                }
            } else {
                self.dist[c] = ad + (pc - ax).length();
            }
            self.closed[c] = true;
            let (a_pos, a_d) = self.anchors[self.anchor[c] as usize];
            for (dx, dz) in NEIGHBORS8 {
                let (nx, nz) = (cx + dx, cz + dz);
                if !grid.inside(nx, nz) {
                    continue;
                }
                let nb = (nz * w + nx) as usize;
                if !grid.free[nb] || self.closed[nb] {
                    continue;
                }
                // Diagonal moves may not cut a blocked corner.
                if dx != 0 && dz != 0 {
                    let side1 = (cz * w + nx) as usize;
                    let side2 = (nz * w + cx) as usize;
                    if !grid.free[side1] || !grid.free[side2] {
                        continue;
                    }
                }
                let cand = a_d + (grid.center_at(nx as usize, nz as usize) - a_pos).length();
                if cand < self.dist[nb] {
                    self.dist[nb] = cand;
                    self.anchor[nb] = self.anchor[c];
                    self.heap.push(Reverse(Item::new(cand, nb)));
                }
            }
            return true;
        }
    }

    /// Ends the sweep (cells it never settled are unreachable, and `best` reads settled cells
    /// only); the bookkeeping is freed.
    fn finish(&mut self) {
        self.done = true;
        self.cell_anchor = std::collections::HashMap::new();
        self.heap = BinaryHeap::new();
    }

    /// The best (distance, anchor) for `p` among the anchors of the settled cells around it
    /// whose own distance is below `below`.
    fn best(&self, grid: &NavGrid, p: Vec2, below: f32) -> Option<(f32, u32)> {
        let x = floor_isize((p.x - grid.origin.x) / NAV_RES);
        let z = floor_isize((p.y - grid.origin.y) / NAV_RES);
        let mut best: Option<(f32, u32)> = None;
        // A body touching an obstacle can stand in a cell whose centre is blocked: then trust the
        // neighbours (and look one ring further) instead of asking them to see the point.
        let centre_free = grid.cell_of(p).is_some_and(|c| grid.free[c]);
        let reach: isize = if centre_free { 1 } else { QUERY_REACH };
        for dz in -reach..=reach {
            for dx in -reach..=reach {
                let (cx, cz) = (x + dx, z + dz);
                if !grid.inside(cx, cz) {
                    continue;
                }
                let i = cz as usize * grid.w + cx as usize;
                let a = self.anchor[i];
                // Unsettled cells' anchors are provisional (and, once the sweep ends, unreachable).
                if a == u32::MAX || !self.closed[i] {
                    continue;
                }
                let (ap, ad) = self.anchors[a as usize];
                if ad >= below {
                    continue;
                }
                let d = ad + (p - ap).length();
                // The centre cell is trusted; neighbours only when they see p.
                if (!centre_free
                    || (dx == 0 && dz == 0)
                    || grid.line_of_sight(grid.cell_center(i), p))
                    && best.is_none_or(|(bd, _)| d < bd)
                {
                    best = Some((d, a));
                }
            }
        }
        best
    }
}

/// The first room without navigable cells in the main area, for the widest agent.
pub fn unreachable_room(geo: &SceneGeometry) -> Option<usize> {
    let nav = NavGrid::new(geo, 0.18, 0.88);
    let main = nav.main_component();
    (0..geo.scene.rooms.len()).find(|&r| {
        let inner = geo.scene.rooms[r].rect().inflate(-0.2);
        !nav.free_cells_in_rect(&inner)
            .iter()
            .any(|&c| nav.component_of(c) == main)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::material::Material;
    use crate::room::RoomType;
    use crate::scene::{Door, FreeWall, Room, Scene};
    use std::f32::consts::PI;

    fn room(min: [f32; 2], max: [f32; 2]) -> Room {
        Room {
            kind: RoomType::LivingRoom,
            min,
            max,
            floor: Material::Wood,
            floor_color: [150, 110, 70],
            wall: Material::Paint,
            wall_color: [230, 230, 220],
        }
    }

    fn scene(rooms: Vec<Room>, doors: Vec<Door>, free_walls: Vec<FreeWall>) -> SceneGeometry {
        SceneGeometry::new(Scene {
            id: "test/nav".into(),
            format: crate::scene::SCENE_FORMAT_VERSION,
            generator_version: 0,
            wall_height: 2.6,
            wall_thickness: 0.1,
            door_height: 2.1,
            rooms,
            doors,
            free_walls,
            objects: vec![],
        })
        .unwrap()
    }

    fn rel_err(got: f32, want: f32) -> f32 {
        (got - want).abs() / want
    }

    #[test]
    fn open_floor_is_euclidean() {
        let g = scene(vec![room([0.0, 0.0], [10.0, 8.0])], vec![], vec![]);
        let nav = NavGrid::new(&g, 0.1, 1.5);
        let goal = Vec2::new(1.3, 1.1);
        let f = DistanceField::new(&nav, &[goal]);
        for p in [
            Vec2::new(8.7, 6.9),
            Vec2::new(1.3, 7.0),
            Vec2::new(9.0, 1.2),
            Vec2::new(5.55, 3.33),
        ] {
            let want = (p - goal).length();
            let got = f.distance(&nav, p);
            assert!(rel_err(got, want) < 0.01, "{p:?}: {got} vs {want}");
        }
    }

    /// A 10×8 room with a free-standing wall from (5, 0) to (5, 6).
    fn wall_end_scene() -> SceneGeometry {
        scene(
            vec![room([0.0, 0.0], [10.0, 8.0])],
            vec![],
            vec![FreeWall {
                from: [5.0, 0.0],
                to: [5.0, 6.0],
            }],
        )
    }

    /// In [`wall_end_scene`], the path from (2, 3) to (8, 3) rounds the wall end at (5, 6), kept
    /// `r + t/2` away from it.
    #[test]
    fn around_a_wall_end_within_one_percent() {
        let g = wall_end_scene();
        let r = 0.1;
        let nav = NavGrid::new(&g, r, 1.5);
        let (a, b) = (Vec2::new(2.0, 3.0), Vec2::new(8.0, 3.0));
        let f = DistanceField::new(&nav, &[b]);
        let got = f.distance(&nav, a);
        // Exact: tangents to the circle of radius rho = r + t/2 around the wall's end cap, which is
        // a square end; its corners (4.95, 6) and (5.05, 6) each carry a quarter circle of radius r.
        // Shortest path: tangent from a to the circle around (4.95, 6), arc, straight 0.1 across the
        // cap top, arc, tangent to b.
        let c1 = Vec2::new(4.95, 6.0);
        let c2 = Vec2::new(5.05, 6.0);
        let tangent = |p: Vec2, c: Vec2| ((p - c).length_squared() - r * r).sqrt();
        let l1 = tangent(a, c1);
        let l2 = tangent(b, c2);
        // Angle turned at each corner: between the tangent direction and horizontal.
        let ang = |p: Vec2, c: Vec2| {
            let d = c - p;
            let alpha = d.y.atan2(d.x.abs()); // elevation of the centre
            let beta = (r / d.length()).asin();
            alpha + beta // tangent direction elevation
        };
        let arc = r * (ang(a, c1) + ang(b, c2));
        let want = l1 + l2 + arc + (c2.x - c1.x);
        assert!(rel_err(got, want) < 0.01, "{got} vs exact {want}");
        assert!(got > (b - a).length() + 1.0);
        let _ = PI;
    }

    #[test]
    fn through_a_doorway_within_one_percent() {
        let g = scene(
            vec![room([0.0, 0.0], [4.0, 4.0]), room([4.0, 0.0], [8.0, 4.0])],
            vec![Door {
                center: [4.0, 3.0],
                width: 0.9,
            }],
            vec![],
        );
        for r in [0.1f32, 0.18] {
            let nav = NavGrid::new(&g, r, 0.88);
            let (a, b) = (Vec2::new(1.0, 1.0), Vec2::new(7.0, 1.0));
            let f = DistanceField::new(&nav, &[b]);
            let got = f.distance(&nav, a);
            // The door jambs are wall ends at z = 2.55 (door from 2.55 to 3.45), x from 3.95 to 4.05;
            // the path passes the jamb corners (3.95, 2.55) and (4.05, 2.55) at distance r.
            let c1 = Vec2::new(3.95, 2.55);
            let c2 = Vec2::new(4.05, 2.55);
            let tangent = |p: Vec2, c: Vec2| ((p - c).length_squared() - r * r).sqrt();
            let ang = |p: Vec2, c: Vec2| {
                let d = c - p;
                d.y.atan2(d.x.abs()) + (r / d.length()).asin()
            };
            let want = tangent(a, c1) + tangent(b, c2) + r * (ang(a, c1) + ang(b, c2)) + 0.1;
            assert!(
                rel_err(got, want) < 0.01,
                "radius {r}: {got} vs exact {want}"
            );
            assert!(
                nav.is_navigable(Vec2::new(4.0, 3.0)),
                "the doorway is passable at radius {r}"
            );
        }
    }

    #[test]
    fn shortest_path_bends_at_the_wall_end_and_matches_the_distance() {
        let g = wall_end_scene();
        let nav = NavGrid::new(&g, 0.1, 1.5);
        let (a, b) = (Vec2::new(2.0, 3.0), Vec2::new(8.0, 3.0));
        let f = DistanceField::new(&nav, &[b]);
        let path = f.shortest_path(&nav, a);
        assert_eq!(path.first(), Some(&a));
        assert_eq!(path.last(), Some(&b));
        let len: f32 = path.windows(2).map(|w| (w[1] - w[0]).length()).sum();
        assert!(
            rel_err(len, f.distance(&nav, a)) < 1e-3,
            "{len} vs {}",
            f.distance(&nav, a)
        );
        // It goes over the wall's end, never through the wall.
        assert!(path.iter().any(|p| p.y > 6.0));
        for p in &path {
            assert!(nav.is_navigable(*p), "{p:?} is off the navigable area");
        }
        let unreachable = DistanceField::new(&nav, &[Vec2::new(-30.0, 3.0)]);
        assert!(unreachable.shortest_path(&nav, a).is_empty());
    }

    #[test]
    fn unreachable_is_infinite() {
        // Two rooms, no door.
        let g = scene(
            vec![room([0.0, 0.0], [4.0, 4.0]), room([4.0, 0.0], [8.0, 4.0])],
            vec![],
            vec![],
        );
        let nav = NavGrid::new(&g, 0.1, 1.5);
        let f = DistanceField::new(&nav, &[Vec2::new(6.0, 2.0)]);
        assert!(f.distance(&nav, Vec2::new(2.0, 2.0)).is_infinite());
        assert!(f.distance(&nav, Vec2::new(6.5, 2.0)).is_finite());
        assert!(f.distance(&nav, Vec2::new(-20.0, 2.0)).is_infinite());
        let main = nav.main_component().unwrap();
        assert!(nav.component_area(main) > 10.0);
    }

    #[test]
    fn walls_keep_the_radius_clear() {
        let g = scene(vec![room([0.0, 0.0], [4.0, 4.0])], vec![], vec![]);
        let nav = NavGrid::new(&g, 0.18, 0.88);
        // Wall inner face at 0.05: centres closer than 0.23 are blocked.
        assert!(!nav.is_navigable(Vec2::new(0.2, 2.0)));
        assert!(nav.is_navigable(Vec2::new(0.3, 2.0)));
        assert!(nav.line_of_sight(Vec2::new(1.0, 1.0), Vec2::new(3.0, 3.0)));
        assert!(!nav.line_of_sight(Vec2::new(1.0, 1.0), Vec2::new(-1.0, 1.0)));
    }

    /// A generated house's grid and some navigable points in it.
    fn house() -> (NavGrid, Vec<Vec2>) {
        use crate::generator::{SceneGenerator, Split};
        let scene = SceneGenerator::new().split_scene(Split::Val, 3).unwrap();
        let nav = NavGrid::new(&SceneGeometry::new(scene).unwrap(), 0.18, 0.88);
        let main = nav.main_component().unwrap();
        let cells: Vec<usize> = nav.cells_in(main).collect();
        let mut rng = crate::rng::Rng::new(7);
        let jitter =
            |rng: &mut crate::rng::Rng| Vec2::new(rng.range(-0.02, 0.02), rng.range(-0.02, 0.02));
        let points = (0..60)
            .map(|_| nav.cell_center(cells[rng.below(cells.len())]) + jitter(&mut rng))
            .collect();
        (nav, points)
    }

    /// What [`NavGrid::line_of_sight`] must answer: the plain cell walk on `checked`, a grid
    /// that checks every cell against its edges, without the box.
    fn walk_every_cell(checked: &NavGrid, a: Vec2, b: Vec2) -> bool {
        assert!(!checked.edge_blocked);
        let (ga, gb, first, last, n) = checked.walk_ends(a, b);
        checked.walk(ga, gb, first, last, n)
    }

    #[test]
    fn line_of_sight_answers_as_the_walk_of_every_cell() {
        let (nav, points) = house();
        assert!(nav.edge_blocked, "a generated house's grid edge is blocked");
        // The same grid without the blocked-edge shortcut.
        let mut checked = nav.clone();
        checked.edge_blocked = false;
        let (w, h) = nav.dims();
        let extent = Vec2::new(w as f32, h as f32) * NAV_RES;
        let free: Vec<usize> = (0..w * h).filter(|&i| nav.free[i]).collect();
        let mut rng = crate::rng::Rng::new(11);
        // Navigable points, free and any cell centres (the sweep's walks join these), points on
        // cell boundaries (as ObjectNav's view points are) and near cell corners (where the box
        // answer must give way to the walk), and points anywhere, off the grid too.
        let pick = |rng: &mut crate::rng::Rng| -> Vec2 {
            match rng.below(6) {
                0 => points[rng.below(points.len())],
                1 => nav.cell_center(nav.cell_at(rng.below(w), rng.below(h))),
                2 => nav.cell_center(free[rng.below(free.len())]),
                3 => {
                    let (x, z) = (rng.below(w + 1) as f32, rng.below(h + 1) as f32);
                    nav.origin + Vec2::new(x, z) * NAV_RES
                }
                4 => {
                    let c = nav.cell_center(free[rng.below(free.len())]);
                    let off = |rng: &mut crate::rng::Rng| {
                        [-0.5, 0.5][rng.below(2)] * NAV_RES + rng.range(-0.03, 0.03) * NAV_RES
                    };
                    c + Vec2::new(off(rng), off(rng))
                }
                _ => {
                    let x = rng.range(-1.0, extent.x + 1.0);
                    nav.origin + Vec2::new(x, rng.range(-1.0, extent.y + 1.0))
                }
            }
        };
        let (mut seen, mut hidden, mut boxed) = (0, 0, 0);
        for _ in 0..40_000 {
            let a = pick(&mut rng);
            // Exact diagonals pass through cell corners, where the walk's tie-break decides.
            let b = if rng.below(3) == 0 {
                let k = rng.below(60) as f32 * NAV_RES;
                let (sx, sz) = ([-1.0, 1.0][rng.below(2)], [-1.0, 1.0][rng.below(2)]);
                a + Vec2::new(sx * k, sz * k)
            } else {
                pick(&mut rng)
            };
            let want = walk_every_cell(&checked, a, b);
            assert_eq!(nav.line_of_sight(a, b), want, "{a:?} to {b:?}");
            assert_eq!(
                checked.line_of_sight(a, b),
                want,
                "{a:?} to {b:?}, edges checked"
            );
            if want {
                seen += 1;
            } else {
                hidden += 1;
            }
            // Whether the box answered.
            let (ga, gb, first, last, n) = nav.walk_ends(a, b);
            boxed += usize::from(nav.box_sees(ga, gb, first, last, n));
        }
        // Every kind of answer occurs often enough for the comparison to mean something.
        assert!(
            seen > 2_000 && hidden > 2_000 && boxed > 2_000,
            "{seen} seen, {hidden} hidden, {boxed} in free boxes"
        );
        // Long walks (100 to 300 steps, the box's longest) between free cell centres and grid
        // corners nudged by a rounding-sized offset, as near a corner as an end gets, where the
        // margin must leave the answer to the walk.
        for _ in 0..5_000 {
            let a = nav.cell_center(free[rng.below(free.len())]);
            let k = (100 + rng.below(100)) as f32 * NAV_RES;
            let (sx, sz) = ([-1.0, 1.0][rng.below(2)], [-1.0, 1.0][rng.below(2)]);
            let corner = {
                let c = a + Vec2::new(sx * k, sz * k * rng.range(0.3, 1.0)) - nav.origin;
                let snap = |v: f32| (v / NAV_RES).round() * NAV_RES;
                nav.origin + Vec2::new(snap(c.x), snap(c.y))
            };
            let nudge = NAV_RES * [0.0, 1e-4, -1e-4, 1e-3][rng.below(4)];
            let b = corner + Vec2::new(nudge, -nudge);
            assert_eq!(
                nav.line_of_sight(a, b),
                walk_every_cell(&checked, a, b),
                "{a:?} to {b:?}"
            );
        }
        // A free cell on the edge makes every cell of a walk checked.
        let mut open = nav.clone();
        open.free[w / 2] = true;
        assert!(!edge_blocked(&open.free, w, h));
    }

    #[test]
    fn the_summed_area_table_counts_blocked_cells() {
        let (nav, _) = house();
        let (w, h) = nav.dims();
        let mut rng = crate::rng::Rng::new(5);
        let mut free_boxes = 0;
        for _ in 0..2_000 {
            let (xa, xb) = (rng.below(w), rng.below(w));
            let (za, zb) = (rng.below(h), rng.below(h));
            let (x0, x1, z0, z1) = (xa.min(xb), xa.max(xb), za.min(zb), za.max(zb));
            // Small boxes too, so that some are free.
            let (x1, z1) = if rng.below(2) == 0 {
                (x1.min(x0 + 3), z1.min(z0 + 3))
            } else {
                (x1, z1)
            };
            let want = (z0..=z1).all(|z| (x0..=x1).all(|x| nav.free[z * w + x]));
            assert_eq!(
                nav.rect_free(x0, x1, z0, z1),
                want,
                "{x0}..={x1} x {z0}..={z1}"
            );
            free_boxes += usize::from(want);
        }
        assert!(free_boxes > 100, "{free_boxes} free boxes");
    }

    #[test]
    fn lazy_queries_equal_the_finished_sweep_bit_for_bit() {
        let (nav, points) = house();
        let goal = points[0];
        let lazy = DistanceField::new(&nav, &[goal]);
        let finished = DistanceField::new(&nav, &[goal]);
        finished.complete(&nav);
        assert!(finished.sweep.borrow().done && !lazy.sweep.borrow().done);
        // Near points first, as an agent's queries come, then the rest.
        let mut order = points[1..].to_vec();
        order.sort_by(|a, b| (*a - goal).length().total_cmp(&(*b - goal).length()));
        for p in order
            .iter()
            .chain(&[Vec2::new(-50.0, 0.0), Vec2::new(0.0, 1e4)])
        {
            assert_eq!(
                lazy.distance(&nav, *p).to_bits(),
                finished.distance(&nav, *p).to_bits(),
                "{p:?}"
            );
            assert_eq!(
                lazy.shortest_path(&nav, *p),
                finished.shortest_path(&nav, *p)
            );
        }
        // A field stopped at a bound answers later queries as a fresh one does.
        let bounded = DistanceField::new(&nav, &[goal]);
        let far = *order.last().expect("points");
        let within = bounded.distance_within(&nav, far, 0.5);
        assert!(within > 0.5 && finished.distance(&nav, far) > 0.5);
        for p in order.iter().rev() {
            assert_eq!(
                bounded.distance(&nav, *p).to_bits(),
                finished.distance(&nav, *p).to_bits(),
                "{p:?} after a bounded query"
            );
        }
        let near = order[0];
        let fresh = DistanceField::new(&nav, &[goal]);
        fresh.distance(&nav, near);
        let settled = fresh.sweep.borrow().closed.iter().filter(|c| **c).count();
        let all = finished
            .sweep
            .borrow()
            .closed
            .iter()
            .filter(|c| **c)
            .count();
        assert!(
            settled < all,
            "a near query settles part of the house: {settled} of {all}"
        );
    }
}
