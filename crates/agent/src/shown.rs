//! What a view shows: the fraction of its pixels each object category and each room type covers,
//! from its semantic pixels and the house's semantic labels. The `concept` encoder embeds it and
//! zclip's captions describe it.

use std::collections::{BTreeMap, HashMap};

use zson_sim::category::Category;
use zson_sim::geometry::SemanticKind;
use zson_sim::room::RoomType;

use crate::encoder::{EncoderError, View};
use crate::vocab::Meaning;

/// The categories and rooms a view shows, each with the fraction of the view it covers.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Shown {
    /// Object categories in [`Category::index`] order (instances of a category summed).
    pub objects: Vec<(Category, f32)>,
    /// Room types (their floors, walls and ceilings) in name order (rooms of a type summed).
    pub rooms: Vec<(RoomType, f32)>,
}

impl Shown {
    /// What `view` shows. An error when the frame has no semantic pixels (`encoder` names who
    /// needed them).
    pub fn of(view: &View<'_>, encoder: &'static str) -> Result<Self, EncoderError> {
        let frame = view.frame;
        if frame.semantic.len() != frame.width * frame.height || frame.semantic.is_empty() {
            return Err(EncoderError::MissingOutput {
                encoder,
                what: "semantic pixels",
            });
        }
        let labels = &view.labels;
        // Rooms in id order (a map that keeps it): several rooms of one kind sum their areas,
        // and a sum of three in hash order differed from run to run in its last bit (found as
        // training that did not repeat itself).
        let mut rooms: BTreeMap<u16, f32> = BTreeMap::new();
        let mut objects: HashMap<Category, f32> = HashMap::new();
        for (id, fraction) in frame.coverage() {
            let Some(info) = labels.info(id) else {
                continue;
            };
            match info.kind {
                SemanticKind::Object(c) => *objects.entry(c).or_default() += fraction,
                SemanticKind::Floor | SemanticKind::Wall | SemanticKind::Ceiling => {
                    if let Some(r) = info.room {
                        *rooms.entry(r).or_default() += fraction;
                    }
                }
                SemanticKind::Void => {}
            }
        }
        let mut objects: Vec<(Category, f32)> = objects.into_iter().collect();
        objects.sort_by_key(|(c, _)| c.index());
        let mut kinds: Vec<(RoomType, f32)> = Vec::new();
        for (r, area) in rooms {
            if let Some(kind) = labels.room_type(r) {
                match kinds.iter_mut().find(|(k, _)| *k == kind) {
                    Some((_, a)) => *a += area,
                    None => kinds.push((kind, area)),
                }
            }
        }
        kinds.sort_by_key(|(k, _)| k.name());
        Ok(Self {
            objects,
            rooms: kinds,
        })
    }

    /// Objects, then rooms, as meanings with their fractions.
    pub fn meanings(&self) -> Vec<(Meaning, f32)> {
        self.objects
            .iter()
            .map(|&(c, a)| (Meaning::Object(c), a))
            .chain(self.rooms.iter().map(|&(r, a)| (Meaning::Room(r), a)))
            .collect()
    }

    /// The room type covering most of the view, if any room shows.
    pub fn main_room(&self) -> Option<RoomType> {
        self.rooms
            .iter()
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .map(|&(r, _)| r)
    }
}
