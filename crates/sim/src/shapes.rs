//! What each category looks like: an object is built from a few boxes (vertical prisms) in its own
//! frame (width along x, depth along z, front towards −z), at real-world proportions. Look-alike
//! categories share construction on purpose (dresser / cabinet / chest_of_drawers: drawer bodies;
//! desk / table: tops on supports; sofa / seating: seat, back and arms).

use crate::category::Category;
use crate::geom::{OrientedBox, Vec2};
use crate::material::Material;
use crate::room::RoomType;
use crate::scene::Object;

/// One box of an object (or a wall): a footprint extruded from `y0` to `y1`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Part {
    /// Footprint in the world.
    pub footprint: OrientedBox,
    /// Bottom height, metres.
    pub y0: f32,
    /// Top height, metres.
    pub y1: f32,
    /// Base colour.
    pub color: [u8; 3],
    /// Surface material.
    pub material: Material,
}

struct Builder<'a> {
    obj: &'a Object,
    parts: Vec<Part>,
}

impl Builder<'_> {
    /// Adds a box given in the object's frame: local centre (x, z), size (w, d), heights.
    // Eight plain numbers read best as a box description in the tables below.
    #[allow(clippy::too_many_arguments)]
    fn add(
        &mut self,
        x: f32,
        z: f32,
        w: f32,
        d: f32,
        y0: f32,
        y1: f32,
        color: [u8; 3],
        material: Material,
    ) {
        let fp = self.obj.footprint();
        self.parts.push(Part {
            footprint: OrientedBox {
                center: fp.to_world(Vec2::new(x, z)),
                half: Vec2::new(w * 0.5, d * 0.5),
                yaw: self.obj.yaw,
            },
            y0: self.obj.base + y0,
            y1: self.obj.base + y1,
            color,
            material,
        });
    }
}

fn scale(c: [u8; 3], f: f32) -> [u8; 3] {
    c.map(|v| (f32::from(v) * f).clamp(0.0, 255.0) as u8)
}

const DARK: [u8; 3] = [35, 33, 32];
const STEEL: [u8; 3] = [190, 192, 196];

/// The boxes of an object standing in a room of type `room`.
pub fn parts(obj: &Object, room: RoomType) -> Vec<Part> {
    let [w, h, d] = obj.size;
    let (hw, hd) = (w * 0.5, d * 0.5);
    let c = obj.color;
    let v = obj.variant;
    let mut b = Builder {
        obj,
        parts: Vec::with_capacity(8),
    };
    match obj.category {
        Category::Chair | Category::Stool => {
            let seat = if obj.category == Category::Chair {
                0.45f32.min(h * 0.5)
            } else {
                h - 0.04
            };
            let leg = 0.04;
            for (sx, sz) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
                b.add(
                    sx * (hw - leg),
                    sz * (hd - leg),
                    leg,
                    leg,
                    0.0,
                    seat,
                    scale(c, 0.8),
                    Material::Wood,
                );
            }
            b.add(0.0, 0.0, w, d, seat, seat + 0.04, c, Material::Wood);
            if obj.category == Category::Chair {
                b.add(0.0, hd - 0.03, w, 0.05, seat + 0.04, h, c, Material::Wood);
            }
        }
        Category::Table | Category::Desk => {
            let top = 0.04;
            b.add(0.0, 0.0, w, d, h - top, h, c, Material::Wood);
            if obj.category == Category::Table {
                let leg = 0.06;
                for (sx, sz) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
                    b.add(
                        sx * (hw - leg),
                        sz * (hd - leg),
                        leg,
                        leg,
                        0.0,
                        h - top,
                        scale(c, 0.85),
                        Material::Wood,
                    );
                }
            } else {
                // A desk: a panel at one end, a drawer unit at the other, a modesty panel at the back.
                b.add(
                    -hw + 0.02,
                    0.0,
                    0.04,
                    d,
                    0.0,
                    h - top,
                    scale(c, 0.85),
                    Material::Wood,
                );
                b.add(
                    hw - 0.2,
                    0.0,
                    0.4,
                    d - 0.04,
                    0.0,
                    h - top,
                    scale(c, 0.9),
                    Material::Drawers,
                );
                b.add(
                    0.0,
                    hd - 0.02,
                    w - 0.1,
                    0.02,
                    0.3,
                    h - top,
                    scale(c, 0.8),
                    Material::Wood,
                );
            }
        }
        Category::Picture => {
            b.add(0.0, 0.0, w, d, 0.0, h, scale(c, 0.35), Material::Wood);
            b.add(
                0.0,
                -0.005,
                w - 0.08,
                d,
                0.04,
                h - 0.04,
                c,
                Material::Painting,
            );
        }
        Category::Cabinet | Category::ChestOfDrawers | Category::Dresser => {
            let face = if obj.category == Category::Cabinet && v.is_multiple_of(2) {
                Material::Wood
            } else {
                Material::Drawers
            };
            b.add(0.0, 0.0, w, d, 0.06, h - 0.03, c, face);
            b.add(
                0.0,
                0.0,
                w - 0.04,
                d - 0.04,
                0.0,
                0.06,
                scale(c, 0.6),
                Material::Plain,
            );
            b.add(
                0.0,
                0.0,
                w + 0.02,
                d + 0.02,
                h - 0.03,
                h,
                scale(c, 0.85),
                Material::Wood,
            );
            if obj.category == Category::Dresser {
                // A mirror above the dresser, against the wall.
                b.add(
                    0.0,
                    hd - 0.02,
                    w * 0.6,
                    0.03,
                    h,
                    h + 0.6,
                    [200, 215, 225],
                    Material::Glass,
                );
            }
        }
        Category::Cushion => b.add(0.0, 0.0, w, d, 0.0, h, c, Material::Fabric),
        Category::Sofa | Category::Seating => {
            let seat = 0.42;
            let arm = if obj.category == Category::Sofa {
                0.18
            } else {
                0.12
            };
            b.add(
                0.0,
                -0.1,
                w - 2.0 * arm,
                d - 0.2,
                0.1,
                seat,
                c,
                Material::Fabric,
            );
            b.add(0.0, 0.0, w, d, 0.0, 0.1, DARK, Material::Wood);
            b.add(
                0.0,
                hd - 0.1,
                w,
                0.2,
                0.1,
                h,
                scale(c, 0.9),
                Material::Fabric,
            );
            b.add(
                -hw + arm * 0.5,
                -0.1,
                arm,
                d - 0.2,
                0.1,
                0.62,
                scale(c, 0.95),
                Material::Fabric,
            );
            b.add(
                hw - arm * 0.5,
                -0.1,
                arm,
                d - 0.2,
                0.1,
                0.62,
                scale(c, 0.95),
                Material::Fabric,
            );
        }
        Category::Bed => {
            let frame = [110, 80, 55];
            b.add(0.0, 0.0, w, d, 0.0, 0.35, frame, Material::Wood);
            b.add(
                0.0,
                -0.05,
                w - 0.06,
                d - 0.16,
                0.35,
                0.55,
                [235, 235, 230],
                Material::Fabric,
            );
            b.add(
                0.0,
                -0.3,
                w - 0.04,
                d * 0.65,
                0.55,
                0.6,
                c,
                Material::Fabric,
            );
            b.add(
                0.0,
                hd - 0.04,
                w,
                0.08,
                0.0,
                h,
                scale(frame, 0.9),
                Material::Wood,
            );
            let pw = (w - 0.2) / if w > 1.3 { 2.0 } else { 1.0 };
            let n = if w > 1.3 { 2 } else { 1 };
            for i in 0..n {
                let x = -hw + 0.1 + pw * (i as f32 + 0.5);
                b.add(
                    x,
                    hd - 0.3,
                    pw - 0.06,
                    0.35,
                    0.55,
                    0.68,
                    [245, 245, 240],
                    Material::Fabric,
                );
            }
        }
        Category::Plant => {
            let pot = (w.min(d) * 0.7).min(0.4);
            b.add(
                0.0,
                0.0,
                pot,
                pot,
                0.0,
                0.3f32.min(h * 0.35),
                [150, 85, 55],
                Material::Ceramic,
            );
            let lo = 0.25f32.min(h * 0.3);
            b.add(0.0, 0.0, w * 0.72, d * 0.72, lo, h, c, Material::Foliage);
            // A second box turned 45° rounds the crown into an octagon.
            let fp = obj.footprint();
            b.parts.push(Part {
                footprint: OrientedBox {
                    center: fp.center,
                    half: Vec2::new(w * 0.36, d * 0.36),
                    yaw: obj.yaw + std::f32::consts::FRAC_PI_4,
                },
                y0: obj.base + lo + 0.1,
                y1: obj.base + h - 0.08,
                color: scale(c, 0.85),
                material: Material::Foliage,
            });
        }
        Category::Sink => {
            if room == RoomType::Kitchen {
                b.add(
                    0.0,
                    0.0,
                    w,
                    d,
                    0.0,
                    h - 0.04,
                    [200, 200, 195],
                    Material::Drawers,
                );
                b.add(
                    0.0,
                    0.0,
                    w + 0.02,
                    d + 0.02,
                    h - 0.04,
                    h,
                    STEEL,
                    Material::Metal,
                );
                b.add(
                    0.0,
                    hd - 0.06,
                    0.04,
                    0.04,
                    h,
                    h + 0.3,
                    STEEL,
                    Material::Metal,
                );
            } else {
                b.add(
                    0.0,
                    0.08,
                    w * 0.35,
                    d * 0.5,
                    0.0,
                    h - 0.15,
                    c,
                    Material::Ceramic,
                );
                b.add(0.0, 0.0, w, d, h - 0.15, h, c, Material::Ceramic);
                b.add(
                    0.0,
                    hd - 0.04,
                    0.03,
                    0.03,
                    h,
                    h + 0.2,
                    STEEL,
                    Material::Metal,
                );
                b.add(
                    0.0,
                    hd - 0.02,
                    w * 0.8,
                    0.02,
                    h + 0.3,
                    h + 0.9,
                    [205, 220, 230],
                    Material::Glass,
                );
            }
        }
        Category::Toilet => {
            b.add(0.0, -0.1, w, d - 0.2, 0.0, 0.42, c, Material::Ceramic);
            b.add(0.0, hd - 0.1, w, 0.2, 0.0, h, c, Material::Ceramic);
            b.add(
                0.0,
                -0.08,
                w - 0.04,
                d - 0.26,
                0.42,
                0.45,
                scale(c, 0.95),
                Material::Plain,
            );
        }
        Category::Towel => {
            b.add(
                0.0,
                0.01,
                w + 0.1,
                0.02,
                h - 0.03,
                h,
                STEEL,
                Material::Metal,
            );
            b.add(0.0, -0.005, w, d, 0.0, h - 0.03, c, Material::Fabric);
        }
        Category::TvMonitor => {
            b.add(0.0, 0.0, w, d, 0.06, h, [20, 20, 24], Material::Screen);
            b.add(0.0, 0.0, w * 0.3, d + 0.1, 0.0, 0.06, c, Material::Metal);
        }
        Category::Shower => {
            b.add(
                0.0,
                0.0,
                w,
                d,
                0.0,
                0.08,
                [235, 235, 235],
                Material::Ceramic,
            );
            // Glass panel on the front left, pole with head at the back.
            b.add(
                -hw + 0.01,
                -0.05,
                0.02,
                d - 0.1,
                0.08,
                h,
                c,
                Material::Glass,
            );
            b.add(0.0, hd - 0.05, 0.04, 0.04, 0.08, h, STEEL, Material::Metal);
            b.add(
                0.0,
                hd - 0.15,
                0.2,
                0.2,
                h - 0.08,
                h - 0.04,
                STEEL,
                Material::Metal,
            );
        }
        Category::Bathtub => {
            let rim = 0.08;
            b.add(0.0, 0.0, w, d, 0.0, 0.15, c, Material::Ceramic);
            b.add(0.0, -hd + rim * 0.5, w, rim, 0.15, h, c, Material::Ceramic);
            b.add(0.0, hd - rim * 0.5, w, rim, 0.15, h, c, Material::Ceramic);
            b.add(
                -hw + rim * 0.5,
                0.0,
                rim,
                d - 2.0 * rim,
                0.15,
                h,
                c,
                Material::Ceramic,
            );
            b.add(
                hw - rim * 0.5,
                0.0,
                rim,
                d - 2.0 * rim,
                0.15,
                h,
                c,
                Material::Ceramic,
            );
        }
        Category::Counter => {
            b.add(
                0.0,
                0.02,
                w,
                d - 0.04,
                0.0,
                h - 0.04,
                [215, 212, 205],
                Material::Drawers,
            );
            b.add(0.0, 0.0, w, d, h - 0.04, h, c, Material::Ceramic);
        }
        Category::Fireplace => {
            b.add(0.0, 0.05, w, d - 0.1, 0.0, h - 0.06, c, Material::Brick);
            b.add(
                0.0,
                -hd + 0.06,
                w * 0.55,
                0.12,
                0.0,
                h * 0.55,
                [25, 20, 18],
                Material::Plain,
            );
            b.add(
                0.0,
                0.0,
                w + 0.1,
                d,
                h - 0.06,
                h,
                [200, 195, 185],
                Material::Wood,
            );
        }
        Category::GymEquipment => {
            b.add(0.0, 0.1, w, d - 0.2, 0.0, 0.22, DARK, Material::Metal);
            b.add(
                -hw + 0.04,
                -hd + 0.15,
                0.06,
                0.1,
                0.0,
                h,
                c,
                Material::Metal,
            );
            b.add(hw - 0.04, -hd + 0.15, 0.06, 0.1, 0.0, h, c, Material::Metal);
            b.add(
                0.0,
                -hd + 0.15,
                w,
                0.25,
                h - 0.12,
                h,
                DARK,
                Material::Screen,
            );
        }
        Category::Clothes => {
            b.add(-hw + 0.03, 0.0, 0.04, 0.04, 0.0, h, STEEL, Material::Metal);
            b.add(hw - 0.03, 0.0, 0.04, 0.04, 0.0, h, STEEL, Material::Metal);
            b.add(0.0, 0.0, w, 0.03, h - 0.04, h, STEEL, Material::Metal);
            b.add(
                0.0,
                0.0,
                w - 0.12,
                d,
                h * 0.4,
                h - 0.08,
                c,
                Material::Wallpaper,
            );
            b.add(0.0, 0.0, w, d, 0.0, 0.05, DARK, Material::Plain);
        }
        Category::Stove => {
            b.add(0.0, 0.0, w, d, 0.0, h - 0.02, c, Material::Metal);
            b.add(
                0.0,
                -hd + 0.01,
                w - 0.1,
                0.02,
                0.12,
                h * 0.7,
                [30, 30, 32],
                Material::Glass,
            );
            b.add(0.0, 0.0, w, d, h - 0.02, h, [20, 20, 22], Material::Screen);
            b.add(0.0, hd - 0.04, w, 0.08, h, h + 0.12, c, Material::Metal);
        }
        Category::Refrigerator => {
            b.add(0.0, 0.0, w, d, 0.0, h * 0.62, c, Material::Metal);
            b.add(
                0.0,
                0.0,
                w,
                d,
                h * 0.62 + 0.01,
                h,
                scale(c, 0.97),
                Material::Metal,
            );
            b.add(
                hw - 0.08,
                -hd - 0.02,
                0.03,
                0.04,
                h * 0.3,
                h * 0.55,
                DARK,
                Material::Plain,
            );
            b.add(
                hw - 0.08,
                -hd - 0.02,
                0.03,
                0.04,
                h * 0.68,
                h * 0.85,
                DARK,
                Material::Plain,
            );
        }
    }
    b.parts
}

#[cfg(test)]
mod tests {
    use super::*;

    fn obj(category: Category) -> Object {
        let p = category.prior();
        Object {
            category,
            room: 0,
            center: [1.0, 2.0],
            yaw: 0.7,
            size: [p.width.1, p.height.1, p.depth.1],
            base: 0.0,
            color: p.palette[0],
            variant: 1,
        }
    }

    #[test]
    fn every_category_builds_inside_its_footprint_and_height() {
        for c in Category::ALL {
            let o = obj(c);
            let ps = parts(&o, RoomType::Kitchen);
            assert!(!ps.is_empty(), "{c}");
            let fp = o.footprint().aabb().inflate(0.15);
            for p in &ps {
                for k in p.footprint.corners() {
                    assert!(fp.contains(k), "{c}: part outside footprint");
                }
                assert!(p.y0 < p.y1, "{c}: empty part");
                assert!(p.y0 >= -1e-6 && p.y1 <= o.top() + 0.65, "{c}: part height");
            }
        }
    }

    #[test]
    fn look_alikes_share_construction() {
        let kinds = |c| parts(&obj(c), RoomType::Bedroom).len();
        assert_eq!(kinds(Category::Cabinet), kinds(Category::ChestOfDrawers));
        assert_eq!(kinds(Category::Sofa), kinds(Category::Seating));
    }
}
