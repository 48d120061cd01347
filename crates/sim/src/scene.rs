//! A house: rooms, doors, free-standing walls and objects. This is what is saved as scene JSON and
//! what the generator makes; [`crate::geometry::SceneGeometry`] turns it into prisms to render and
//! collide with.

use serde::{Deserialize, Serialize};

use crate::category::Category;
use crate::geom::{OrientedBox, Rect, Vec2};
use crate::material::Material;
use crate::room::RoomType;

/// Version of the scene JSON layout.
pub const SCENE_FORMAT_VERSION: u32 = 1;

/// A room: an axis-aligned rectangle whose edges carry the walls (centred on the edge).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Room {
    /// The room type.
    pub kind: RoomType,
    /// Minimum corner `[x, z]`, metres.
    pub min: [f32; 2],
    /// Maximum corner `[x, z]`, metres.
    pub max: [f32; 2],
    /// Floor material.
    pub floor: Material,
    /// Floor base colour.
    pub floor_color: [u8; 3],
    /// Wall material (the wall faces inside this room).
    pub wall: Material,
    /// Wall base colour.
    pub wall_color: [u8; 3],
}

impl Room {
    /// The room's rectangle.
    pub fn rect(&self) -> Rect {
        Rect::new(Vec2::from(self.min), Vec2::from(self.max))
    }
}

/// A doorway: a gap in the wall shared by two rooms, centred at `center`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Door {
    /// Centre of the gap `[x, z]`; it lies on the shared wall line.
    pub center: [f32; 2],
    /// Clear width, metres.
    pub width: f32,
}

/// A free-standing wall segment (for hand-made layouts), full height.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FreeWall {
    /// One end `[x, z]`.
    pub from: [f32; 2],
    /// The other end `[x, z]`.
    pub to: [f32; 2],
}

/// An object instance. Its shape (the boxes it is built from) follows from its category, size,
/// room type and `variant`, see the simulator's `shapes` module.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Object {
    /// The category.
    pub category: Category,
    /// Index of the room it is in.
    pub room: usize,
    /// Footprint centre `[x, z]`.
    pub center: [f32; 2],
    /// Rotation about +y; the object's front faces along the heading `yaw`.
    pub yaw: f32,
    /// Width (local x), height, depth (local z), metres.
    pub size: [f32; 3],
    /// Height of its base above the floor (0 on the floor; on a wall or on another object above).
    #[serde(default)]
    pub base: f32,
    /// Base colour.
    pub color: [u8; 3],
    /// Shape and appearance variant.
    #[serde(default)]
    pub variant: u32,
}

impl Object {
    /// The footprint on the floor.
    pub fn footprint(&self) -> OrientedBox {
        OrientedBox {
            center: Vec2::from(self.center),
            half: Vec2::new(self.size[0] * 0.5, self.size[2] * 0.5),
            yaw: self.yaw,
        }
    }

    /// Height of its top above the floor.
    pub fn top(&self) -> f32 {
        self.base + self.size[1]
    }
}

/// A house.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scene {
    /// Scene id, e.g. `synth/val/3` for generated houses.
    pub id: String,
    /// Scene JSON layout version.
    #[serde(default = "default_format")]
    pub format: u32,
    /// Version of the generator that made it (0 for hand-made scenes).
    #[serde(default)]
    pub generator_version: u32,
    /// Wall (and ceiling) height, metres.
    pub wall_height: f32,
    /// Wall thickness, metres.
    pub wall_thickness: f32,
    /// Height of doorway openings (a lintel fills the wall above).
    #[serde(default = "default_door_height")]
    pub door_height: f32,
    /// The rooms; they must not overlap.
    pub rooms: Vec<Room>,
    /// Doorways between rooms.
    pub doors: Vec<Door>,
    /// Free-standing walls.
    #[serde(default)]
    pub free_walls: Vec<FreeWall>,
    /// Objects.
    pub objects: Vec<Object>,
}

fn default_format() -> u32 {
    SCENE_FORMAT_VERSION
}

fn default_door_height() -> f32 {
    2.1
}

/// A scene that cannot be used, with the reason.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// Reading or parsing the file failed.
    #[error("{path}: {message}")]
    File {
        /// The file.
        path: String,
        /// What went wrong.
        message: String,
    },
    /// The layout breaks a rule.
    #[error("scene {scene}: {message}")]
    Invalid {
        /// The scene id.
        scene: String,
        /// Which rule, and where.
        message: String,
    },
}

impl Scene {
    /// The bounding rectangle of all rooms.
    pub fn bounds(&self) -> Rect {
        let mut it = self.rooms.iter().map(Room::rect);
        let first = it.next().unwrap_or(Rect::new(Vec2::ZERO, Vec2::ZERO));
        it.fold(first, |a, r| a.union(&r))
    }

    /// Total floor area of the rooms, m².
    pub fn area(&self) -> f32 {
        self.rooms.iter().map(|r| r.rect().area()).sum()
    }

    /// Index of the room containing `p`, if any.
    pub fn room_at(&self, p: Vec2) -> Option<usize> {
        self.rooms.iter().position(|r| r.rect().contains(p))
    }

    /// Checks the geometric rules that do not need navigation: sane sizes, rooms that do not
    /// overlap, doors on a wall shared by two rooms, objects inside their room.
    /// Reachability is checked when a house is loaded from a file ([`crate::load::scene`]).
    pub fn validate(&self) -> Result<(), SceneError> {
        let bad = |message: String| SceneError::Invalid {
            scene: self.id.clone(),
            message,
        };
        if self.rooms.is_empty() {
            return Err(bad("has no rooms".into()));
        }
        if !(1.5..=10.0).contains(&self.wall_height) {
            return Err(bad(format!(
                "wall_height {} is outside 1.5–10 m",
                self.wall_height
            )));
        }
        if !(0.01..=0.5).contains(&self.wall_thickness) {
            return Err(bad(format!(
                "wall_thickness {} is outside 0.01–0.5 m",
                self.wall_thickness
            )));
        }
        if !(self.door_height > 1.0 && self.door_height <= self.wall_height) {
            return Err(bad(format!(
                "door_height {} must be above 1 m and at most wall_height",
                self.door_height
            )));
        }
        for (i, r) in self.rooms.iter().enumerate() {
            let rect = r.rect();
            let big_enough = rect.width() >= 0.5 && rect.depth() >= 0.5 && rect.area().is_finite();
            if !big_enough {
                return Err(bad(format!(
                    "room {i} ({}) is smaller than 0.5 m on a side",
                    r.kind
                )));
            }
            for (j, o) in self.rooms.iter().enumerate().skip(i + 1) {
                if rect.inflate(-1e-3).overlaps(&o.rect()) {
                    return Err(bad(format!(
                        "rooms {i} ({}) and {j} ({}) overlap",
                        r.kind, o.kind
                    )));
                }
            }
        }
        for (k, d) in self.doors.iter().enumerate() {
            if !(0.3..=3.0).contains(&d.width) {
                return Err(bad(format!(
                    "door {k} has width {} (expected 0.3–3 m)",
                    d.width
                )));
            }
            if self.door_rooms(d).is_none() {
                return Err(bad(format!(
                    "door {k} at [{}, {}] does not lie on a wall shared by two rooms with room for its width",
                    d.center[0], d.center[1]
                )));
            }
        }
        for (k, o) in self.objects.iter().enumerate() {
            let Some(room) = self.rooms.get(o.room) else {
                return Err(bad(format!(
                    "object {k} ({}) names room {} of {}",
                    o.category,
                    o.room,
                    self.rooms.len()
                )));
            };
            if o.size.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
                return Err(bad(format!(
                    "object {k} ({}) has a non-positive size",
                    o.category
                )));
            }
            let inside = room.rect().inflate(1e-3);
            if let Some(c) = o
                .footprint()
                .corners()
                .iter()
                .find(|c| !inside.contains(**c))
            {
                return Err(bad(format!(
                    "object {k} ({}) reaches outside its room {} ({}) at [{:.2}, {:.2}]",
                    o.category, o.room, room.kind, c.x, c.y
                )));
            }
            if o.top() > self.wall_height + 1e-3 {
                return Err(bad(format!(
                    "object {k} ({}) is taller than the walls",
                    o.category
                )));
            }
        }
        Ok(())
    }

    /// The two rooms a door joins and the shared wall line: `(room a, room b, vertical)` where
    /// `vertical` means the wall runs along z (constant x). `None` when the door is not on a shared
    /// wall or the shared stretch is too short for its width.
    pub fn door_rooms(&self, d: &Door) -> Option<(usize, usize, bool)> {
        let c = Vec2::from(d.center);
        let eps = 1e-3;
        for (i, a) in self.rooms.iter().enumerate() {
            let ra = a.rect();
            for (j, b) in self.rooms.iter().enumerate().skip(i + 1) {
                let rb = b.rect();
                // Shared vertical line (constant x)?
                for (x, vertical) in [
                    (ra.max.x, true),
                    (ra.min.x, true),
                    (ra.max.y, false),
                    (ra.min.y, false),
                ] {
                    let (on_b, lo, hi, along) = if vertical {
                        let on_b = (rb.min.x - x).abs() < eps || (rb.max.x - x).abs() < eps;
                        (on_b, ra.min.y.max(rb.min.y), ra.max.y.min(rb.max.y), c.y)
                    } else {
                        let on_b = (rb.min.y - x).abs() < eps || (rb.max.y - x).abs() < eps;
                        (on_b, ra.min.x.max(rb.min.x), ra.max.x.min(rb.max.x), c.x)
                    };
                    let across = if vertical { c.x } else { c.y };
                    if on_b
                        && (across - x).abs() < eps
                        && along - d.width * 0.5 >= lo + 0.05
                        && along + d.width * 0.5 <= hi - 0.05
                    {
                        return Some((i, j, vertical));
                    }
                }
            }
        }
        None
    }

    /// Writes the scene as pretty JSON.
    pub fn to_json(&self) -> String {
        // Serialising plain data with finite floats cannot fail.
        serde_json::to_string_pretty(self).unwrap_or_default()
    }

    /// Parses and validates scene JSON.
    pub fn from_json(text: &str, origin: &str) -> Result<Scene, SceneError> {
        let scene: Scene = serde_json::from_str(text).map_err(|e| SceneError::File {
            path: origin.to_string(),
            message: format!("not a zson scene: {e}"),
        })?;
        if scene.format != SCENE_FORMAT_VERSION {
            return Err(SceneError::File {
                path: origin.to_string(),
                message: format!(
                    "scene format {} (this zson reads format {SCENE_FORMAT_VERSION})",
                    scene.format
                ),
            });
        }
        scene.validate().map_err(|e| SceneError::File {
            path: origin.to_string(),
            message: e.to_string(),
        })?;
        Ok(scene)
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// Two 4×3 rooms side by side joined by a 0.9 m door at x = 4.
    pub fn two_rooms() -> Scene {
        let room = |kind, min: [f32; 2], max: [f32; 2]| Room {
            kind,
            min,
            max,
            floor: Material::Wood,
            floor_color: [150, 110, 70],
            wall: Material::Paint,
            wall_color: [230, 230, 220],
        };
        Scene {
            id: "test/two_rooms".into(),
            format: SCENE_FORMAT_VERSION,
            generator_version: 0,
            wall_height: 2.6,
            wall_thickness: 0.1,
            door_height: 2.1,
            rooms: vec![
                room(RoomType::LivingRoom, [0.0, 0.0], [4.0, 3.0]),
                room(RoomType::Kitchen, [4.0, 0.0], [8.0, 3.0]),
            ],
            doors: vec![Door {
                center: [4.0, 1.5],
                width: 0.9,
            }],
            free_walls: vec![],
            objects: vec![],
        }
    }

    #[test]
    fn valid_layout_passes_and_round_trips() {
        let s = two_rooms();
        s.validate().unwrap();
        assert_eq!(s.door_rooms(&s.doors[0]), Some((0, 1, true)));
        let back = Scene::from_json(&s.to_json(), "mem").unwrap();
        assert_eq!(back, s);
        assert!((s.area() - 24.0).abs() < 1e-4);
        assert_eq!(s.room_at(Vec2::new(5.0, 1.0)), Some(1));
    }

    #[test]
    fn overlapping_rooms_are_refused() {
        let mut s = two_rooms();
        s.rooms[1].min = [3.0, 0.0];
        let e = s.validate().unwrap_err().to_string();
        assert!(e.contains("overlap"), "{e}");
    }

    #[test]
    fn door_off_any_shared_wall_is_refused() {
        let mut s = two_rooms();
        s.doors[0].center = [2.0, 1.5];
        let e = s.validate().unwrap_err().to_string();
        assert!(e.contains("door 0"), "{e}");
    }

    #[test]
    fn object_outside_its_room_is_refused() {
        let mut s = two_rooms();
        s.objects.push(Object {
            category: Category::Sofa,
            room: 0,
            center: [3.9, 1.0],
            yaw: 0.0,
            size: [2.0, 0.9, 0.9],
            base: 0.0,
            color: [90, 90, 90],
            variant: 0,
        });
        let e = s.validate().unwrap_err().to_string();
        assert!(e.contains("outside its room"), "{e}");
    }

    #[test]
    fn bad_json_names_the_origin() {
        let e = Scene::from_json("{\"id\": 3}", "houses/a.json")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("houses/a.json:"), "{e}");
    }
}
