//! The exact column renderer. Every surface in a zson house is a face of a vertical prism with a
//! flat top, and the camera is level, so each image column is a vertical plane through the camera:
//! one 2-D ray per column finds every prism the column sees, and each prism covers whole row spans
//! (front face, then top or bottom face). RGB, depth and semantic ids come from the same hit, so
//! the three agree pixel for pixel.

use crate::config::CameraSpec;
use crate::geom::{Vec2, heading_forward};
use crate::geometry::{SceneGeometry, Surface};
use crate::material::Material;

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
        let mut counts: Vec<u32> = Vec::new();
        for &id in &self.semantic {
            let i = id as usize;
            if i >= counts.len() {
                counts.resize(i + 1, 0);
            }
            counts[i] += 1;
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
    col_depth: Vec<f32>,
    row_k: Vec<f32>,
    plane_s: Vec<f32>,
    plane_lit: Vec<u32>,
    /// Per room: floor colour, texture tile and texels per metre (looked up once a frame, not
    /// once a pixel).
    floors: Vec<([u8; 3], &'static [u8], f32)>,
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

/// base × texel × brightness, all integers: (c · t · lit) >> 16.
#[inline]
fn put_rgb(px: &mut [u8], base: [u8; 3], t: u8, lit: u32) {
    // lit <= 256, so 255 · 255 · 256 >> 16 < 256: no clamp needed.
    let k = u32::from(t) * lit.min(256);
    px[0] = ((u32::from(base[0]) * k) >> 16) as u8;
    px[1] = ((u32::from(base[1]) * k) >> 16) as u8;
    px[2] = ((u32::from(base[2]) * k) >> 16) as u8;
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
        frame.rgb.clear();
        frame.depth.clear();
        frame.semantic.clear();
        if outputs.rgb {
            frame.rgb.resize(n * 3, 0);
        }
        if outputs.depth {
            frame.depth.resize(n, f32::INFINITY);
        }
        if outputs.semantic {
            frame.semantic.resize(n, 0);
        }
        if self.seen.len() != geo.prisms.len() {
            self.seen = vec![0; geo.prisms.len()];
            self.stamp = 0;
        }
        let f = cam.focal();
        let (cx, cy) = cam.principal();
        let cam_h = cam.mount_height;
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
        self.col_depth.resize(h, f32::INFINITY);

        let fwd = heading_forward(heading);
        // The camera's +x, (cos θ, −sin θ).
        let right = Vec2::new(-fwd.y, fwd.x);
        let ceiling_color = [236u8, 234, 228];
        let ceiling_tile = Material::Plain.tile();
        self.floors.clear();
        self.floors.extend(geo.scene.rooms.iter().map(|room| {
            (
                room.floor_color,
                room.floor.tile(),
                room.floor.texels_per_metre(),
            )
        }));

        for col in 0..w {
            let k = (col as f32 + 0.5 - cx) / f;
            let dir = fwd + right * k;
            self.trace_column(geo, pos, dir);
            self.col_depth.fill(f32::INFINITY);
            let col_depth = &mut self.col_depth;
            let row_k = &self.row_k;
            // Row-major output, written down the column: pixel r of this column is at r·w + col.
            let crgb: &mut [u8] = if outputs.rgb {
                &mut frame.rgb[col * 3..]
            } else {
                &mut []
            };
            let rgb_at = |r: usize| r * w * 3;
            let csem: &mut [u16] = if outputs.semantic {
                &mut frame.semantic[col..]
            } else {
                &mut []
            };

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
                let tile = mat.tile();
                let tpm = mat.texels_per_metre();
                // Front face: rows whose ray meets the face between y0 and y1.
                if hit.s_in >= NEAR {
                    let s = hit.s_in;
                    let top = (cy - f * (part.y1 - cam_h) / s - 0.5).ceil().max(0.0) as usize;
                    let bot = (cy - f * (part.y0 - cam_h) / s - 0.5).floor();
                    if bot >= 0.0 && (bot as usize).min(h - 1) >= top {
                        let bot = (bot as usize).min(h - 1);
                        let lit = fixed((0.72 + 0.28 * hit.normal.dot(LIGHT)) * fog(s));
                        // Texel row is linear in the image row: tv(r) = a − r·b.
                        let tu = hit.u * tpm;
                        let a = (cam_h - (0.5 - cy) / f * s) * tpm;
                        let b = s / f * tpm;
                        for r in top..=bot {
                            if s >= col_depth[r] {
                                continue;
                            }
                            col_depth[r] = s;
                            if outputs.rgb {
                                let t = Material::sample_texels(tile, tu, a - r as f32 * b);
                                put_rgb(&mut crgb[rgb_at(r)..rgb_at(r) + 3], base, t, lit);
                            }
                            if outputs.semantic {
                                csem[r * w] = sem;
                            }
                        }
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
                    (r_far.ceil(), r_near.floor())
                } else {
                    (r_near.ceil(), r_far.floor())
                };
                if hi < 0.0 || lo > (h - 1) as f32 {
                    continue;
                }
                let (lo, hi) = (lo.max(0.0) as usize, (hi as usize).min(h - 1));
                for r in lo..=hi {
                    let kr = row_k[r];
                    if kr * dh <= 0.0 {
                        continue;
                    }
                    let s = dh / kr;
                    if s >= col_depth[r] || s < s_a - 1e-4 || s > hit.s_out + 1e-4 {
                        continue;
                    }
                    col_depth[r] = s;
                    if outputs.rgb {
                        let p = pos + dir * s;
                        let t = Material::sample_texels(tile, p.x * tpm, p.y * tpm);
                        put_rgb(
                            &mut crgb[rgb_at(r)..rgb_at(r) + 3],
                            base,
                            t,
                            fixed(lit * fog(s)),
                        );
                    }
                    if outputs.semantic {
                        csem[r * w] = sem;
                    }
                }
            }

            // Floor and ceiling fill what no prism covered; what sees nothing (outside the house)
            // is black, id 0, infinitely far. One pass writes all three outputs.
            let floor_ids = (geo.room_semantic_id(0, 0), geo.room_semantic_id(0, 2));
            let cdepth: &mut [f32] = if outputs.depth {
                &mut frame.depth[col..]
            } else {
                &mut []
            };
            for r in 0..h {
                let d = col_depth[r];
                if d.is_finite() {
                    if outputs.depth {
                        cdepth[r * w] = d;
                    }
                    continue;
                }
                let s = self.plane_s[r];
                let p = pos + dir * s;
                let room = if s.is_finite() { geo.room_at(p) } else { None };
                let Some(ri) = room else {
                    if outputs.depth {
                        cdepth[r * w] = f32::INFINITY;
                    }
                    if outputs.rgb {
                        crgb[rgb_at(r)..rgb_at(r) + 3].fill(0);
                    }
                    if outputs.semantic {
                        csem[r * w] = 0;
                    }
                    continue;
                };
                let floor = row_k[r] > 0.0;
                if outputs.depth {
                    cdepth[r * w] = s;
                }
                if outputs.semantic {
                    // Room ids run floor, wall, ceiling: 3 a room.
                    csem[r * w] = if floor { floor_ids.0 } else { floor_ids.1 } + 3 * ri as u16;
                }
                if outputs.rgb {
                    let (base, tile, tpm) = if floor {
                        self.floors[ri]
                    } else {
                        (ceiling_color, ceiling_tile, 1.0)
                    };
                    let t = Material::sample_texels(tile, p.x * tpm, p.y * tpm);
                    put_rgb(
                        &mut crgb[rgb_at(r)..rgb_at(r) + 3],
                        base,
                        t,
                        self.plane_lit[r],
                    );
                }
            }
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
