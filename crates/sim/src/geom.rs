//! 2-D geometry on the floor plane. A floor point `[x, z]` of Habitat's frame is a [`Vec2`] whose
//! `y` field holds the world z. Everything in a zson house is a vertical prism over such shapes.

pub use parry2d::math::Vec2;

/// An axis-aligned rectangle on the floor plane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rect {
    /// Minimum corner.
    pub min: Vec2,
    /// Maximum corner.
    pub max: Vec2,
}

impl Rect {
    /// A rectangle from two corners, in any order.
    pub fn new(a: Vec2, b: Vec2) -> Self {
        Self {
            min: a.min(b),
            max: a.max(b),
        }
    }

    /// Width along x.
    pub fn width(&self) -> f32 {
        self.max.x - self.min.x
    }

    /// Extent along z (stored in `y`).
    pub fn depth(&self) -> f32 {
        self.max.y - self.min.y
    }

    /// Area in m².
    pub fn area(&self) -> f32 {
        self.width() * self.depth()
    }

    /// Centre point.
    pub fn center(&self) -> Vec2 {
        (self.min + self.max) * 0.5
    }

    /// True when `p` lies inside or on the boundary.
    pub fn contains(&self, p: Vec2) -> bool {
        p.x >= self.min.x && p.x <= self.max.x && p.y >= self.min.y && p.y <= self.max.y
    }

    /// The rectangle grown by `d` on every side (shrunk for negative `d`).
    pub fn inflate(&self, d: f32) -> Rect {
        Rect {
            min: self.min - Vec2::splat(d),
            max: self.max + Vec2::splat(d),
        }
    }

    /// True when the two rectangles share interior area (touching edges do not count).
    pub fn overlaps(&self, o: &Rect) -> bool {
        self.min.x < o.max.x && o.min.x < self.max.x && self.min.y < o.max.y && o.min.y < self.max.y
    }

    /// The smallest rectangle holding both.
    pub fn union(&self, o: &Rect) -> Rect {
        Rect {
            min: self.min.min(o.min),
            max: self.max.max(o.max),
        }
    }

    /// Euclidean distance from `p` to the rectangle (0 inside).
    pub fn distance(&self, p: Vec2) -> f32 {
        let d = (self.min - p).max(p - self.max).max(Vec2::ZERO);
        d.length()
    }
}

/// A rectangle on the floor plane rotated by `yaw` about +y (Habitat's heading convention).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrientedBox {
    /// Centre.
    pub center: Vec2,
    /// Half extents along the box's own x (width) and z (depth) axes.
    pub half: Vec2,
    /// Rotation about +y, radians.
    pub yaw: f32,
}

impl OrientedBox {
    /// The box's local x axis in the world.
    pub fn axis_x(&self) -> Vec2 {
        let (s, c) = self.yaw.sin_cos();
        Vec2::new(c, -s)
    }

    /// The box's local z axis in the world.
    pub fn axis_z(&self) -> Vec2 {
        let (s, c) = self.yaw.sin_cos();
        Vec2::new(s, c)
    }

    /// World point of a local point.
    pub fn to_world(&self, local: Vec2) -> Vec2 {
        self.center + self.axis_x() * local.x + self.axis_z() * local.y
    }

    /// Local coordinates of a world point.
    pub fn to_local(&self, p: Vec2) -> Vec2 {
        let d = p - self.center;
        Vec2::new(d.dot(self.axis_x()), d.dot(self.axis_z()))
    }

    /// The four corners, counter-clockwise in local coordinates.
    pub fn corners(&self) -> [Vec2; 4] {
        let h = self.half;
        [
            self.to_world(Vec2::new(-h.x, -h.y)),
            self.to_world(Vec2::new(h.x, -h.y)),
            self.to_world(Vec2::new(h.x, h.y)),
            self.to_world(Vec2::new(-h.x, h.y)),
        ]
    }

    /// The axis-aligned bounding rectangle.
    pub fn aabb(&self) -> Rect {
        let ax = self.axis_x() * self.half.x;
        let az = self.axis_z() * self.half.y;
        let e = Vec2::new(ax.x.abs() + az.x.abs(), ax.y.abs() + az.y.abs());
        Rect {
            min: self.center - e,
            max: self.center + e,
        }
    }

    /// Euclidean distance from `p` to the box (0 inside).
    pub fn distance(&self, p: Vec2) -> f32 {
        let l = self.to_local(p);
        let d = (l.abs() - self.half).max(Vec2::ZERO);
        d.length()
    }

    /// True when `p` is inside the box.
    pub fn contains(&self, p: Vec2) -> bool {
        let l = self.to_local(p).abs();
        l.x <= self.half.x && l.y <= self.half.y
    }

    /// True when the two boxes overlap (separating-axis test on the four axes).
    pub fn intersects(&self, o: &OrientedBox) -> bool {
        let axes = [self.axis_x(), self.axis_z(), o.axis_x(), o.axis_z()];
        let a = self.corners();
        let b = o.corners();
        axes.iter().all(|ax| {
            let (amin, amax) = project(&a, *ax);
            let (bmin, bmax) = project(&b, *ax);
            amin < bmax && bmin < amax
        })
    }

    /// Intersection of the ray `origin + s·dir` (any `dir`, not necessarily unit) with the box:
    /// `(s_in, s_out, entry normal, entry edge coordinate)`, or `None` when it misses or lies
    /// behind. The entry coordinate runs along the entered face, in metres, for texturing.
    pub fn ray(&self, origin: Vec2, dir: Vec2) -> Option<RayHit> {
        self.ray_with_axes(self.axis_x(), self.axis_z(), origin, dir)
    }

    /// [`OrientedBox::ray`] with the box's axes given (precomputed: `sin_cos` is the costly part).
    #[inline]
    pub fn ray_with_axes(&self, ax: Vec2, az: Vec2, origin: Vec2, dir: Vec2) -> Option<RayHit> {
        let d = origin - self.center;
        let o = Vec2::new(d.dot(ax), d.dot(az));
        let v = Vec2::new(dir.dot(ax), dir.dot(az));
        let mut s_in = f32::NEG_INFINITY;
        let mut s_out = f32::INFINITY;
        let mut axis_in = 0usize;
        for k in 0..2 {
            let (ok, vk, hk) = if k == 0 {
                (o.x, v.x, self.half.x)
            } else {
                (o.y, v.y, self.half.y)
            };
            if vk.abs() < 1e-12 {
                if ok.abs() > hk {
                    return None;
                }
                continue;
            }
            let inv = 1.0 / vk;
            let mut t0 = (-hk - ok) * inv;
            let mut t1 = (hk - ok) * inv;
            if t0 > t1 {
                std::mem::swap(&mut t0, &mut t1);
            }
            if t0 > s_in {
                s_in = t0;
                axis_in = k;
            }
            s_out = s_out.min(t1);
            if s_in > s_out {
                return None;
            }
        }
        if s_out <= 0.0 {
            return None;
        }
        let p = o + v * s_in;
        let (normal, u) = if axis_in == 0 {
            let sign = if v.x > 0.0 { -1.0 } else { 1.0 };
            (ax * sign, p.y)
        } else {
            let sign = if v.y > 0.0 { -1.0 } else { 1.0 };
            (az * sign, p.x)
        };
        Some(RayHit {
            s_in,
            s_out,
            normal,
            u,
        })
    }
}

/// Where a ray crosses a box: see [`OrientedBox::ray`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RayHit {
    /// Ray parameter at entry (may be negative when the origin is inside).
    pub s_in: f32,
    /// Ray parameter at exit.
    pub s_out: f32,
    /// Outward normal of the entered face.
    pub normal: Vec2,
    /// Coordinate along the entered face, metres.
    pub u: f32,
}

fn project(pts: &[Vec2; 4], ax: Vec2) -> (f32, f32) {
    let mut lo = f32::INFINITY;
    let mut hi = f32::NEG_INFINITY;
    for p in pts {
        let d = p.dot(ax);
        lo = lo.min(d);
        hi = hi.max(d);
    }
    (lo, hi)
}

/// `v.floor() as isize` without the libm call that `floor` is on a baseline x86-64 build:
/// the same value for every input, NaN and infinities included.
#[inline]
pub fn floor_isize(v: f32) -> isize {
    let t = v as isize;
    // Truncation rounds negatives up; step back one when it did (never for NaN or infinities,
    // whose casts saturate or give 0 as floor's would).
    if (t as f32) > v {
        t.saturating_sub(1)
    } else {
        t
    }
}

/// Distance from `p` to the segment `a`–`b`.
pub fn segment_distance(p: Vec2, a: Vec2, b: Vec2) -> f32 {
    let ab = b - a;
    let t = if ab.length_squared() > 0.0 {
        ((p - a).dot(ab) / ab.length_squared()).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (a + ab * t - p).length()
}

/// The forward direction on the floor plane of heading `theta` (heading 0 looks along −z).
pub fn heading_forward(theta: f32) -> Vec2 {
    let (s, c) = theta.sin_cos();
    Vec2::new(-s, -c)
}

/// The heading whose forward direction is `dir`.
pub fn heading_of(dir: Vec2) -> f32 {
    (-dir.x).atan2(-dir.y)
}

/// Wraps an angle to (−π, π].
pub fn wrap_angle(a: f32) -> f32 {
    let mut a = a % std::f32::consts::TAU;
    if a > std::f32::consts::PI {
        a -= std::f32::consts::TAU;
    } else if a <= -std::f32::consts::PI {
        a += std::f32::consts::TAU;
    }
    a
}

/// The unit quaternion `[x, y, z, w]` of a rotation by `theta` about +y.
pub fn heading_quaternion(theta: f32) -> [f32; 4] {
    let (s, c) = (theta * 0.5).sin_cos();
    [0.0, s, 0.0, c]
}

/// The heading about +y of a unit quaternion `[x, y, z, w]` (its yaw; roll and pitch ignored).
pub fn quaternion_heading(q: [f32; 4]) -> f32 {
    let [x, y, z, w] = q;
    // Rotate the forward vector (0, 0, -1) and read its direction on the floor.
    let fx = -(2.0 * (x * z + w * y));
    let fz = -(1.0 - 2.0 * (x * x + y * y));
    heading_of(Vec2::new(fx, fz))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f32::consts::{FRAC_PI_2, PI};

    #[test]
    fn floor_isize_is_floor_as_isize() {
        let mut v: Vec<f32> = vec![
            0.0,
            -0.0,
            0.5,
            -0.5,
            1.0,
            -1.0,
            2.999_999_8,
            -2.999_999_8,
            1e10,
            -1e10,
            3e19,
            -3e19,
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::MIN_POSITIVE,
            -f32::MIN_POSITIVE,
            8_388_607.5,
            -8_388_607.5,
            f32::MAX,
            f32::MIN,
        ];
        let mut rng = crate::rng::Rng::new(1);
        v.extend((0..10_000).map(|_| rng.range(-1000.0, 1000.0)));
        for x in v {
            assert_eq!(floor_isize(x), x.floor() as isize, "{x}");
        }
    }

    fn close(a: f32, b: f32) -> bool {
        (a - b).abs() < 1e-5
    }

    #[test]
    fn heading_convention_is_habitats() {
        let f = heading_forward(0.0);
        assert!(close(f.x, 0.0) && close(f.y, -1.0));
        // Turning left (+90°) from looking along -z looks along -x.
        let l = heading_forward(FRAC_PI_2);
        assert!(close(l.x, -1.0) && close(l.y, 0.0));
        for t in [-2.0f32, -0.3, 0.0, 1.0, 3.0] {
            assert!(close(wrap_angle(heading_of(heading_forward(t)) - t), 0.0));
            assert!(close(
                wrap_angle(quaternion_heading(heading_quaternion(t)) - t),
                0.0
            ));
        }
        let q = heading_quaternion(PI);
        assert!(close(q[1], 1.0) && close(q[3], 0.0));
    }

    #[test]
    fn oriented_box_ray_and_distance() {
        let b = OrientedBox {
            center: Vec2::new(2.0, 0.0),
            half: Vec2::new(0.5, 1.0),
            yaw: 0.0,
        };
        let h = b.ray(Vec2::ZERO, Vec2::new(1.0, 0.0)).unwrap();
        assert!(close(h.s_in, 1.5) && close(h.s_out, 2.5));
        assert!(close(h.normal.x, -1.0));
        assert!(b.ray(Vec2::ZERO, Vec2::new(-1.0, 0.0)).is_none());
        assert!(b.ray(Vec2::new(0.0, 5.0), Vec2::new(1.0, 0.0)).is_none());
        assert!(close(b.distance(Vec2::ZERO), 1.5));
        assert!(close(b.distance(Vec2::new(2.0, 0.5)), 0.0));
        let r = OrientedBox {
            yaw: FRAC_PI_2,
            ..b
        };
        // Rotated 90°: the long side now lies along x.
        assert!(close(r.distance(Vec2::new(0.0, 0.0)), 1.0));
        let a = r.aabb();
        assert!(close(a.width(), 2.0) && close(a.depth(), 1.0));
        assert!(b.intersects(&r));
        let far = OrientedBox {
            center: Vec2::new(9.0, 9.0),
            ..b
        };
        assert!(!b.intersects(&far));
    }

    #[test]
    fn rect_basics() {
        let r = Rect::new(Vec2::new(1.0, 2.0), Vec2::new(0.0, 0.0));
        assert!(close(r.area(), 2.0));
        assert!(r.contains(Vec2::new(0.5, 1.0)));
        assert!(close(r.distance(Vec2::new(2.0, 1.0)), 1.0));
        let s = Rect::new(Vec2::new(1.0, 0.0), Vec2::new(2.0, 2.0));
        assert!(!r.overlaps(&s), "touching edges do not overlap");
        assert!(close(
            segment_distance(Vec2::new(0.0, 1.0), Vec2::ZERO, Vec2::new(2.0, 0.0)),
            1.0
        ));
    }
}
