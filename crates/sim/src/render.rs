//! The exact column renderer. Every surface in a zson house is a face of a vertical prism with a
//! flat top, and the camera is level, so each image column is a vertical plane through the camera:
//! one 2-D ray per column finds every prism the column sees, and each prism covers whole row spans
//! (front face, then top or bottom face). RGB, depth and semantic ids come from the same hit, so
//! the three agree pixel for pixel.

use std::marker::PhantomData;

use crate::config::CameraSpec;
use crate::geom::{Vec2, heading_forward};
use crate::geometry::{SceneGeometry, Surface};
use crate::material::{Material, TILE};

/// Nearest depth drawn, metres (Habitat's default min_depth is 0).
pub const NEAR: f32 = 0.01;

/// Which images to produce.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Outputs {
    /// Colour, u8 RGB.
    pub rgb: bool,
    /// Depth along the optical axis, metres.
    pub depth: bool,
    /// Semantic ids (see [`SceneGeometry::semantic_info`]).
    pub semantic: bool,
}

impl Outputs {
    /// All three.
    pub const ALL: Outputs = Outputs {
        rgb: true,
        depth: true,
        semantic: true,
    };
    /// Colour only.
    pub const RGB: Outputs = Outputs {
        rgb: true,
        depth: false,
        semantic: false,
    };
    /// Semantic ids only.
    pub const SEMANTIC: Outputs = Outputs {
        rgb: false,
        depth: false,
        semantic: true,
    };
    /// None.
    pub const NONE: Outputs = Outputs {
        rgb: false,
        depth: false,
        semantic: false,
    };

    /// The outputs either asks for.
    pub const fn union(self, other: Outputs) -> Outputs {
        Outputs {
            rgb: self.rgb || other.rgb,
            depth: self.depth || other.depth,
            semantic: self.semantic || other.semantic,
        }
    }
}

/// A rendered view. Images are row-major, row 0 at the top. Buffers of outputs not asked for are
/// empty.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Frame {
    /// Width, pixels.
    pub width: usize,
    /// Height, pixels.
    pub height: usize,
    /// RGB, 3 bytes a pixel.
    pub rgb: Vec<u8>,
    /// Depth, metres (infinite where nothing is seen).
    pub depth: Vec<f32>,
    /// Semantic id a pixel.
    pub semantic: Vec<u16>,
}

impl Frame {
    /// For each semantic id present, the fraction of the image it covers, in id order.
    pub fn coverage(&self) -> Vec<(u16, f32)> {
        // Counted by runs of one id (an object spans many pixels of a row): a count a pixel
        // waits on the previous pixel's store to the same bin.
        let mut counts: Vec<u32> = Vec::new();
        let mut add = |id: u16, run: u32| {
            let i = usize::from(id);
            if i >= counts.len() {
                counts.resize(i + 1, 0);
            }
            counts[i] += run;
        };
        let mut pixels = self.semantic.iter().copied();
        if let Some(first) = pixels.next() {
            let (mut id, mut run) = (first, 1u32);
            for next in pixels {
                if next == id {
                    run += 1;
                } else {
                    add(id, run);
                    (id, run) = (next, 1);
                }
            }
            add(id, run);
        }
        let n = self.semantic.len().max(1) as f32;
        counts
            .iter()
            .enumerate()
            .filter(|(_, c)| **c > 0)
            .map(|(i, c)| (i as u16, *c as f32 / n))
            .collect()
    }
}

/// The four goal images of an ImageNav goal: views from the goal position at the goal heading and
/// at 90°, 180° and 270° from it (ZSON's augmentation of image goals).
pub fn goal_views(
    geo: &SceneGeometry,
    cam: &CameraSpec,
    position: Vec2,
    heading: f32,
    outputs: Outputs,
) -> [Frame; 4] {
    let mut r = Renderer::new();
    std::array::from_fn(|k| {
        let mut f = Frame::default();
        r.render(
            geo,
            cam,
            position,
            heading + k as f32 * std::f32::consts::FRAC_PI_2,
            outputs,
            &mut f,
        );
        f
    })
}

/// Per-column working memory, reused between frames.
#[derive(Debug, Default, Clone)]
pub struct Renderer {
    seen: Vec<u32>,
    stamp: u32,
    hits: Vec<Hit>,
    /// The frame's depth, column-major (column c is `depth[c·h..(c + 1)·h]`).
    depth: Vec<f32>,
    row_k: Vec<f32>,
    plane_s: Vec<f32>,
    plane_lit: Vec<u32>,
    /// Per room: floor colour, texture tile and texels per metre (looked up once a frame, not
    /// once a pixel).
    floors: Vec<([u8; 3], &'static [u8; TILE * TILE], f32)>,
    /// Per row: the ceiling's colour.
    ceiling_rgb: Vec<[u8; 3]>,
    /// The column's front-face row spans, `[top, bot)`.
    spans: Vec<(usize, usize)>,
    /// The column's rows outside every front-face span.
    gaps: Vec<std::ops::Range<usize>>,
}

#[derive(Debug, Clone, Copy)]
struct Hit {
    s_in: f32,
    s_out: f32,
    prism: u32,
    normal: Vec2,
    u: f32,
}

const LIGHT: Vec2 = Vec2::new(0.6, 0.8);

/// Brightness as 8.8 fixed point (256 = 1.0).
#[inline]
fn fixed(f: f32) -> u32 {
    (f * 256.0).clamp(0.0, 65535.0) as u32
}

#[inline]
fn fog(s: f32) -> f32 {
    1.0 / (1.0 + 0.035 * s)
}

/// A colour at a brightness, c · lit per channel (lit capped at 1.0 = 256), ready for
/// [`shaded`]: a span of one face shades once, not once a pixel.
#[inline]
fn shade(base: [u8; 3], lit: u32) -> [u32; 3] {
    let lit = lit.min(256);
    base.map(|c| u32::from(c) * lit)
}

/// A shaded colour × texel, all integers: (c · lit · t) >> 16.
#[inline]
fn shaded(shade: [u32; 3], t: u8) -> [u8; 3] {
    // lit <= 256, so 255 · 256 · 255 >> 16 < 256: no clamp needed. Each product is under 2²⁴,
    // so red and green share one 64-bit multiply, 32 bits apart.
    let t = u64::from(t);
    let rg = (u64::from(shade[0]) | u64::from(shade[1]) << 32) * t;
    [
        (rg >> 16) as u8,
        (rg >> 48) as u8,
        ((u64::from(shade[2]) * t) >> 16) as u8,
    ]
}

/// The first image row at or after row coordinate `v`: ⌈v⌉, at least 0 (NaN too), and `h`
/// (no row) for anything past the last. In integers, without libm's `ceilf` or a saturating
/// float-to-usize conversion, both costly on a baseline x86-64 build.
#[inline]
fn first_row(v: f32, h: usize) -> usize {
    if v >= h as f32 {
        h
    } else if v > 0.0 {
        // 0 < v < h: the conversion truncates, which is ⌊v⌋.
        let t = v as i32;
        (if (t as f32) < v { t + 1 } else { t }) as usize
    } else {
        0
    }
}

/// The last image row at or before row coordinate `v`: ⌊v⌋, at most `h − 1`; none when it is
/// negative (or `v` is NaN).
#[inline]
fn last_row(v: f32, h: usize) -> Option<usize> {
    if v >= h as f32 {
        h.checked_sub(1)
    } else if v >= 0.0 {
        // 0 ≤ v < h: truncation is the floor.
        Some(v as i32 as usize)
    } else {
        None
    }
}

/// Stores a pixel's three bytes one by one (stored as one `[u8; 3]`, they are first packed into a
/// register, which costs more).
///
/// # Safety
/// `p` points at three writable bytes.
#[inline(always)]
unsafe fn put_bytes(p: *mut u8, rgb: [u8; 3]) {
    // SAFETY: the caller's.
    unsafe {
        *p = rgb[0];
        *p.add(1) = rgb[1];
        *p.add(2) = rgb[2];
    }
}

/// `out[r·w + c] = src[c·h + r]` for an image `w` wide and `h` high stored column-major in `src`,
/// in 8 × 8 blocks, so that reads and writes both stay within a few cache lines.
fn transpose(src: &[f32], h: usize, w: usize, out: &mut [f32]) {
    const B: usize = 8;
    let mut block = [[0f32; B]; B];
    for c0 in (0..w).step_by(B) {
        for r0 in (0..h).step_by(B) {
            if c0 + B <= w && r0 + B <= h {
                for (k, column) in block.iter_mut().enumerate() {
                    column.copy_from_slice(&src[(c0 + k) * h + r0..][..B]);
                }
                for j in 0..B {
                    let row = &mut out[(r0 + j) * w + c0..][..B];
                    for (o, column) in row.iter_mut().zip(&block) {
                        *o = column[j];
                    }
                }
            } else {
                // The edges of an image whose sides are not multiples of 8.
                for c in c0..(c0 + B).min(w) {
                    for r in r0..(r0 + B).min(h) {
                        out[r * w + c] = src[c * h + r];
                    }
                }
            }
        }
    }
}

/// The camera of one frame, for the column loop.
#[derive(Debug, Clone, Copy)]
struct View {
    pos: Vec2,
    fwd: Vec2,
    right: Vec2,
    f: f32,
    cx: f32,
    cy: f32,
    cam_h: f32,
}

impl View {
    /// Camera `cam` standing at floor point `pos`, looking along `heading`.
    fn new(cam: &CameraSpec, pos: Vec2, heading: f32) -> Self {
        let fwd = heading_forward(heading);
        let (cx, cy) = cam.principal();
        Self {
            pos,
            fwd,
            // The camera's +x, (cos θ, −sin θ).
            right: Vec2::new(-fwd.y, fwd.x),
            f: cam.focal(),
            cx,
            cy,
            cam_h: cam.mount_height,
        }
    }
}

/// Where one image column's colour and semantic ids go in a frame's row-major images (if asked
/// for: `RGB`, `SEM`): row r of the column is element `col + r·w`. The bounds are checked once,
/// when the column is made, so that the per-pixel loops write without a check each (the checks
/// and their index arithmetic were a sixth of the renderer's instructions). Depth goes through
/// [`Renderer::depth`] instead.
struct ColumnOut<'a, const RGB: bool, const SEM: bool> {
    rgb: *mut u8,
    sem: *mut u16,
    w: usize,
    h: usize,
    _frame: PhantomData<&'a mut Frame>,
}

impl<'a, const RGB: bool, const SEM: bool> ColumnOut<'a, RGB, SEM> {
    /// Column `col` of `frame`, whose buffers hold exactly the outputs asked for.
    fn new(frame: &'a mut Frame, col: usize) -> Self {
        let (w, h) = (frame.width, frame.height);
        let n = w * h;
        assert!(col < w, "column {col} outside a frame {w} wide");
        assert_eq!(frame.rgb.len(), if RGB { 3 * n } else { 0 });
        assert_eq!(frame.semantic.len(), if SEM { n } else { 0 });
        // `wrapping_add`: the buffers of outputs not asked for are empty and never written.
        Self {
            rgb: frame.rgb.as_mut_ptr().wrapping_add(3 * col),
            sem: frame.semantic.as_mut_ptr().wrapping_add(col),
            w,
            h,
            _frame: PhantomData,
        }
    }

    /// Writes row `r`'s colour and semantic id (those asked for).
    ///
    /// # Safety
    /// `r < h`, the frame's height.
    #[inline(always)]
    unsafe fn put_surface(&mut self, r: usize, rgb: [u8; 3], sem: u16) {
        debug_assert!(r < self.h);
        // SAFETY: the caller's r < h.
        unsafe { self.put_at(r * self.w, rgb, sem) };
    }

    /// [`Self::put_surface`] for row `i / w`, given `i = r·w` (the span loop steps it).
    ///
    /// # Safety
    /// `i = r·w` for a row `r < h`.
    #[inline(always)]
    unsafe fn put_at(&mut self, i: usize, rgb: [u8; 3], sem: u16) {
        debug_assert!(i.is_multiple_of(self.w) && i / self.w < self.h);
        // SAFETY: `col < w` and `r < h`, so `col + r·w < w·h`, the length of every buffer asked
        // for (checked in `new`).
        unsafe {
            if RGB {
                put_bytes(self.rgb.add(3 * i), rgb);
            }
            if SEM {
                *self.sem.add(i) = sem;
            }
        }
    }

    /// Draws a front face's rows `top..top + depth.len()` at distance `s`, where it is nearer
    /// than `depth` (the column's depth so far, which it updates): texel row `a − r·b` of texel
    /// column `iu` (see [`Material::texel`]), shaded, and semantic id `sem`. Not inlined: on its
    /// own the loop keeps everything in registers.
    #[inline(never)]
    #[allow(clippy::too_many_arguments)]
    fn front_span(
        &mut self,
        depth: &mut [f32],
        top: usize,
        s: f32,
        (a, b): (f32, f32),
        tile: &[u8; TILE * TILE],
        iu: usize,
        shade: [u32; 3],
        sem: u16,
    ) {
        assert!(top + depth.len() <= self.h);
        let w = self.w;
        // r·w, stepped rather than multiplied.
        let mut i = top * w;
        // Rows as u32: the same f32 as from usize, in one instruction.
        for (r, d) in (top as u32..).zip(depth) {
            if s < *d {
                *d = s;
                let rgb = if RGB {
                    shaded(shade, tile[Material::texel(a - r as f32 * b) * TILE + iu])
                } else {
                    [0; 3]
                };
                // SAFETY: i = r·w and r < top + depth.len() <= h.
                unsafe { self.put_at(i, rgb, sem) };
            }
            i += w;
        }
    }
}

impl Renderer {
    /// A renderer with empty scratch buffers.
    pub fn new() -> Self {
        Self::default()
    }

    /// Renders the view from floor point `pos` with heading `heading` into `frame`.
    pub fn render(
        &mut self,
        geo: &SceneGeometry,
        cam: &CameraSpec,
        pos: Vec2,
        heading: f32,
        outputs: Outputs,
        frame: &mut Frame,
    ) {
        let (w, h) = (cam.width, cam.height);
        frame.width = w;
        frame.height = h;
        let n = w * h;
        // Every pixel of each output asked for is written below, so a frame of the same size is
        // not cleared first.
        frame.rgb.resize(if outputs.rgb { n * 3 } else { 0 }, 0);
        frame.depth.resize(if outputs.depth { n } else { 0 }, 0.0);
        frame
            .semantic
            .resize(if outputs.semantic { n } else { 0 }, 0);
        if self.seen.len() != geo.prisms.len() {
            self.seen = vec![0; geo.prisms.len()];
            self.stamp = 0;
        }
        let view = View::new(cam, pos, heading);
        let (f, cy, cam_h) = (view.f, view.cy, view.cam_h);
        let ceil_h = geo.scene.wall_height;
        // Per row: the ray's vertical slope (row centre − cy) / f (positive looks down), and where it
        // meets the floor or ceiling with that plane's brightness.
        self.row_k.clear();
        self.row_k.extend((0..h).map(|r| (r as f32 + 0.5 - cy) / f));
        self.plane_s.clear();
        self.plane_lit.clear();
        for &k in &self.row_k {
            let (s, lit) = if k > 0.0 {
                (cam_h / k, 0.9)
            } else if k < 0.0 {
                ((cam_h - ceil_h) / k, 0.8)
            } else {
                (f32::INFINITY, 0.0)
            };
            self.plane_s.push(s);
            self.plane_lit.push(fixed(lit * fog(s)));
        }
        self.depth.clear();
        self.depth.resize(w * h, f32::INFINITY);

        self.floors.clear();
        self.floors.extend(geo.scene.rooms.iter().map(|room| {
            let (tile, tpm) = room.floor.texture();
            (room.floor_color, tile, tpm)
        }));
        // One copy of the column loop per set of outputs, so that the per-pixel loops carry no
        // test of what to write.
        match (outputs.rgb, outputs.depth, outputs.semantic) {
            (true, true, true) => self.draw::<true, true, true>(geo, &view, frame),
            (true, false, false) => self.draw::<true, false, false>(geo, &view, frame),
            (true, true, false) => self.draw::<true, true, false>(geo, &view, frame),
            (true, false, true) => self.draw::<true, false, true>(geo, &view, frame),
            (false, true, true) => self.draw::<false, true, true>(geo, &view, frame),
            (false, true, false) => self.draw::<false, true, false>(geo, &view, frame),
            (false, false, true) => self.draw::<false, false, true>(geo, &view, frame),
            (false, false, false) => self.draw::<false, false, false>(geo, &view, frame),
        }
    }

    /// The column loop: for each image column, the prisms its ray crosses (nearest first, each a
    /// front-face span and a top or bottom span), then the floor and ceiling where no prism is.
    fn draw<const RGB: bool, const DEPTH: bool, const SEM: bool>(
        &mut self,
        geo: &SceneGeometry,
        view: &View,
        frame: &mut Frame,
    ) {
        let (w, h) = (frame.width, frame.height);
        let View {
            pos,
            fwd,
            right,
            f,
            cx,
            cy,
            cam_h,
        } = *view;
        // The ceiling is plain (a uniform tile), so its colour depends on the row alone.
        let ceiling_color = [236u8, 234, 228];
        let ceiling_texel = Material::Plain.tile()[0];
        self.ceiling_rgb.clear();
        self.ceiling_rgb.extend(
            self.plane_lit
                .iter()
                .map(|&lit| shaded(shade(ceiling_color, lit), ceiling_texel)),
        );
        let floor_ids = (geo.room_semantic_id(0, 0), geo.room_semantic_id(0, 2));
        // Row 0's vertical slope, as the texel rows of front faces use it.
        let row0_k = (0.5 - cy) / f;
        for col in 0..w {
            let k = (col as f32 + 0.5 - cx) / f;
            let dir = fwd + right * k;
            self.trace_column(geo, pos, dir);
            // The depth goes to a column-major image, turned row-major at the end: written
            // down a row-major column, its rows (a multiple of 4 KiB apart every 8 rows at 128
            // wide) fall into a few cache sets and evict each other.
            let col_depth = &mut self.depth[col * h..(col + 1) * h];
            let mut out = ColumnOut::<RGB, SEM>::new(frame, col);

            // Prisms.
            for hit in &self.hits {
                let prism = &geo.prisms[hit.prism as usize];
                let part = &prism.part;
                let s_a = hit.s_in.max(NEAR);
                let (base, mat, sem) = match prism.surface {
                    Surface::Object(i) => (
                        part.color,
                        part.material,
                        geo.object_semantic_id(i as usize),
                    ),
                    Surface::Wall => {
                        let p = pos + dir * s_a + hit.normal * 0.01;
                        match geo.room_at(p) {
                            Some(r) => {
                                let room = &geo.scene.rooms[r];
                                (room.wall_color, room.wall, geo.room_semantic_id(r, 1))
                            }
                            None => ([200, 200, 200], Material::Paint, 0),
                        }
                    }
                };
                let (tile, tpm) = mat.texture();
                // Front face: rows whose ray meets the face between y0 and y1.
                if hit.s_in >= NEAR {
                    let s = hit.s_in;
                    let top = first_row(cy - f * (part.y1 - cam_h) / s - 0.5, h);
                    let bot = last_row(cy - f * (part.y0 - cam_h) / s - 0.5, h);
                    if let Some(bot) = bot
                        && bot >= top
                    {
                        let shade =
                            shade(base, fixed((0.72 + 0.28 * hit.normal.dot(LIGHT)) * fog(s)));
                        // The face's texel column is fixed; its texel row is linear in the image
                        // row: tv(r) = a − r·b.
                        let iu = Material::texel(hit.u * tpm);
                        let a = (cam_h - row0_k * s) * tpm;
                        let b = s / f * tpm;
                        self.spans.push((top, bot + 1));
                        out.front_span(
                            &mut col_depth[top..=bot],
                            top,
                            s,
                            (a, b),
                            tile,
                            iu,
                            shade,
                            sem,
                        );
                    }
                }
                // Top face (seen from above) or bottom face (seen from below).
                let (plane, lit) = if part.y1 < cam_h {
                    (part.y1, 1.0)
                } else if part.y0 > cam_h {
                    (part.y0, 0.62)
                } else {
                    continue;
                };
                let dh = cam_h - plane; // > 0: below the camera
                let r_near = cy + f * dh / s_a - 0.5;
                let r_far = cy + f * dh / hit.s_out - 0.5;
                let (lo, hi) = if dh > 0.0 {
                    (first_row(r_far, h), last_row(r_near, h))
                } else {
                    (first_row(r_near, h), last_row(r_far, h))
                };
                let Some(hi) = hi else {
                    continue;
                };
                if lo > hi {
                    continue;
                }
                let rows = col_depth[lo..=hi].iter_mut().zip(&self.row_k[lo..=hi]);
                for (r, (d, &kr)) in (lo..).zip(rows) {
                    if kr * dh <= 0.0 {
                        continue;
                    }
                    let s = dh / kr;
                    if s >= *d || s < s_a - 1e-4 || s > hit.s_out + 1e-4 {
                        continue;
                    }
                    *d = s;
                    let rgb = if RGB {
                        let p = pos + dir * s;
                        let t = Material::sample_texels(tile, p.x * tpm, p.y * tpm);
                        shaded(shade(base, fixed(lit * fog(s))), t)
                    } else {
                        [0; 3]
                    };
                    // SAFETY: r <= hi < h.
                    unsafe { out.put_surface(r, rgb, sem) };
                }
            }

            // Floor and ceiling fill what no prism covered; what sees nothing (outside the house)
            // is black, id 0, infinitely far.
            let (row_k, plane_s) = (&self.row_k[..h], &self.plane_s[..h]);
            let (plane_lit, ceiling_rgb) = (&self.plane_lit[..h], &self.ceiling_rgb[..h]);
            // Neighbouring pixels are mostly in one room: each lookup starts from the last one's.
            let mut hint = 0;
            // Rows of a front face are all drawn (by it or by something nearer), so only the
            // rows between front faces are visited.
            self.spans.sort_unstable();
            self.gaps.clear();
            let mut next = 0;
            for &(a, b) in &self.spans {
                if a > next {
                    self.gaps.push(next..a);
                }
                next = next.max(b);
            }
            self.gaps.push(next..h);
            self.spans.clear();
            for r in self.gaps.iter().flat_map(Clone::clone) {
                let d = col_depth[r];
                if d.is_finite() {
                    // A top face's pixel, written already.
                    continue;
                }
                let s = plane_s[r];
                let p = pos + dir * s;
                let room = if s.is_finite() {
                    geo.room_at_hinted(p, hint)
                } else {
                    None
                };
                let (rgb, z, id) = match room {
                    None => ([0; 3], f32::INFINITY, 0),
                    // Room ids run floor, wall, ceiling: 3 a room.
                    Some(ri) if row_k[r] > 0.0 => {
                        hint = ri;
                        let rgb = if RGB {
                            let (base, tile, tpm) = self.floors[ri];
                            let t = Material::sample_texels(tile, p.x * tpm, p.y * tpm);
                            shaded(shade(base, plane_lit[r]), t)
                        } else {
                            [0; 3]
                        };
                        (rgb, s, floor_ids.0 + 3 * ri as u16)
                    }
                    Some(ri) => {
                        hint = ri;
                        (ceiling_rgb[r], s, floor_ids.1 + 3 * ri as u16)
                    }
                };
                col_depth[r] = z;
                // SAFETY: r < col_depth.len() = h.
                unsafe { out.put_surface(r, rgb, id) };
            }
        }
        if DEPTH {
            transpose(&self.depth, h, w, &mut frame.depth);
        }
    }

    /// Collects the prisms a column's ray crosses, up to the first full-height wall.
    fn trace_column(&mut self, geo: &SceneGeometry, pos: Vec2, dir: Vec2) {
        self.hits.clear();
        self.stamp = self.stamp.wrapping_add(1);
        if self.stamp == 0 {
            self.seen.fill(0);
            self.stamp = 1;
        }
        let stamp = self.stamp;
        let seen = &mut self.seen;
        let hits = &mut self.hits;
        let ceil_h = geo.scene.wall_height;
        let mut s_block = f32::INFINITY;
        geo.walk_ray(pos, dir, |pi, s_cell| {
            if pi == u32::MAX {
                return s_cell < s_block;
            }
            let slot = &mut seen[pi as usize];
            if *slot == stamp {
                return true;
            }
            *slot = stamp;
            let prism = &geo.prisms[pi as usize];
            if let Some(h) = prism.ray(pos, dir)
                && h.s_out > NEAR
                && h.s_in < s_block
            {
                if prism.part.y0 <= 0.0 && prism.part.y1 >= ceil_h && h.s_in >= NEAR {
                    s_block = h.s_in;
                }
                hits.push(Hit {
                    s_in: h.s_in,
                    s_out: h.s_out,
                    prism: pi,
                    normal: h.normal,
                    u: h.u,
                });
            }
            true
        });
        // Nearest first: fewer depth-test overwrites. The walk finds prisms nearly in order and
        // a column has a few, so an insertion sort beats the library's.
        for i in 1..hits.len() {
            let h = hits[i];
            let mut j = i;
            while j > 0 && hits[j - 1].s_in.total_cmp(&h.s_in).is_gt() {
                hits[j] = hits[j - 1];
                j -= 1;
            }
            hits[j] = h;
        }
        hits.retain(|x| x.s_in <= s_block);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn coverage_counts_every_pixel_of_every_id_in_runs_and_alone() {
        let frame = Frame {
            width: 7,
            height: 1,
            semantic: vec![3, 3, 0, 5, 5, 5, 3],
            ..Frame::default()
        };
        let got = frame.coverage();
        let want = [(0u16, 1.0 / 7.0), (3, 3.0 / 7.0), (5, 3.0 / 7.0)];
        assert_eq!(got.len(), want.len(), "{got:?}");
        for ((id, f), (wid, wf)) in got.iter().zip(want) {
            assert_eq!(*id, wid);
            assert!((f - wf).abs() < 1e-6, "{id}: {f} vs {wf}");
        }
        assert!(Frame::default().coverage().is_empty());
    }
    use crate::config::AgentConfig;
    use crate::generator::{SceneGenerator, Split};
    use crate::geometry::SemanticKind;
    use crate::nav::NavGrid;
    use crate::scene::tests::two_rooms;

    fn frame_at(geo: &SceneGeometry, cam: &CameraSpec, p: Vec2, heading: f32) -> Frame {
        let mut f = Frame::default();
        Renderer::new().render(geo, cam, p, heading, Outputs::ALL, &mut f);
        f
    }

    #[test]
    fn depth_matches_the_wall_distance_and_floor_geometry() {
        let geo = SceneGeometry::new(two_rooms()).unwrap();
        let cam = AgentConfig::A.camera;
        // Standing at (2, 1.5) looking along -z: the wall face is at z = 0.05, 1.45 m ahead.
        let f = frame_at(&geo, &cam, Vec2::new(2.0, 1.5), 0.0);
        let mid = 64 * 128 + 64;
        assert!((f.depth[mid] - 1.45).abs() < 1e-3, "{}", f.depth[mid]);
        let info = geo.semantic_info(f.semantic[mid]).unwrap();
        assert_eq!((info.kind, info.room), (SemanticKind::Wall, Some(0)));
        // The bottom row sees the floor at depth h / k.
        let r = 127;
        let k = (r as f32 + 0.5 - 64.0) / 64.0;
        let floor_depth = 1.25 / k;
        let i = r * 128 + 64;
        assert!((f.depth[i] - floor_depth).abs() < 1e-3);
        assert_eq!(
            geo.semantic_info(f.semantic[i]).unwrap().kind,
            SemanticKind::Floor
        );
        // The top row sees the ceiling.
        assert_eq!(
            geo.semantic_info(f.semantic[64]).unwrap().kind,
            SemanticKind::Ceiling
        );
    }

    #[test]
    fn rgb_depth_and_semantic_agree_pixel_for_pixel() {
        let s = SceneGenerator::new().split_scene(Split::Val, 0).unwrap();
        let geo = SceneGeometry::new(s).unwrap();
        let nav = NavGrid::new(&geo, 0.18, 0.88);
        let main = nav.main_component().unwrap();
        let cells: Vec<usize> = nav.cells_in(main).step_by(997).take(12).collect();
        let mut saw_object = false;
        for (n, &c) in cells.iter().enumerate() {
            let p = nav.cell_center(c);
            let f = frame_at(&geo, &AgentConfig::B.camera, p, n as f32 * 0.7);
            let rgb_only = {
                let mut g = Frame::default();
                Renderer::new().render(
                    &geo,
                    &AgentConfig::B.camera,
                    p,
                    n as f32 * 0.7,
                    Outputs::RGB,
                    &mut g,
                );
                g
            };
            assert_eq!(
                f.rgb, rgb_only.rgb,
                "RGB must not depend on which other outputs are drawn"
            );
            for i in 0..f.semantic.len() {
                let id = f.semantic[i];
                let d = f.depth[i];
                // Every pixel inside the house sees something at a finite depth, and its id is known.
                assert!(geo.semantic_info(id).is_some());
                if id != 0 {
                    assert!(d.is_finite() && d > 0.0, "pixel {i}: id {id} at depth {d}");
                }
                if matches!(
                    geo.semantic_info(id).map(|x| x.kind),
                    Some(SemanticKind::Object(_))
                ) {
                    saw_object = true;
                }
            }
            let cov: f32 = f.coverage().iter().map(|(_, x)| x).sum();
            assert!((cov - 1.0).abs() < 1e-4);
        }
        assert!(saw_object, "no furniture seen from 12 places");
    }

    #[test]
    fn goal_views_turn_a_quarter_each() {
        let geo = SceneGeometry::new(two_rooms()).unwrap();
        let cam = AgentConfig::A.camera;
        let views = goal_views(&geo, &cam, Vec2::new(2.0, 1.5), 0.0, Outputs::ALL);
        // Along -z the wall is 1.45 m away; turned left 90° (along -x) 1.95 m; at 270° (along +x)
        // the view passes the door at x = 4 and meets the kitchen's far wall, 5.95 m away.
        let mid = 64 * 128 + 64;
        assert!((views[0].depth[mid] - 1.45).abs() < 1e-3);
        assert!(
            (views[2].depth[mid] - 1.45).abs() < 1e-3,
            "facing +z: wall at z = 2.95"
        );
        assert!(
            (views[1].depth[mid] - 1.95).abs() < 1e-3,
            "{}",
            views[1].depth[mid]
        );
        assert!(
            (views[3].depth[mid] - 5.95).abs() < 1e-3,
            "{}",
            views[3].depth[mid]
        );
    }

    #[test]
    fn same_frames_whatever_the_thread() {
        let s = SceneGenerator::new().split_scene(Split::Val, 5).unwrap();
        let geo = std::sync::Arc::new(SceneGeometry::new(s).unwrap());
        let p = geo.scene.rooms[0].rect().center();
        let here = frame_at(&geo, &AgentConfig::A.camera, p, 0.3);
        let handles: Vec<_> = (0..3)
            .map(|_| {
                let geo = geo.clone();
                std::thread::spawn(move || frame_at(&geo, &AgentConfig::A.camera, p, 0.3))
            })
            .collect();
        for h in handles {
            assert_eq!(h.join().unwrap(), here);
        }
    }

    #[test]
    fn row_bounds_are_ceil_and_floor_clamped_to_the_image() {
        let h = 128;
        let mut rng = crate::rng::Rng::new(3);
        let mut vs: Vec<f32> = vec![
            -1e30, -129.0, -1.0, -0.5, -0.0, 0.0, 0.25, 1.0, 126.5, 127.0, 127.5, 128.0, 128.5,
            1e30,
        ];
        vs.extend((0..20_000).map(|_| rng.range(-200.0, 300.0)));
        for v in vs {
            // What the spans used before: float ceil and floor, then casts.
            assert_eq!(first_row(v, h), (v.ceil().max(0.0) as usize).min(h), "{v}");
            let floor = v.floor();
            let want = (floor >= 0.0).then(|| (floor as usize).min(h - 1));
            assert_eq!(last_row(v, h), want, "{v}");
        }
        assert_eq!(first_row(f32::NAN, h), 0);
        assert_eq!(last_row(f32::NAN, h), None);
        assert_eq!(first_row(f32::INFINITY, h), h);
        assert_eq!(last_row(f32::INFINITY, h), Some(h - 1));
    }

    #[test]
    fn each_set_of_outputs_draws_the_same_pixels_as_all_three() {
        // The column loop is compiled once per set of outputs: each copy must agree with the
        // full one, at a size that is not a multiple of the depth transpose's 8 × 8 blocks too.
        let s = SceneGenerator::new().split_scene(Split::Val, 2).unwrap();
        let geo = SceneGeometry::new(s).unwrap();
        let nav = NavGrid::new(&geo, 0.18, 0.88);
        let cells: Vec<usize> = nav.cells_in(nav.main_component().unwrap()).collect();
        let odd = CameraSpec {
            width: 37,
            height: 29,
            ..AgentConfig::A.camera
        };
        let mut r = Renderer::new();
        for cam in [AgentConfig::A.camera, odd] {
            for (i, &c) in cells.iter().step_by(cells.len() / 5).enumerate() {
                let (p, heading) = (nav.cell_center(c), i as f32 * 1.3);
                let mut all = Frame::default();
                r.render(&geo, &cam, p, heading, Outputs::ALL, &mut all);
                assert_eq!(all.depth.len(), cam.width * cam.height);
                for bits in 0..8u8 {
                    let outputs = Outputs {
                        rgb: bits & 1 != 0,
                        depth: bits & 2 != 0,
                        semantic: bits & 4 != 0,
                    };
                    // A frame reused from a bigger render: nothing of it may leak through.
                    let mut f = all.clone();
                    f.rgb.fill(7);
                    f.depth.fill(-1.0);
                    f.semantic.fill(9_999);
                    r.render(&geo, &cam, p, heading, outputs, &mut f);
                    let pick = |on: bool, v: &[u8]| if on { v.to_vec() } else { Vec::new() };
                    assert_eq!(f.rgb, pick(outputs.rgb, &all.rgb), "{outputs:?}");
                    assert_eq!(
                        f.semantic.len(),
                        if outputs.semantic {
                            all.semantic.len()
                        } else {
                            0
                        }
                    );
                    if outputs.semantic {
                        assert_eq!(f.semantic, all.semantic, "{outputs:?}");
                    }
                    if outputs.depth {
                        assert_eq!(f.depth, all.depth, "{outputs:?}");
                    } else {
                        assert!(f.depth.is_empty());
                    }
                }
            }
        }
    }

    #[test]
    fn transpose_turns_column_major_into_row_major() {
        for (w, h) in [(8, 8), (16, 24), (13, 10), (1, 9), (9, 1)] {
            let src: Vec<f32> = (0..w * h).map(|i| i as f32).collect();
            let mut out = vec![f32::NAN; w * h];
            transpose(&src, h, w, &mut out);
            for r in 0..h {
                for c in 0..w {
                    assert_eq!(out[r * w + c], src[c * h + r], "{w}×{h} at ({r}, {c})");
                }
            }
        }
    }

    #[test]
    fn rendering_is_deterministic() {
        let s = SceneGenerator::new().split_scene(Split::Val, 1).unwrap();
        let geo = SceneGeometry::new(s).unwrap();
        let nav = NavGrid::new(&geo, 0.1, 1.5);
        let p = nav.cell_center(
            nav.cells_in(nav.main_component().unwrap())
                .nth(500)
                .unwrap(),
        );
        let a = frame_at(&geo, &AgentConfig::A.camera, p, 1.0);
        let b = frame_at(&geo, &AgentConfig::A.camera, p, 1.0);
        assert_eq!(a, b);
    }
}
