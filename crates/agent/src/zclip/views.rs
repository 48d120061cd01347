//! The views zclip learns from and is evaluated on. Most face an object from a navigable point
//! 0.5–3 m away, as a goal image or an agent sees an object; the rest look from a random
//! navigable point in a random direction, for rooms and clutter. Each is rendered with RGB (the
//! model's input) and semantic pixels (what its captions say, never the model's input).
//! Objects are drawn category by category, so rare categories are seen as often as chairs.

use std::sync::Arc;

use zson_sim::category::Category;
use zson_sim::config::AgentConfig;
use zson_sim::episodes::visible_from;
use zson_sim::geom::{Vec2, heading_of, wrap_angle};
use zson_sim::geometry::{SceneGeometry, SemanticLabels};
use zson_sim::nav::NavGrid;
use zson_sim::render::{Frame, Outputs, Renderer};
use zson_sim::rng::Rng;

use crate::encoder::View;
use crate::shown::Shown;
use crate::zclip::captions::{self, MIN_COVER};

/// Share of views that face an object (the rest look anywhere).
pub const FACING_SHARE: f32 = 0.8;
/// Nearest distance from an object's footprint a facing view is taken at, metres.
pub const MIN_DISTANCE: f32 = 0.5;
/// Farthest such distance, metres.
pub const MAX_DISTANCE: f32 = 3.0;
/// Largest turn away from the object's centre of a facing view, degrees.
pub const HEADING_JITTER_DEG: f32 = 15.0;
/// Tries for a view before a draw gives up (a point the object is hidden from, or an object
/// too small to cover [`MIN_COVER`] of the view from there).
pub const TRIES: usize = 8;

/// One labelled view.
#[derive(Debug, Clone)]
pub struct LabelledView {
    /// The house.
    pub scene_id: String,
    /// Where it was taken from, `[x, z]`, and the heading.
    pub position: [f32; 2],
    /// Heading, radians.
    pub heading: f32,
    /// The category of the object it faces (`None` for a view in a random direction).
    pub target: Option<Category>,
    /// The frame: RGB for the model, semantic pixels for the captions.
    pub frame: Frame,
    /// What it shows.
    pub shown: Shown,
}

/// The views of one house.
pub struct HouseViews {
    geo: Arc<SceneGeometry>,
    nav: NavGrid,
    config: AgentConfig,
    /// The main navigable area's cells.
    cells: Vec<usize>,
    /// Object indices by category, for the categories the house has.
    by_category: Vec<(Category, Vec<usize>)>,
    renderer: Renderer,
}

impl HouseViews {
    /// The views of `geo` seen by a body and camera of `config`.
    pub fn new(geo: Arc<SceneGeometry>, config: AgentConfig) -> Self {
        let nav = NavGrid::new(&geo, config.radius, config.height);
        let cells = nav
            .main_component()
            .map(|c| nav.cells_in(c).collect())
            .unwrap_or_default();
        let mut by_category: Vec<(Category, Vec<usize>)> = Vec::new();
        for (i, o) in geo.scene.objects.iter().enumerate() {
            match by_category.iter_mut().find(|(c, _)| *c == o.category) {
                Some((_, v)) => v.push(i),
                None => by_category.push((o.category, vec![i])),
            }
        }
        by_category.sort_by_key(|(c, _)| c.index());
        Self {
            geo,
            nav,
            config,
            cells,
            by_category,
            renderer: Renderer::new(),
        }
    }

    /// The categories the house has objects of.
    pub fn categories(&self) -> impl Iterator<Item = Category> + '_ {
        self.by_category.iter().map(|(c, _)| *c)
    }

    fn render(&mut self, p: Vec2, heading: f32, target: Option<Category>) -> LabelledView {
        let mut frame = Frame::default();
        let outputs = Outputs {
            rgb: true,
            depth: false,
            semantic: true,
        };
        let cam = self.config.camera;
        self.renderer
            .render(&self.geo, &cam, p, heading, outputs, &mut frame);
        let view = View {
            frame: &frame,
            labels: SemanticLabels::of(&self.geo),
        };
        // The frame has semantic pixels: rendered just above.
        let shown = Shown::of(&view, "zclip").unwrap_or_default();
        LabelledView {
            scene_id: self.geo.scene.id.clone(),
            position: [p.x, p.y],
            heading,
            target,
            frame,
            shown,
        }
    }

    /// A view facing an instance of `category` (of this house), covering at least
    /// [`MIN_COVER`] of it; `None` after [`TRIES`] tries.
    pub fn facing(&mut self, category: Category, rng: &mut Rng) -> Option<LabelledView> {
        let objects = self
            .by_category
            .iter()
            .find(|(c, _)| *c == category)
            .map(|(_, v)| v.clone())?;
        let main = self.nav.main_component()?;
        for _ in 0..TRIES {
            let &i = rng.pick(&objects)?;
            let fp = self.geo.scene.objects[i].footprint();
            let near: Vec<usize> = self
                .nav
                .free_cells_in_rect(&fp.aabb().inflate(MAX_DISTANCE))
                .into_iter()
                .filter(|&c| self.nav.component_of(c) == Some(main))
                .collect();
            let Some(&cell) = rng.pick(&near) else {
                continue;
            };
            let p = self.nav.cell_center(cell);
            let d = fp.distance(p);
            if !(MIN_DISTANCE..=MAX_DISTANCE).contains(&d) || !visible_from(&self.geo, p, i) {
                continue;
            }
            let jitter = rng
                .range(-HEADING_JITTER_DEG, HEADING_JITTER_DEG)
                .to_radians();
            let heading = wrap_angle(heading_of(fp.center - p) + jitter);
            let v = self.render(p, heading, Some(category));
            let covered = v
                .shown
                .objects
                .iter()
                .any(|&(c, a)| c == category && a >= MIN_COVER);
            if covered {
                return Some(v);
            }
        }
        None
    }

    /// A view from a random navigable point in a random direction that has something to name;
    /// `None` after [`TRIES`] tries.
    pub fn anywhere(&mut self, rng: &mut Rng) -> Option<LabelledView> {
        for _ in 0..TRIES {
            let &cell = rng.pick(&self.cells)?;
            let p = self.nav.cell_center(cell);
            let heading = rng.range(-std::f32::consts::PI, std::f32::consts::PI);
            let v = self.render(p, heading, None);
            if captions::nameable(&v.shown) {
                return Some(v);
            }
        }
        None
    }

    /// One view: facing an object of a category drawn uniformly from the house's
    /// ([`FACING_SHARE`] of the time), else anywhere.
    pub fn draw(&mut self, rng: &mut Rng) -> Option<LabelledView> {
        if rng.chance(FACING_SHARE) {
            let cats: Vec<Category> = self.categories().collect();
            let &c = rng.pick(&cats)?;
            if let Some(v) = self.facing(c, rng) {
                return Some(v);
            }
        }
        self.anywhere(rng)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use zson_sim::generator::{SceneGenerator, Split};

    fn house(i: usize) -> HouseViews {
        let scene = SceneGenerator::new().split_scene(Split::Train, i).unwrap();
        HouseViews::new(Arc::new(SceneGeometry::new(scene).unwrap()), AgentConfig::A)
    }

    #[test]
    fn facing_views_show_their_object_from_within_range() {
        let mut h = house(0);
        let mut rng = Rng::new(1);
        let cats: Vec<Category> = h.categories().collect();
        assert!(cats.len() >= 8, "{cats:?}");
        let mut found = 0;
        for &c in &cats {
            let Some(v) = h.facing(c, &mut rng) else {
                continue;
            };
            found += 1;
            assert_eq!(v.target, Some(c));
            assert_eq!((v.frame.width, v.frame.height), (128, 128));
            assert_eq!(v.frame.rgb.len(), 128 * 128 * 3);
            let cover = v.shown.objects.iter().find(|(o, _)| *o == c).unwrap().1;
            assert!(cover >= MIN_COVER, "{c:?} covers {cover}");
            // The captions can name it.
            let caps = captions::captions(&v.shown);
            assert!(
                caps.iter()
                    .any(|k| k.subject == crate::vocab::Meaning::Object(c))
            );
            // Taken from the navigable area, within range of an instance.
            let p = Vec2::from(v.position);
            assert!(h.nav.is_navigable(p));
            let near = h
                .geo
                .scene
                .objects
                .iter()
                .filter(|o| o.category == c)
                .map(|o| o.footprint().distance(p))
                .fold(f32::INFINITY, f32::min);
            assert!(
                (MIN_DISTANCE - 0.05..=MAX_DISTANCE + 0.05).contains(&near),
                "{near}"
            );
        }
        // Most categories of the house get a view within the tries.
        assert!(found * 4 >= cats.len() * 3, "{found} of {}", cats.len());
    }

    #[test]
    fn draws_repeat_with_the_seed_and_always_have_a_caption() {
        let (mut a, mut b) = (house(1), house(1));
        let (mut ra, mut rb) = (Rng::new(9), Rng::new(9));
        let mut facing = 0;
        for _ in 0..40 {
            let (va, vb) = (a.draw(&mut ra).unwrap(), b.draw(&mut rb).unwrap());
            assert_eq!(va.frame.rgb, vb.frame.rgb);
            assert_eq!(va.shown, vb.shown);
            assert!(captions::draw(&va.shown, va.target, &mut Rng::new(0)).is_some());
            assert!(captions::subject(&va.shown, va.target).is_some());
            facing += usize::from(va.target.is_some());
        }
        assert!((24..=38).contains(&facing), "{facing} of 40 facing");
    }
}
