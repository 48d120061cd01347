//! Top-down maps of a house: rooms coloured by type, walls, objects labelled, the navigable area
//! shaded, and optionally a trajectory. Written as PNG: with a palette when the picture has at most
//! 256 colours (a map drawn here has a few dozen), which makes it about a quarter of the size of an
//! RGB PNG; recordings carry one per episode.

use std::path::Path;

use image::{Rgb, RgbImage};

use crate::font;
use crate::geom::Vec2;
use crate::geometry::{SceneGeometry, Surface};
use crate::nav::NavGrid;

/// How a map is drawn.
#[derive(Debug, Clone)]
pub struct MapStyle {
    /// Pixels per metre.
    pub pixels_per_metre: f32,
    /// Draw category labels on objects.
    pub labels: bool,
}

impl Default for MapStyle {
    fn default() -> Self {
        Self {
            pixels_per_metre: 40.0,
            labels: true,
        }
    }
}

/// A map image with its world-to-pixel transform, for drawing more on it.
pub struct TopDownMap {
    /// The picture.
    pub image: RgbImage,
    origin: Vec2,
    ppm: f32,
}

impl TopDownMap {
    /// Draws the house, shading `nav`'s navigable area when given.
    pub fn new(geo: &SceneGeometry, nav: Option<&NavGrid>, style: &MapStyle) -> Self {
        let b = geo.bounds;
        let ppm = style.pixels_per_metre;
        let w = (b.width() * ppm).ceil() as u32 + 1;
        let h = (b.depth() * ppm).ceil() as u32 + 1;
        let mut image = RgbImage::from_pixel(w, h, Rgb([255, 255, 255]));
        let origin = b.min;
        // Pixel centres' coordinates, once per column and per row (the same values as per pixel).
        let xs: Vec<f32> = (0..w).map(|px| (px as f32 + 0.5) / ppm).collect();
        let ys: Vec<f32> = (0..h).map(|py| (py as f32 + 0.5) / ppm).collect();
        // A point's room and nav cell are a column lookup and a row lookup: done once per column
        // and per row, the same cells `room_at` and `is_navigable` would find pixel by pixel.
        let room_cols: Vec<Option<usize>> =
            xs.iter().map(|&x| geo.room_column(origin.x + x)).collect();
        let nav_cols: Vec<Option<usize>> = xs
            .iter()
            .map(|&x| nav.and_then(|n| n.column_of(origin.x + x)))
            .collect();
        for (py, &y) in (0..h).zip(&ys) {
            let Some(room_row) = geo.room_row(origin.y + y) else {
                continue;
            };
            let nav_row = nav.and_then(|n| n.row_of(origin.y + y));
            for (px, (&room_col, &nav_col)) in (0..w).zip(room_cols.iter().zip(&nav_cols)) {
                let Some(r) = room_col.and_then(|c| geo.room_at_cell(c, room_row)) else {
                    continue;
                };
                let mut c = geo.room_type(r).map_color();
                if let Some(nav) = nav {
                    let free = match (nav_col, nav_row) {
                        (Some(x), Some(z)) => nav.is_free_cell(nav.cell_at(x, z)),
                        _ => false,
                    };
                    if !free {
                        c = c.map(|v| (u16::from(v) * 3 / 4) as u8);
                    }
                }
                image.put_pixel(px, py, Rgb(c));
            }
        }
        let mut map = Self { image, origin, ppm };
        // Objects, low first, then walls on top.
        let mut order: Vec<usize> = (0..geo.prisms.len()).collect();
        order.sort_by(|&a, &b| geo.prisms[a].part.y1.total_cmp(&geo.prisms[b].part.y1));
        for &i in &order {
            let pr = &geo.prisms[i];
            let color = match pr.surface {
                Surface::Wall if pr.part.y0 > 0.0 => continue,
                Surface::Wall => [60, 60, 64],
                Surface::Object(_) => pr.part.color,
            };
            map.fill_box(&pr.part.footprint, color);
        }
        if style.labels {
            for o in &geo.scene.objects {
                let label = o.category.name().replace('_', " ");
                let c = map.to_px(Vec2::from(o.center));
                let tw = font::text_width(&label, 1) as i64;
                map.text(
                    &label,
                    c.0 - tw / 2,
                    c.1 - 3,
                    [20, 20, 20],
                    Some([255, 255, 255]),
                );
            }
        }
        map
    }

    /// Pixel of a floor point.
    pub fn to_px(&self, p: Vec2) -> (i64, i64) {
        let q = (p - self.origin) * self.ppm;
        (q.x.floor() as i64, q.y.floor() as i64)
    }

    fn put(&mut self, x: i64, y: i64, c: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as u32) < self.image.width() && (y as u32) < self.image.height() {
            self.image.put_pixel(x as u32, y as u32, Rgb(c));
        }
    }

    fn fill_box(&mut self, b: &crate::geom::OrientedBox, c: [u8; 3]) {
        let a = b.aabb();
        let (x0, y0) = self.to_px(a.min);
        let (x1, y1) = self.to_px(a.max);
        for y in y0..=y1 {
            for x in x0..=x1 {
                let p = self.origin
                    + Vec2::new((x as f32 + 0.5) / self.ppm, (y as f32 + 0.5) / self.ppm);
                if b.contains(p) {
                    self.put(x, y, c);
                }
            }
        }
    }

    /// Writes text with an optional background box.
    pub fn text(&mut self, s: &str, x: i64, y: i64, c: [u8; 3], bg: Option<[u8; 3]>) {
        if let Some(bg) = bg {
            let w = font::text_width(s, 1) as i64;
            for yy in y - 1..y + 8 {
                for xx in x - 1..x + w {
                    self.put(xx, yy, bg);
                }
            }
        }
        let mut pts = Vec::new();
        font::draw_text(s, x, y, 1, |px, py| pts.push((px, py)));
        for (px, py) in pts {
            self.put(px, py, c);
        }
    }

    /// Draws a line between two floor points.
    pub fn line(&mut self, a: Vec2, b: Vec2, c: [u8; 3], width: i64) {
        let (ax, ay) = self.to_px(a);
        let (bx, by) = self.to_px(b);
        let n = (bx - ax).abs().max((by - ay).abs()).max(1);
        for k in 0..=n {
            let x = ax + (bx - ax) * k / n;
            let y = ay + (by - ay) * k / n;
            for dy in -(width / 2)..=(width / 2) {
                for dx in -(width / 2)..=(width / 2) {
                    self.put(x + dx, y + dy, c);
                }
            }
        }
    }

    /// Draws a filled disc.
    pub fn disc(&mut self, p: Vec2, radius_px: i64, c: [u8; 3]) {
        let (x, y) = self.to_px(p);
        for dy in -radius_px..=radius_px {
            for dx in -radius_px..=radius_px {
                if dx * dx + dy * dy <= radius_px * radius_px {
                    self.put(x + dx, y + dy, c);
                }
            }
        }
    }

    /// Draws a trajectory (polyline) with a start disc and an end disc.
    pub fn trajectory(&mut self, points: &[Vec2], c: [u8; 3]) {
        for w in points.windows(2) {
            self.line(w[0], w[1], c, 3);
        }
        if let (Some(first), Some(last)) = (points.first(), points.last()) {
            self.disc(*first, 5, [30, 160, 60]);
            self.disc(*last, 5, c);
        }
    }

    /// Saves as PNG (see [`TopDownMap::png`]).
    pub fn save(&self, path: &Path) -> Result<(), MapError> {
        let bytes = self.png()?;
        std::fs::write(path, bytes).map_err(|source| MapError::Write {
            path: path.to_path_buf(),
            source,
        })
    }

    /// The picture as PNG file contents: indexed (a palette of the colours used, in order of
    /// first use, so the same map gives the same bytes) when it has at most 256 colours, else RGB.
    pub fn png(&self) -> Result<Vec<u8>, MapError> {
        let (w, h) = self.image.dimensions();
        let mut out = Vec::new();
        let mut enc = png::Encoder::new(&mut out, w, h);
        enc.set_depth(png::BitDepth::Eight);
        enc.set_compression(png::Compression::Balanced);
        let data = match palette_indices(&self.image) {
            Some((palette, indices)) => {
                // Palette indices have no gradients for PNG's filters to take out: unfiltered
                // rows deflate smaller and faster (a 557×407 map: 5.7 KB in 3.7 ms against
                // 6.1 KB; `High` gives 5.0 KB but takes 8.4 ms, once per house a worker builds).
                enc.set_color(png::ColorType::Indexed);
                enc.set_palette(palette);
                enc.set_filter(png::Filter::NoFilter);
                std::borrow::Cow::Owned(indices)
            }
            None => {
                enc.set_color(png::ColorType::Rgb);
                std::borrow::Cow::Borrowed(self.image.as_raw().as_slice())
            }
        };
        enc.write_header()
            .and_then(|mut w| w.write_image_data(&data))?;
        Ok(out)
    }
}

/// Why a map could not be written.
#[derive(Debug, thiserror::Error)]
pub enum MapError {
    /// PNG encoding failed.
    #[error("encoding the map as PNG: {0}")]
    Png(#[from] png::EncodingError),
    /// The file could not be written.
    #[error("{path}: {source}")]
    Write {
        /// The file.
        path: std::path::PathBuf,
        /// The error.
        source: std::io::Error,
    },
}

/// The image's colours (RGB triples, in order of first use) and each pixel's index among them;
/// `None` beyond 256 colours.
fn palette_indices(img: &RgbImage) -> Option<(Vec<u8>, Vec<u8>)> {
    let mut seen: std::collections::HashMap<[u8; 3], u8> = std::collections::HashMap::new();
    let mut palette = Vec::new();
    let mut indices = Vec::with_capacity(img.as_raw().len() / 3);
    // Maps are runs of one colour: most pixels repeat the one before and skip the lookup.
    let mut last: Option<([u8; 3], u8)> = None;
    for p in img.pixels() {
        let i = match last {
            Some((c, i)) if c == p.0 => i,
            _ => match seen.get(&p.0) {
                Some(&i) => i,
                None => {
                    let i = u8::try_from(seen.len()).ok()?;
                    seen.insert(p.0, i);
                    palette.extend_from_slice(&p.0);
                    i
                }
            },
        };
        last = Some((p.0, i));
        indices.push(i);
    }
    Some((palette, indices))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::generator::{SceneGenerator, Split};

    #[test]
    fn map_shows_rooms_walls_and_objects() {
        let s = SceneGenerator::new().split_scene(Split::Val, 2).unwrap();
        let geo = SceneGeometry::new(s).unwrap();
        let nav = NavGrid::new(&geo, 0.18, 0.88);
        let m = TopDownMap::new(&geo, Some(&nav), &MapStyle::default());
        let b = geo.bounds;
        assert_eq!(m.image.width(), (b.width() * 40.0).ceil() as u32 + 1);
        let colors: std::collections::HashSet<[u8; 3]> = m.image.pixels().map(|p| p.0).collect();
        assert!(colors.contains(&[60, 60, 64]), "walls drawn");
        for r in &geo.scene.rooms {
            assert!(
                colors.contains(&r.kind.map_color()),
                "room {} drawn",
                r.kind
            );
        }
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("map.png");
        m.save(&path).unwrap();
        // The indexed PNG decodes to the very pixels drawn.
        let back = image::open(&path).unwrap().to_rgb8();
        assert_eq!(back, m.image);
        assert_eq!(
            std::fs::read(&path).unwrap(),
            m.png().unwrap(),
            "same map, same bytes"
        );
    }

    #[test]
    fn a_picture_of_more_than_256_colours_is_written_as_rgb() {
        let image = RgbImage::from_fn(32, 16, |x, y| Rgb([x as u8 * 8, y as u8 * 16, 7]));
        assert!(palette_indices(&image).is_none());
        let m = TopDownMap {
            image: image.clone(),
            origin: Vec2::new(0.0, 0.0),
            ppm: 1.0,
        };
        let back = image::load_from_memory(&m.png().unwrap()).unwrap();
        assert_eq!(back.color(), image::ColorType::Rgb8);
        assert_eq!(back.to_rgb8(), image);
        let few = RgbImage::from_fn(32, 16, |x, _| Rgb([x as u8, 0, 0]));
        let (palette, indices) = palette_indices(&few).unwrap();
        assert_eq!((palette.len(), indices.len()), (32 * 3, 32 * 16));
    }
}
