//! Object categories and the room priors that place them.
//!
//! The categories are the 21 of MP3D ObjectNav (which contain HM3D's six) plus the four that the
//! ZSON paper's qualitative study asks for (stove, refrigerator, desk, dresser). The table
//! [`PRIORS`] is the one place that says where each category stands, how big it is and how it looks;
//! docs/ARCHITECTURE.md shows it as a table.

use serde::{Deserialize, Serialize};

use crate::room::RoomType;

/// An object category.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[allow(missing_docs)]
pub enum Category {
    Chair,
    Table,
    Picture,
    Cabinet,
    Cushion,
    Sofa,
    Bed,
    ChestOfDrawers,
    Plant,
    Sink,
    Toilet,
    Stool,
    Towel,
    TvMonitor,
    Shower,
    Bathtub,
    Counter,
    Fireplace,
    GymEquipment,
    Seating,
    Clothes,
    Stove,
    Refrigerator,
    Desk,
    Dresser,
}

impl Category {
    /// Every category, in a fixed order (the order of [`PRIORS`]).
    pub const ALL: [Category; 25] = [
        Category::Chair,
        Category::Table,
        Category::Picture,
        Category::Cabinet,
        Category::Cushion,
        Category::Sofa,
        Category::Bed,
        Category::ChestOfDrawers,
        Category::Plant,
        Category::Sink,
        Category::Toilet,
        Category::Stool,
        Category::Towel,
        Category::TvMonitor,
        Category::Shower,
        Category::Bathtub,
        Category::Counter,
        Category::Fireplace,
        Category::GymEquipment,
        Category::Seating,
        Category::Clothes,
        Category::Stove,
        Category::Refrigerator,
        Category::Desk,
        Category::Dresser,
    ];

    /// HM3D ObjectNav's six goal categories.
    pub const HM3D: [Category; 6] = [
        Category::Chair,
        Category::Bed,
        Category::Plant,
        Category::Toilet,
        Category::TvMonitor,
        Category::Sofa,
    ];

    /// MP3D ObjectNav's 21 goal categories: the first 21 of [`Category::ALL`].
    pub const MP3D: [Category; 21] = {
        let mut out = [Category::Chair; 21];
        let mut i = 0;
        while i < 21 {
            out[i] = Category::ALL[i];
            i += 1;
        }
        out
    };

    /// The snake_case name used in datasets and recordings (Habitat's spelling).
    pub fn name(self) -> &'static str {
        match self {
            Category::Chair => "chair",
            Category::Table => "table",
            Category::Picture => "picture",
            Category::Cabinet => "cabinet",
            Category::Cushion => "cushion",
            Category::Sofa => "sofa",
            Category::Bed => "bed",
            Category::ChestOfDrawers => "chest_of_drawers",
            Category::Plant => "plant",
            Category::Sink => "sink",
            Category::Toilet => "toilet",
            Category::Stool => "stool",
            Category::Towel => "towel",
            Category::TvMonitor => "tv_monitor",
            Category::Shower => "shower",
            Category::Bathtub => "bathtub",
            Category::Counter => "counter",
            Category::Fireplace => "fireplace",
            Category::GymEquipment => "gym_equipment",
            Category::Seating => "seating",
            Category::Clothes => "clothes",
            Category::Stove => "stove",
            Category::Refrigerator => "refrigerator",
            Category::Desk => "desk",
            Category::Dresser => "dresser",
        }
    }

    /// Parses a category name (snake_case, or with spaces: "chest of drawers").
    pub fn from_name(name: &str) -> Option<Category> {
        let n = name.trim().to_ascii_lowercase().replace([' ', '-'], "_");
        Category::ALL.into_iter().find(|c| c.name() == n)
    }

    /// Index in [`Category::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }

    /// This category's row of [`PRIORS`].
    pub fn prior(self) -> &'static CategoryPrior {
        &PRIORS[self.index()]
    }
}

impl std::fmt::Display for Category {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Where an object of a category stands.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Placement {
    /// On the floor, back against a wall (most furniture).
    AgainstWall,
    /// On the floor in a room corner (shower, plant).
    Corner,
    /// On the floor away from the walls (dining tables, gym equipment).
    Free,
    /// Hung on a wall, its bottom edge this high above the floor (pictures, towels).
    OnWall {
        /// Height of the bottom edge, metres.
        bottom: f32,
    },
    /// Placed on top of an object of another category (cushions on sofas, a TV on a cabinet);
    /// if the room has none, it is placed against a wall at floor level instead.
    OnTop(Category),
}

/// One row of the priors table: size, placement, rooms and palette of a category.
#[derive(Debug, Clone)]
pub struct CategoryPrior {
    /// The category.
    pub category: Category,
    /// Width (along the wall it stands at), in metres: (min, max).
    pub width: (f32, f32),
    /// Height above its base, metres: (min, max).
    pub height: (f32, f32),
    /// Depth (away from the wall), metres: (min, max).
    pub depth: (f32, f32),
    /// Where it stands.
    pub placement: Placement,
    /// The rooms it appears in, with the expected number of instances per room of that type.
    pub rooms: &'static [(RoomType, f32)],
    /// Base colours an instance picks from (then varied slightly).
    pub palette: &'static [[u8; 3]],
}

use Placement::*;
use RoomType::*;

const WOOD: &[[u8; 3]] = &[[120, 82, 50], [150, 108, 68], [95, 64, 40], [176, 140, 98]];
const PAINTED: &[[u8; 3]] = &[
    [235, 232, 225],
    [60, 62, 66],
    [180, 170, 150],
    [110, 125, 140],
];
const FABRIC: &[[u8; 3]] = &[
    [96, 110, 140],
    [140, 60, 55],
    [90, 120, 90],
    [170, 160, 140],
    [70, 70, 75],
];
const CERAMIC: &[[u8; 3]] = &[[240, 240, 238], [225, 228, 230]];
const STEEL: &[[u8; 3]] = &[[200, 202, 205], [230, 230, 228], [60, 60, 62]];
const BRIGHT: &[[u8; 3]] = &[
    [200, 60, 60],
    [60, 120, 200],
    [230, 190, 60],
    [80, 170, 110],
    [220, 130, 170],
];

/// The priors table, one row per category in [`Category::ALL`] order.
pub static PRIORS: [CategoryPrior; 25] = [
    CategoryPrior {
        category: Category::Chair,
        width: (0.42, 0.55),
        height: (0.8, 1.0),
        depth: (0.42, 0.55),
        placement: Free,
        rooms: &[
            (DiningRoom, 4.0),
            (Kitchen, 1.0),
            (Office, 1.0),
            (LivingRoom, 0.6),
            (Bedroom, 0.4),
        ],
        palette: WOOD,
    },
    CategoryPrior {
        category: Category::Table,
        width: (0.8, 1.8),
        height: (0.7, 0.78),
        depth: (0.7, 1.0),
        placement: Free,
        rooms: &[(DiningRoom, 1.0), (Kitchen, 0.5), (LivingRoom, 0.6)],
        palette: WOOD,
    },
    CategoryPrior {
        category: Category::Picture,
        width: (0.4, 1.1),
        height: (0.3, 0.8),
        depth: (0.03, 0.05),
        placement: OnWall { bottom: 1.2 },
        rooms: &[
            (LivingRoom, 1.5),
            (Bedroom, 1.0),
            (DiningRoom, 1.0),
            (Hallway, 0.8),
            (Office, 0.6),
        ],
        palette: BRIGHT,
    },
    CategoryPrior {
        category: Category::Cabinet,
        width: (0.6, 1.2),
        height: (0.8, 1.9),
        depth: (0.4, 0.55),
        placement: AgainstWall,
        rooms: &[
            (Kitchen, 1.0),
            (LivingRoom, 0.5),
            (Office, 0.6),
            (Bathroom, 0.3),
            (Hallway, 0.3),
            (DiningRoom, 0.4),
        ],
        palette: PAINTED,
    },
    CategoryPrior {
        category: Category::Cushion,
        width: (0.35, 0.5),
        height: (0.12, 0.18),
        depth: (0.3, 0.45),
        placement: OnTop(Category::Sofa),
        rooms: &[(LivingRoom, 1.5), (Bedroom, 0.3)],
        palette: BRIGHT,
    },
    CategoryPrior {
        category: Category::Sofa,
        width: (1.6, 2.4),
        height: (0.8, 0.95),
        depth: (0.85, 1.0),
        placement: AgainstWall,
        rooms: &[(LivingRoom, 1.3), (Office, 0.15)],
        palette: FABRIC,
    },
    CategoryPrior {
        category: Category::Bed,
        width: (1.0, 1.8),
        height: (0.9, 1.2),
        depth: (1.9, 2.1),
        placement: AgainstWall,
        rooms: &[(Bedroom, 1.0)],
        palette: FABRIC,
    },
    CategoryPrior {
        category: Category::ChestOfDrawers,
        width: (0.5, 0.8),
        height: (0.8, 1.2),
        depth: (0.4, 0.5),
        placement: AgainstWall,
        rooms: &[(Bedroom, 0.6), (Hallway, 0.3), (LivingRoom, 0.2)],
        palette: WOOD,
    },
    CategoryPrior {
        category: Category::Plant,
        width: (0.3, 0.6),
        height: (0.5, 1.6),
        depth: (0.3, 0.6),
        placement: Corner,
        rooms: &[
            (LivingRoom, 0.8),
            (Office, 0.5),
            (Hallway, 0.4),
            (Bedroom, 0.3),
            (DiningRoom, 0.4),
            (Kitchen, 0.2),
        ],
        palette: &[[70, 140, 60], [50, 110, 55], [95, 150, 70]],
    },
    CategoryPrior {
        category: Category::Sink,
        width: (0.5, 0.9),
        height: (0.85, 0.9),
        depth: (0.45, 0.6),
        placement: AgainstWall,
        rooms: &[(Kitchen, 1.0), (Bathroom, 1.0)],
        palette: CERAMIC,
    },
    CategoryPrior {
        category: Category::Toilet,
        width: (0.38, 0.45),
        height: (0.75, 0.85),
        depth: (0.6, 0.7),
        placement: AgainstWall,
        rooms: &[(Bathroom, 1.0)],
        palette: CERAMIC,
    },
    CategoryPrior {
        category: Category::Stool,
        width: (0.3, 0.4),
        height: (0.45, 0.75),
        depth: (0.3, 0.4),
        placement: Free,
        rooms: &[(Kitchen, 0.7), (Bathroom, 0.2), (LivingRoom, 0.2)],
        palette: WOOD,
    },
    CategoryPrior {
        category: Category::Towel,
        width: (0.3, 0.6),
        height: (0.5, 0.8),
        depth: (0.04, 0.06),
        placement: OnWall { bottom: 0.9 },
        rooms: &[(Bathroom, 1.5), (Kitchen, 0.3)],
        palette: BRIGHT,
    },
    CategoryPrior {
        category: Category::TvMonitor,
        width: (0.8, 1.4),
        height: (0.5, 0.8),
        depth: (0.06, 0.1),
        placement: OnTop(Category::Cabinet),
        rooms: &[(LivingRoom, 1.0), (Bedroom, 0.3), (Office, 0.6)],
        palette: &[[25, 25, 28], [40, 40, 45]],
    },
    CategoryPrior {
        category: Category::Shower,
        width: (0.8, 1.0),
        height: (1.9, 2.1),
        depth: (0.8, 1.0),
        placement: Corner,
        rooms: &[(Bathroom, 0.6)],
        palette: &[[200, 225, 235], [215, 230, 230]],
    },
    CategoryPrior {
        category: Category::Bathtub,
        width: (1.5, 1.8),
        height: (0.5, 0.6),
        depth: (0.7, 0.8),
        placement: AgainstWall,
        rooms: &[(Bathroom, 0.5)],
        palette: CERAMIC,
    },
    CategoryPrior {
        category: Category::Counter,
        width: (1.2, 2.4),
        height: (0.88, 0.92),
        depth: (0.6, 0.65),
        placement: AgainstWall,
        rooms: &[(Kitchen, 1.5)],
        palette: &[[205, 200, 190], [70, 70, 72], [180, 150, 120]],
    },
    CategoryPrior {
        category: Category::Fireplace,
        width: (1.0, 1.6),
        height: (1.0, 1.3),
        depth: (0.4, 0.5),
        placement: AgainstWall,
        rooms: &[(LivingRoom, 0.4)],
        palette: &[[150, 90, 70], [180, 175, 165], [120, 118, 115]],
    },
    CategoryPrior {
        category: Category::GymEquipment,
        width: (0.7, 0.9),
        height: (1.2, 1.5),
        depth: (1.6, 1.9),
        placement: Free,
        rooms: &[(Office, 0.2), (LivingRoom, 0.1), (Bedroom, 0.1)],
        palette: STEEL,
    },
    CategoryPrior {
        category: Category::Seating,
        width: (0.7, 1.0),
        height: (0.75, 0.95),
        depth: (0.7, 0.9),
        placement: AgainstWall,
        rooms: &[
            (LivingRoom, 0.8),
            (Bedroom, 0.3),
            (Office, 0.3),
            (Hallway, 0.2),
        ],
        palette: FABRIC,
    },
    CategoryPrior {
        category: Category::Clothes,
        width: (0.8, 1.2),
        height: (1.5, 1.7),
        depth: (0.4, 0.5),
        placement: AgainstWall,
        rooms: &[(Bedroom, 0.6), (Hallway, 0.2)],
        palette: BRIGHT,
    },
    CategoryPrior {
        category: Category::Stove,
        width: (0.6, 0.76),
        height: (0.88, 0.92),
        depth: (0.6, 0.65),
        placement: AgainstWall,
        rooms: &[(Kitchen, 1.0)],
        palette: STEEL,
    },
    CategoryPrior {
        category: Category::Refrigerator,
        width: (0.6, 0.9),
        height: (1.7, 1.9),
        depth: (0.65, 0.75),
        placement: AgainstWall,
        rooms: &[(Kitchen, 1.0)],
        palette: STEEL,
    },
    CategoryPrior {
        category: Category::Desk,
        width: (1.0, 1.6),
        height: (0.72, 0.76),
        depth: (0.55, 0.75),
        placement: AgainstWall,
        rooms: &[(Office, 1.0), (Bedroom, 0.4)],
        palette: WOOD,
    },
    CategoryPrior {
        category: Category::Dresser,
        width: (1.0, 1.6),
        height: (0.75, 0.95),
        depth: (0.45, 0.55),
        placement: AgainstWall,
        rooms: &[(Bedroom, 0.8), (LivingRoom, 0.15)],
        palette: WOOD,
    },
];

/// The priors table as Markdown (docs/ARCHITECTURE.md holds exactly this; a test checks it).
pub fn priors_markdown() -> String {
    let mut s = String::from(
        "| category | placement | width × height × depth (m) | rooms (expected count per room) |\n|---|---|---|---|\n",
    );
    for p in &PRIORS {
        let placement = match p.placement {
            Placement::AgainstWall => "against a wall".to_string(),
            Placement::Corner => "in a corner".to_string(),
            Placement::Free => "free-standing".to_string(),
            Placement::OnWall { bottom } => format!("on a wall, {bottom} m up"),
            Placement::OnTop(c) => format!("on a {c}"),
        };
        let rooms: Vec<String> = p.rooms.iter().map(|(r, n)| format!("{r} {n}")).collect();
        s.push_str(&format!(
            "| {} | {} | {}–{} × {}–{} × {}–{} | {} |\n",
            p.category,
            placement,
            p.width.0,
            p.width.1,
            p.height.0,
            p.height.1,
            p.depth.0,
            p.depth.1,
            rooms.join(", ")
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn architecture_doc_shows_the_priors_table() {
        let doc = include_str!("../../../docs/ARCHITECTURE.md");
        let table = priors_markdown();
        assert!(
            doc.contains(&table),
            "docs/ARCHITECTURE.md must contain the priors table exactly:\n{table}"
        );
    }

    #[test]
    fn priors_table_is_in_category_order() {
        for (i, c) in Category::ALL.into_iter().enumerate() {
            assert_eq!(PRIORS[i].category, c, "row {i}");
            assert_eq!(c.index(), i);
            let p = c.prior();
            assert!(p.width.0 <= p.width.1 && p.height.0 <= p.height.1 && p.depth.0 <= p.depth.1);
            assert!(!p.rooms.is_empty() && !p.palette.is_empty());
        }
    }

    #[test]
    fn names_round_trip() {
        for c in Category::ALL {
            assert_eq!(Category::from_name(c.name()), Some(c));
        }
        assert_eq!(
            Category::from_name("chest of drawers"),
            Some(Category::ChestOfDrawers)
        );
        assert_eq!(Category::from_name("TV_monitor"), Some(Category::TvMonitor));
        assert_eq!(Category::from_name("spaceship"), None);
    }

    #[test]
    fn benchmark_sets_are_subsets() {
        for c in Category::HM3D {
            assert!(Category::MP3D.contains(&c));
        }
        assert_eq!(Category::MP3D.len(), 21);
    }

    #[test]
    fn kitchen_items_only_in_kitchens_and_toilets_in_bathrooms() {
        assert!(
            Category::Stove
                .prior()
                .rooms
                .iter()
                .all(|(r, _)| *r == Kitchen)
        );
        assert!(
            Category::Toilet
                .prior()
                .rooms
                .iter()
                .all(|(r, _)| *r == Bathroom)
        );
        assert!(Category::Table.prior().rooms.len() > 1);
    }
}
