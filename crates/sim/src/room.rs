//! Room types of a generated home.

use serde::{Deserialize, Serialize};

/// The type of a room. Names match the words used in goals ("kitchen sink", "bathroom sink").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RoomType {
    /// Kitchen: stove, refrigerator, counters, a sink.
    Kitchen,
    /// Living room: sofas, a TV, a fireplace.
    LivingRoom,
    /// Dining room: a table with chairs.
    DiningRoom,
    /// Bedroom: a bed, a dresser, clothes.
    Bedroom,
    /// Bathroom: toilet, sink, shower or bathtub, towels.
    Bathroom,
    /// Office: desk, chair, shelves.
    Office,
    /// Hallway: a corridor connecting rooms.
    Hallway,
}

impl RoomType {
    /// Every room type, in a fixed order.
    pub const ALL: [RoomType; 7] = [
        RoomType::Kitchen,
        RoomType::LivingRoom,
        RoomType::DiningRoom,
        RoomType::Bedroom,
        RoomType::Bathroom,
        RoomType::Office,
        RoomType::Hallway,
    ];

    /// The snake_case name (as in JSON and recordings).
    pub fn name(self) -> &'static str {
        match self {
            RoomType::Kitchen => "kitchen",
            RoomType::LivingRoom => "living_room",
            RoomType::DiningRoom => "dining_room",
            RoomType::Bedroom => "bedroom",
            RoomType::Bathroom => "bathroom",
            RoomType::Office => "office",
            RoomType::Hallway => "hallway",
        }
    }

    /// Parses a snake_case name, or the plain words used in text goals ("living room").
    pub fn from_name(name: &str) -> Option<RoomType> {
        let n = name.trim().to_ascii_lowercase().replace([' ', '-'], "_");
        RoomType::ALL
            .into_iter()
            .find(|r| r.name() == n)
            .or(match n.as_str() {
                "lounge" => Some(RoomType::LivingRoom),
                "study" => Some(RoomType::Office),
                "corridor" | "hall" => Some(RoomType::Hallway),
                "restroom" | "washroom" => Some(RoomType::Bathroom),
                _ => None,
            })
    }

    /// The colour this room type gets on top-down maps.
    pub fn map_color(self) -> [u8; 3] {
        match self {
            RoomType::Kitchen => [244, 204, 140],
            RoomType::LivingRoom => [170, 210, 160],
            RoomType::DiningRoom => [230, 180, 170],
            RoomType::Bedroom => [170, 190, 235],
            RoomType::Bathroom => [150, 215, 225],
            RoomType::Office => [215, 190, 230],
            RoomType::Hallway => [215, 215, 205],
        }
    }
}

impl std::fmt::Display for RoomType {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_aliases() {
        for r in RoomType::ALL {
            assert_eq!(RoomType::from_name(r.name()), Some(r));
        }
        assert_eq!(
            RoomType::from_name("Living Room"),
            Some(RoomType::LivingRoom)
        );
        assert_eq!(RoomType::from_name("study"), Some(RoomType::Office));
        assert_eq!(RoomType::from_name("garage"), None);
    }
}
