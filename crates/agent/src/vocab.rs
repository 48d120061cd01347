//! The words of zson's goals: what a word names (a category or a room, by its own name or a
//! synonym), the look-alike families, and the phrases that name each category and room. The
//! `concept` encoder reads texts with them and zclip's captions are written with them, so a
//! caption and a goal text mean the same thing to both.

use zson_sim::category::Category;
use zson_sim::room::RoomType;

/// What a word or phrase names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Meaning {
    /// An object category.
    Object(Category),
    /// A room type.
    Room(RoomType),
}

impl Meaning {
    /// The snake_case name of the category or room.
    pub fn name(self) -> &'static str {
        match self {
            Meaning::Object(c) => c.name(),
            Meaning::Room(r) => r.name(),
        }
    }
}

/// Look-alike families: categories that look alike in real homes and here.
pub const FAMILIES: [(&str, &[Category]); 3] = [
    (
        "storage",
        &[
            Category::Dresser,
            Category::Cabinet,
            Category::ChestOfDrawers,
        ],
    ),
    ("table_like", &[Category::Desk, Category::Table]),
    ("seat_like", &[Category::Sofa, Category::Seating]),
];

/// Words that name a category or a room other than by its own name.
pub const SYNONYMS: [(&str, &str); 33] = [
    ("couch", "sofa"),
    ("settee", "sofa"),
    ("tv", "tv_monitor"),
    ("television", "tv_monitor"),
    ("monitor", "tv_monitor"),
    ("screen", "tv_monitor"),
    ("fridge", "refrigerator"),
    ("oven", "stove"),
    ("cooker", "stove"),
    ("drawers", "chest_of_drawers"),
    ("houseplant", "plant"),
    ("flowers", "plant"),
    ("bath", "bathtub"),
    ("tub", "bathtub"),
    ("wc", "toilet"),
    ("lavatory", "toilet"),
    ("painting", "picture"),
    ("photo", "picture"),
    ("poster", "picture"),
    ("armchair", "chair"),
    ("bench", "seating"),
    ("wardrobe", "cabinet"),
    ("cupboard", "cabinet"),
    ("treadmill", "gym_equipment"),
    ("basin", "sink"),
    ("worktop", "counter"),
    ("pillow", "cushion"),
    ("lounge", "living_room"),
    ("study", "office"),
    ("corridor", "hallway"),
    ("hall", "hallway"),
    ("kitchenette", "kitchen"),
    ("restroom", "bathroom"),
];

/// Words that carry no concept.
pub const STOP_WORDS: [&str; 16] = [
    "a", "an", "the", "of", "in", "and", "with", "to", "find", "go", "near", "next", "by", "on",
    "some", "any",
];

/// What `word` names (a snake_case name such as `living_room`, or a synonym), if anything.
pub fn lookup(word: &str) -> Option<Meaning> {
    let w = SYNONYMS
        .iter()
        .find(|(s, _)| *s == word)
        .map_or(word, |(_, to)| *to);
    if let Some(c) = Category::from_name(w) {
        return Some(Meaning::Object(c));
    }
    RoomType::from_name(w).map(Meaning::Room)
}

/// The words of a text, lower case, with multi-word names ("chest of drawers", "living room")
/// joined by `_`.
pub fn words(text: &str) -> Vec<String> {
    let lower = text.to_lowercase();
    let raw: Vec<&str> = lower
        .split(|c: char| !c.is_alphanumeric())
        .filter(|w| !w.is_empty())
        .collect();
    let mut out = Vec::new();
    let mut i = 0;
    while i < raw.len() {
        // Longest phrase first: three words, then two, then one.
        let mut taken = 1;
        for n in (2..=3).rev() {
            if i + n <= raw.len() {
                let phrase = raw[i..i + n].join("_");
                if lookup(&phrase).is_some() {
                    out.push(phrase);
                    taken = n;
                    break;
                }
            }
        }
        if taken == 1 {
            out.push(raw[i].to_string());
        }
        i += taken;
    }
    out
}

/// The family a category belongs to, if any.
pub fn family(c: Category) -> Option<&'static str> {
    FAMILIES
        .iter()
        .find(|(_, members)| members.contains(&c))
        .map(|(name, _)| *name)
}

/// Whether `a` and `b` are one category or look-alikes of one family.
pub fn alike(a: Category, b: Category) -> bool {
    a == b || family(a).is_some_and(|f| family(b) == Some(f))
}

/// The phrases that name `m` in plain words: its own name with spaces ("chest of drawers",
/// "tv monitor"), then its synonyms ("drawers"; "tv", "television", …), in table order.
pub fn phrases(m: Meaning) -> Vec<String> {
    let name = m.name();
    std::iter::once(name.replace('_', " "))
        .chain(
            SYNONYMS
                .iter()
                .filter(|(_, to)| *to == name)
                .map(|(w, _)| (*w).to_string()),
        )
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_phrase_of_every_category_and_room_reads_back_as_it() {
        let all = Category::ALL
            .map(Meaning::Object)
            .into_iter()
            .chain(RoomType::ALL.map(Meaning::Room));
        let mut n = 0;
        for m in all {
            let ps = phrases(m);
            assert!(!ps.is_empty());
            for p in ps {
                let w = words(&p);
                assert_eq!(w.len(), 1, "{p:?} reads as {w:?}");
                assert_eq!(lookup(&w[0]), Some(m), "{p:?}");
                n += 1;
            }
        }
        // 25 categories and 7 rooms by name, and the 33 synonyms.
        assert_eq!(n, 25 + 7 + SYNONYMS.len());
    }

    #[test]
    fn words_join_names_and_keep_other_words() {
        assert_eq!(
            words("Find the Chest of Drawers in the living-room!"),
            [
                "find",
                "the",
                "chest_of_drawers",
                "in",
                "the",
                "living_room"
            ]
        );
        assert_eq!(lookup("couch"), Some(Meaning::Object(Category::Sofa)));
        assert_eq!(lookup("lounge"), Some(Meaning::Room(RoomType::LivingRoom)));
        assert_eq!(lookup("spoon"), None);
    }

    #[test]
    fn look_alikes_are_alike_and_others_not() {
        assert!(alike(Category::Desk, Category::Table));
        assert!(alike(Category::Dresser, Category::ChestOfDrawers));
        assert!(alike(Category::Bed, Category::Bed));
        assert!(!alike(Category::Sofa, Category::Bed));
        assert!(!alike(Category::Toilet, Category::Sink));
    }
}
