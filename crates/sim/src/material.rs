//! Surface materials and their procedural textures.
//!
//! Each material is a 64×64 luminance tile (made once, deterministically) repeated over the surface
//! at a scale in metres; a surface's colour is its base colour times the tile times its shading.
//! The tiles are cheap to sample, which keeps rendering at tens of thousands of frames a second.

use std::sync::OnceLock;

use serde::{Deserialize, Serialize};

use crate::rng::Rng;

/// Side of a texture tile in texels.
pub const TILE: usize = 64;

/// A surface material.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Material {
    /// Flat paint with faint noise.
    Paint,
    /// Striped wallpaper.
    Wallpaper,
    /// Square floor or wall tiles with grout lines.
    Tiles,
    /// Wooden planks (floors) or grain (furniture).
    Wood,
    /// Soft noisy carpet.
    Carpet,
    /// Woven fabric (sofas, beds, cushions).
    Fabric,
    /// Brushed metal.
    Metal,
    /// Glossy ceramic.
    Ceramic,
    /// A dark screen.
    Screen,
    /// Drawer fronts: horizontal panels with dark gaps and handles.
    Drawers,
    /// Tinted glass.
    Glass,
    /// Leaves.
    Foliage,
    /// Brick courses.
    Brick,
    /// A painting: colourful blobs.
    Painting,
    /// Plain, untextured.
    Plain,
}

impl Material {
    const COUNT: usize = 15;

    fn index(self) -> usize {
        self as usize
    }

    /// Metres covered by one tile repeat.
    pub fn scale(self) -> f32 {
        match self {
            Material::Tiles => 0.6,
            Material::Wood => 1.2,
            Material::Drawers => 0.5,
            Material::Brick => 0.5,
            Material::Painting => 0.8,
            Material::Wallpaper => 0.5,
            _ => 1.0,
        }
    }

    /// The texture tile: `TILE * TILE` luminance values, 255 = the base colour.
    pub fn tile(self) -> &'static [u8; TILE * TILE] {
        &tiles()[self.index()].0
    }

    /// The tile and [`Self::texels_per_metre`] together, from one table lookup (the renderer
    /// wants both for every surface it draws).
    #[inline]
    pub fn texture(self) -> (&'static [u8; TILE * TILE], f32) {
        let (tile, tpm) = &tiles()[self.index()];
        (tile, *tpm)
    }

    /// Samples the tile at surface coordinates (metres).
    #[inline]
    pub fn sample(tile: &[u8; TILE * TILE], inv_scale: f32, u: f32, v: f32) -> u8 {
        let k = inv_scale * TILE as f32;
        Self::sample_texels(tile, u * k, v * k)
    }

    /// Samples the tile at texel coordinates (nearest texel), wrapping with a power-of-two mask.
    ///
    /// Adding 1.5·2²³ leaves round(x) in the low mantissa bits of an f32 for |x| < 2²², so the
    /// texel index is two instructions with no float-to-int conversion; any input, even NaN,
    /// gives an index inside the tile.
    #[inline]
    pub fn sample_texels(tile: &[u8; TILE * TILE], tu: f32, tv: f32) -> u8 {
        tile[Self::texel(tv) * TILE + Self::texel(tu)]
    }

    /// The wrapped index, `0..TILE`, of the texel nearest texel coordinate `t` on one axis (see
    /// [`Self::sample_texels`]); the renderer hoists a span's constant axis with it.
    #[inline]
    pub fn texel(t: f32) -> usize {
        const MAGIC: f32 = 12_582_912.0;
        const MASK: u32 = TILE as u32 - 1;
        ((t + MAGIC).to_bits() & MASK) as usize
    }

    /// Texels per metre.
    pub fn texels_per_metre(self) -> f32 {
        TILE as f32 / self.scale()
    }
}

/// Each material's tile and texels per metre.
fn tiles() -> &'static [([u8; TILE * TILE], f32)] {
    static TILES: OnceLock<Vec<([u8; TILE * TILE], f32)>> = OnceLock::new();
    TILES.get_or_init(|| {
        let all = [
            Material::Paint,
            Material::Wallpaper,
            Material::Tiles,
            Material::Wood,
            Material::Carpet,
            Material::Fabric,
            Material::Metal,
            Material::Ceramic,
            Material::Screen,
            Material::Drawers,
            Material::Glass,
            Material::Foliage,
            Material::Brick,
            Material::Painting,
            Material::Plain,
        ];
        debug_assert_eq!(all.len(), Material::COUNT);
        all.iter()
            .map(|&m| (make_tile(m), m.texels_per_metre()))
            .collect()
    })
}

fn make_tile(m: Material) -> [u8; TILE * TILE] {
    let mut rng = Rng::new(0x7E57_0000 + m as u64);
    let noise: Vec<f32> = (0..TILE * TILE).map(|_| rng.f32()).collect();
    let n = |x: usize, y: usize| noise[(y % TILE) * TILE + (x % TILE)];
    let mut out = [0u8; TILE * TILE];
    for y in 0..TILE {
        for x in 0..TILE {
            let fx = x as f32 / TILE as f32;
            let fy = y as f32 / TILE as f32;
            let v: f32 = match m {
                Material::Paint => 0.96 + 0.04 * n(x, y),
                Material::Plain => 1.0,
                Material::Wallpaper => {
                    if (x / 8) % 2 == 0 {
                        1.0
                    } else {
                        0.86 + 0.04 * n(x, y)
                    }
                }
                Material::Tiles => {
                    if x % 32 < 2 || y % 32 < 2 {
                        0.55
                    } else {
                        0.92 + 0.08 * n(x / 4, y / 4)
                    }
                }
                Material::Wood => {
                    let plank = (y / 8) as f32;
                    let grain = ((fx * 40.0 + plank * 7.0).sin() * 0.5 + 0.5) * 0.12;
                    let seam = if y % 8 == 0 { 0.25 } else { 0.0 };
                    0.8 + grain - seam + 0.05 * n(x, y / 8)
                }
                Material::Carpet => 0.82 + 0.18 * n(x, y),
                Material::Fabric => 0.85 + 0.1 * (((x + y) % 4) as f32 / 4.0) + 0.05 * n(x, y),
                Material::Metal => 0.85 + 0.1 * n(x / 16, y) + 0.05 * fy,
                Material::Ceramic => 0.95 + 0.05 * n(x / 8, y / 8),
                Material::Screen => 0.7 + 0.3 * fy,
                Material::Drawers => {
                    let band = y % 16;
                    if band < 1 {
                        0.3
                    } else if band == 8 && (28..36).contains(&x) {
                        0.45
                    } else {
                        0.9 + 0.1 * n(x, y)
                    }
                }
                Material::Glass => 0.9 + 0.1 * fx,
                Material::Foliage => {
                    let leaf = n(x / 3, y / 3);
                    0.55 + 0.45 * leaf
                }
                Material::Brick => {
                    let row = y / 8;
                    let off = if row % 2 == 0 { 0 } else { 8 };
                    if y % 8 == 0 || (x + off) % 16 == 0 {
                        0.6
                    } else {
                        0.88 + 0.12 * n(x / 2, y / 2)
                    }
                }
                Material::Painting => {
                    let cx = 0.5 + 0.3 * (fy * 6.0).sin();
                    let d = ((fx - cx).powi(2) + (fy - 0.5).powi(2)).sqrt();
                    0.5 + 0.5 * (d * 12.0).cos().abs()
                }
            };
            out[y * TILE + x] = (v.clamp(0.0, 1.0) * 255.0) as u8;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tiles_are_deterministic_and_textured() {
        for m in [
            Material::Tiles,
            Material::Wood,
            Material::Brick,
            Material::Carpet,
        ] {
            let t = m.tile();
            assert_eq!(t.len(), TILE * TILE);
            assert_eq!(t, make_tile(m).as_slice());
            let lo = *t.iter().min().unwrap();
            let hi = *t.iter().max().unwrap();
            assert!(hi > lo + 20, "{m:?} has no visible texture");
        }
        assert!(Material::Plain.tile().iter().all(|&v| v == 255));
    }

    #[test]
    fn texel_indices_round_and_wrap() {
        let t = Material::Tiles.tile();
        for (u, v) in [
            (0.2f32, 0.3f32),
            (5.0, 63.4),
            (64.0, 1.0),
            (-1.0, -64.0),
            (1000.6, -3.4),
        ] {
            let want = t[(v.round() as i64).rem_euclid(64) as usize * TILE
                + (u.round() as i64).rem_euclid(64) as usize];
            assert_eq!(Material::sample_texels(t, u, v), want, "({u}, {v})");
        }
        // Garbage in, an index inside the tile out.
        let _ = Material::sample_texels(t, f32::NAN, f32::INFINITY);
    }

    #[test]
    fn sampling_wraps() {
        let t = Material::Tiles.tile();
        let s = 1.0 / Material::Tiles.scale();
        assert_eq!(
            Material::sample(t, s, 0.1, 0.2),
            Material::sample(t, s, 0.7, 0.8)
        );
        assert_eq!(
            Material::sample(t, s, -0.5, 0.2),
            Material::sample(t, s, 0.1, 0.2)
        );
    }
}
