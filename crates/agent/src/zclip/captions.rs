//! Captions of a view, from what it shows ([`Shown`]): the objects that cover enough of it, in
//! CLIP's prompt templates, by their names and synonyms, alone or qualified by the view's room
//! ("a sink in a kitchen"), and the room itself. A training view gets one caption drawn from
//! its list; evaluation embeds every category by all templates, as CLIP's zero-shot
//! classification does.

use zson_sim::category::Category;
use zson_sim::rng::Rng;
use zson_sim::room::RoomType;

use crate::shown::Shown;
use crate::vocab::{Meaning, phrases};

/// Least fraction of a view an object covers to be named in its captions (3%: about a 22×22
/// patch of a 128×128 view).
pub const MIN_COVER: f32 = 0.03;

/// Least fraction of a view a room covers to be named.
pub const MIN_ROOM_COVER: f32 = 0.2;

/// Prompt templates for an object or a room, `{}` standing for its phrase: CLIP's ImageNet
/// prompts (Radford et al. 2021) in kind, without the word "photo", which zson's goal words read
/// as a synonym of "picture" (a category).
pub const TEMPLATES: [&str; 8] = [
    "a {}.",
    "an image of a {}.",
    "an image of the {}.",
    "a rendering of a {}.",
    "a close-up of a {}.",
    "a view of a {}.",
    "an image of a small {}.",
    "an image of a large {}.",
];

/// Templates of an object in a room: `{o}` the object's phrase, `{r}` the room's.
pub const ROOM_TEMPLATES: [&str; 3] = [
    "a {o} in a {r}.",
    "an image of a {o} in the {r}.",
    "a {r} with a {o}.",
];

/// A caption and what it names.
#[derive(Debug, Clone, PartialEq)]
pub struct Caption {
    /// The text.
    pub text: String,
    /// The object it is about, or the room for a caption of the room alone.
    pub subject: Meaning,
}

/// The objects `shown` names, largest first (ties in category order).
pub fn named_objects(shown: &Shown) -> Vec<(Category, f32)> {
    let mut v: Vec<(Category, f32)> = shown
        .objects
        .iter()
        .copied()
        .filter(|&(_, a)| a >= MIN_COVER)
        .collect();
    v.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.index().cmp(&b.0.index())));
    v
}

/// The room `shown` names: the one covering most, if it covers enough.
pub fn named_room(shown: &Shown) -> Option<RoomType> {
    shown
        .rooms
        .iter()
        .filter(|&&(_, a)| a >= MIN_ROOM_COVER)
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .map(|&(r, _)| r)
}

/// Share of a facing view's training captions that name the object it faces (its subject); the
/// rest are drawn in proportion to cover, the subject among them. A photo's caption names what it
/// was taken of, so zclip learns which of the objects in view is the view's subject.
pub const SUBJECT_SHARE: f32 = 0.5;

/// What a view is of: the object it faces when its captions name it (`target`), else the object
/// covering most, else the room; `None` when nothing is nameable.
pub fn subject(shown: &Shown, target: Option<Category>) -> Option<Meaning> {
    if let Some(t) = target
        && true_of(shown, Meaning::Object(t))
    {
        return Some(Meaning::Object(t));
    }
    match named_objects(shown).first() {
        Some(&(c, _)) => Some(Meaning::Object(c)),
        None => named_room(shown).map(Meaning::Room),
    }
}

/// Whether a caption about `m` is true of a view showing `shown`: `m` is one of its named objects
/// (covers [`MIN_COVER`]) or its named room. Called for every view–caption pair of a training
/// batch, so it checks the cover without building [`named_objects`]' sorted list.
pub fn true_of(shown: &Shown, m: Meaning) -> bool {
    match m {
        Meaning::Object(c) => shown.objects.iter().any(|&(o, a)| o == c && a >= MIN_COVER),
        Meaning::Room(r) => named_room(shown) == Some(r),
    }
}

/// Whether `shown` has anything its captions name (an object or the room).
pub fn nameable(shown: &Shown) -> bool {
    !named_objects(shown).is_empty() || named_room(shown).is_some()
}

fn fill(template: &str, phrase: &str) -> String {
    template.replace("{}", phrase)
}

fn fill_room(template: &str, object: &str, room: &str) -> String {
    template.replace("{o}", object).replace("{r}", room)
}

/// Every caption of a view showing `shown`: each named object by each of its phrases in each
/// template, and qualified by the named room; the room alone when no object is named. Empty when
/// the view shows nothing nameable.
pub fn captions(shown: &Shown) -> Vec<Caption> {
    let room = named_room(shown);
    let mut out = Vec::new();
    let objects = named_objects(shown);
    for &(c, _) in &objects {
        let subject = Meaning::Object(c);
        for p in phrases(subject) {
            out.extend(TEMPLATES.iter().map(|t| Caption {
                text: fill(t, &p),
                subject,
            }));
            if let Some(r) = room {
                for rp in phrases(Meaning::Room(r)) {
                    out.extend(ROOM_TEMPLATES.iter().map(|t| Caption {
                        text: fill_room(t, &p, &rp),
                        subject,
                    }));
                }
            }
        }
    }
    if objects.is_empty()
        && let Some(r) = room
    {
        let subject = Meaning::Room(r);
        for p in phrases(subject) {
            out.extend(TEMPLATES.iter().map(|t| Caption {
                text: fill(t, &p),
                subject,
            }));
        }
    }
    out
}

/// One caption for a training view: for a view facing `target` (named in it), the target
/// [`SUBJECT_SHARE`] of the time; otherwise an object drawn in proportion to its cover (the room
/// when no object is named); then one of its phrases, and a template, room-qualified one time in
/// three when the room is named. `None` when nothing is nameable.
pub fn draw(shown: &Shown, target: Option<Category>, rng: &mut Rng) -> Option<Caption> {
    let objects = named_objects(shown);
    let room = named_room(shown);
    let faced = target.filter(|&t| true_of(shown, Meaning::Object(t)));
    let Some(&(first, _)) = objects.first() else {
        let subject = Meaning::Room(room?);
        let p = rng.pick(&phrases(subject))?.clone();
        let t = rng.pick(&TEMPLATES)?;
        return Some(Caption {
            text: fill(t, &p),
            subject,
        });
    };
    let total: f32 = objects.iter().map(|(_, a)| a).sum();
    let mut c = first;
    match faced {
        Some(t) if rng.chance(SUBJECT_SHARE) => c = t,
        _ => {
            let mut x = rng.f32() * total;
            for &(cat, a) in &objects {
                c = cat;
                if x < a {
                    break;
                }
                x -= a;
            }
        }
    }
    let subject = Meaning::Object(c);
    let p = rng.pick(&phrases(subject))?.clone();
    let text = match room {
        Some(r) if rng.below(3) == 0 => {
            let rp = rng.pick(&phrases(Meaning::Room(r)))?.clone();
            fill_room(rng.pick(&ROOM_TEMPLATES)?, &p, &rp)
        }
        _ => fill(rng.pick(&TEMPLATES)?, &p),
    };
    Some(Caption { text, subject })
}

/// The prompts that stand for category `c` in zero-shot evaluation: its name in every template.
pub fn category_prompts(c: Category) -> Vec<String> {
    let name = c.name().replace('_', " ");
    TEMPLATES.iter().map(|t| fill(t, &name)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vocab::lookup;
    use crate::vocab::words;

    fn shown(objects: &[(Category, f32)], rooms: &[(RoomType, f32)]) -> Shown {
        Shown {
            objects: objects.to_vec(),
            rooms: rooms.to_vec(),
        }
    }

    /// What the words of a caption name, in order (stop words and template words dropped).
    fn named(text: &str) -> Vec<Meaning> {
        words(text).iter().filter_map(|w| lookup(w)).collect()
    }

    #[test]
    fn captions_name_covering_objects_and_the_room_and_nothing_else() {
        let s = shown(
            &[
                (Category::Sink, 0.10),
                (Category::Towel, 0.01),
                (Category::Toilet, 0.25),
            ],
            &[(RoomType::Bathroom, 0.5), (RoomType::Hallway, 0.05)],
        );
        let all = captions(&s);
        let toilet = Meaning::Object(Category::Toilet);
        let sink = Meaning::Object(Category::Sink);
        let bathroom = Meaning::Room(RoomType::Bathroom);
        // The towel covers too little; the hallway too.
        for c in &all {
            let n = named(&c.text);
            assert!(
                n.contains(&c.subject),
                "{:?} does not name {:?}",
                c.text,
                c.subject
            );
            for m in &n {
                assert!(
                    [toilet, sink, bathroom].contains(m),
                    "{:?} names {m:?}",
                    c.text
                );
            }
        }
        // The toilet (largest) first; every phrase of both objects; room-qualified ones.
        assert_eq!(all[0].subject, toilet);
        for text in [
            "an image of a toilet.",
            "a wc.",
            "a lavatory in a bathroom.",
            "a restroom with a basin.",
            "an image of a sink in the bathroom.",
        ] {
            assert!(all.iter().any(|c| c.text == text), "{text:?} missing");
        }
        // Per object: phrases × (8 templates + 3 room templates × 2 room phrases).
        let per = |c: Category| phrases(Meaning::Object(c)).len() * (8 + 3 * 2);
        assert_eq!(all.len(), per(Category::Toilet) + per(Category::Sink));
    }

    #[test]
    fn a_view_of_a_room_alone_is_captioned_by_the_room_and_an_empty_view_not_at_all() {
        let s = shown(&[], &[(RoomType::Kitchen, 0.7)]);
        let all = captions(&s);
        assert_eq!(all.len(), 2 * TEMPLATES.len(), "kitchen, kitchenette");
        assert!(
            all.iter()
                .all(|c| c.subject == Meaning::Room(RoomType::Kitchen))
        );
        assert!(captions(&shown(&[], &[(RoomType::Kitchen, 0.1)])).is_empty());
        assert!(nameable(&s));
        assert!(!nameable(&shown(&[], &[(RoomType::Kitchen, 0.1)])));
        assert!(!nameable(&shown(&[(Category::Bed, 0.01)], &[])));
        let mut rng = Rng::new(3);
        assert!(draw(&shown(&[(Category::Bed, 0.01)], &[]), None, &mut rng).is_none());
    }

    #[test]
    fn drawn_captions_follow_cover_and_are_in_the_full_list() {
        let s = shown(
            &[(Category::Bed, 0.3), (Category::Dresser, 0.1)],
            &[(RoomType::Bedroom, 0.4)],
        );
        let all: Vec<String> = captions(&s).into_iter().map(|c| c.text).collect();
        let mut rng = Rng::new(11);
        let (mut bed, mut qualified) = (0, 0);
        let n = 4000;
        for _ in 0..n {
            let c = draw(&s, None, &mut rng).unwrap();
            assert!(all.contains(&c.text), "{:?}", c.text);
            bed += usize::from(c.subject == Meaning::Object(Category::Bed));
            qualified += usize::from(named(&c.text).contains(&Meaning::Room(RoomType::Bedroom)));
        }
        // Three in four name the bed (its share of the cover), one in three the room.
        let (bed, qualified) = (bed as f32 / n as f32, qualified as f32 / n as f32);
        assert!((bed - 0.75).abs() < 0.03, "{bed}");
        assert!((qualified - 1.0 / 3.0).abs() < 0.03, "{qualified}");
        // The same seed, the same captions.
        let mut a = Rng::new(5);
        let mut b = Rng::new(5);
        for _ in 0..50 {
            assert_eq!(draw(&s, None, &mut a), draw(&s, None, &mut b));
        }
    }

    #[test]
    fn a_facing_view_is_of_its_target_and_its_captions_favour_it() {
        let s = shown(
            &[
                (Category::Bed, 0.3),
                (Category::Cushion, 0.05),
                (Category::Towel, 0.01),
            ],
            &[(RoomType::Bedroom, 0.4)],
        );
        let (bed, cushion) = (
            Meaning::Object(Category::Bed),
            Meaning::Object(Category::Cushion),
        );
        assert_eq!(subject(&s, Some(Category::Cushion)), Some(cushion));
        // A target too small to name, or none: the largest object.
        assert_eq!(subject(&s, Some(Category::Towel)), Some(bed));
        assert_eq!(subject(&s, None), Some(bed));
        let room = shown(&[], &[(RoomType::Bedroom, 0.4)]);
        assert_eq!(subject(&room, None), Some(Meaning::Room(RoomType::Bedroom)));
        assert_eq!(subject(&shown(&[], &[]), None), None);
        assert!(true_of(&s, cushion) && true_of(&s, Meaning::Room(RoomType::Bedroom)));
        assert!(!true_of(&s, Meaning::Object(Category::Towel)));
        // The cushion: half the captions, plus its cover's share (1 in 7) of the other half.
        let mut rng = Rng::new(4);
        let n = 4000;
        let named_cushion = (0..n)
            .filter(|_| draw(&s, Some(Category::Cushion), &mut rng).unwrap().subject == cushion)
            .count() as f32
            / n as f32;
        let expected = SUBJECT_SHARE + (1.0 - SUBJECT_SHARE) * 0.05 / 0.35;
        assert!(
            (named_cushion - expected).abs() < 0.03,
            "{named_cushion} vs {expected}"
        );
    }

    #[test]
    fn category_prompts_use_every_template() {
        let p = category_prompts(Category::ChestOfDrawers);
        assert_eq!(p.len(), TEMPLATES.len());
        assert_eq!(p[1], "an image of a chest of drawers.");
        assert!(
            p.iter()
                .all(|t| named(t) == [Meaning::Object(Category::ChestOfDrawers)])
        );
    }
}
