//! The `concept` goal encoder: a stand-in for CLIP inside zson's houses that needs no weights.
//!
//! Every concept (object category, room type, look-alike family, unknown word) has a fixed
//! random unit vector in a `dim`-dimensional space (1024, like CLIP RN50). A view's content is
//! the sum of the vectors of the categories its semantic pixels show, weighted by the square root
//! of their area, and of the rooms its floor, walls and ceiling belong to (weighted by
//! `room_weight`); a text's content is the sum of the vectors of its words (categories, rooms and
//! their synonyms: couch → sofa, tv → tv_monitor; rooms by `room_weight`; unknown words their own
//! vector). Members of a family (dresser / cabinet / chest_of_drawers, desk / table, sofa /
//! seating) share `family_weight` of their vector, so their cosine is about that.
//!
//! Then, as CLIP's embeddings do, the two modalities sit apart (Liang et al. 2022, "Mind the
//! Gap"): an embedding is `normalize(content + common·u + gap·m + noise·n)` with `u` a direction
//! shared by all embeddings, `m` the modality's own direction (one for images, one for texts)
//! and `n` a unit vector drawn from the input itself. With unit content the defaults give a
//! matched image–text cosine of about 0.30, an unmatched one of about 0.15, and a distance of
//! about 0.82 between the centroids of image and text embeddings. Deterministic: the same input
//! always gives the same vector.

use std::borrow::Cow;
use std::collections::HashMap;

use zson_sim::category::Category;
use zson_sim::render::Outputs;
use zson_sim::rng::{Rng, seed_for};
use zson_sim::room::RoomType;

use crate::encoder::{EncoderError, GoalEncoder, View, fingerprint_of, normalize};
use crate::shown::Shown;
use crate::vocab::{FAMILIES, Meaning, STOP_WORDS, lookup, words};

/// The concept encoder's parameters (see the module documentation).
#[derive(Debug, Clone, PartialEq)]
pub struct ConceptParams {
    /// Embedding dimension.
    pub dim: usize,
    /// Share of a look-alike family's vector in each member's vector (0–1).
    pub family_weight: f32,
    /// Weight of rooms against objects in a view's or a text's content.
    pub room_weight: f32,
    /// Weight of the direction all embeddings share.
    pub common: f32,
    /// Weight of each modality's own direction.
    pub gap: f32,
    /// Weight of the per-input noise.
    pub noise: f32,
    /// Seed of every random vector.
    pub seed: u64,
}

impl Default for ConceptParams {
    /// CLIP-like numbers: with unit content, the squared norm before normalising is
    /// 1 + common² + gap² + noise² = 6.67, so a matched pair's cosine is (1 + common²)/6.67 =
    /// 0.30, an unmatched one's common²/6.67 = 0.15, and the modality centroids are
    /// gap·√2/√6.67 = 0.82 apart.
    fn default() -> Self {
        Self {
            dim: 1024,
            family_weight: 0.6,
            room_weight: 0.35,
            common: 1.0,
            gap: 1.497,
            noise: 1.558,
            seed: 0x2501_5a05,
        }
    }
}

/// The concept encoder.
#[derive(Debug, Clone)]
pub struct ConceptEncoder {
    params: ConceptParams,
    concepts: HashMap<String, Vec<f32>>,
    common: Vec<f32>,
    image_dir: Vec<f32>,
    text_dir: Vec<f32>,
}

impl ConceptEncoder {
    /// An encoder with `params`.
    pub fn new(params: ConceptParams) -> Self {
        let dim = params.dim;
        let raw = |key: &str| random_unit(dim, seed_for(params.seed, key));
        let mut concepts = HashMap::new();
        for c in Category::ALL {
            let own = raw(&format!("category/{}", c.name()));
            let v = match FAMILIES.iter().find(|(_, m)| m.contains(&c)) {
                Some((family, _)) => {
                    let f = raw(&format!("family/{family}"));
                    let (a, b) = (
                        params.family_weight.sqrt(),
                        (1.0 - params.family_weight).sqrt(),
                    );
                    let mut v: Vec<f32> = f.iter().zip(&own).map(|(f, o)| a * f + b * o).collect();
                    normalize(&mut v);
                    v
                }
                None => own,
            };
            concepts.insert(format!("category/{}", c.name()), v);
        }
        for r in RoomType::ALL {
            concepts.insert(
                format!("room/{}", r.name()),
                raw(&format!("room/{}", r.name())),
            );
        }
        Self {
            common: raw("direction/common"),
            image_dir: raw("direction/image"),
            text_dir: raw("direction/text"),
            concepts,
            params,
        }
    }

    /// The parameters.
    pub fn params(&self) -> &ConceptParams {
        &self.params
    }

    fn concept(&self, key: &str) -> Cow<'_, [f32]> {
        match self.concepts.get(key) {
            Some(v) => Cow::Borrowed(v),
            None => Cow::Owned(random_unit(
                self.params.dim,
                seed_for(self.params.seed, key),
            )),
        }
    }

    fn meaning_vector(&self, m: Meaning) -> (Cow<'_, [f32]>, f32) {
        match m {
            Meaning::Object(c) => (self.concept(&format!("category/{}", c.name())), 1.0),
            Meaning::Room(r) => (
                self.concept(&format!("room/{}", r.name())),
                self.params.room_weight,
            ),
        }
    }

    /// The image embedding of a view showing `shown` (what, and the fraction of the image).
    fn image_of(&self, shown: &[(Meaning, f32)]) -> Vec<f32> {
        let mut content = vec![0.0f32; self.params.dim];
        let mut key = String::from("view");
        for &(m, area) in shown {
            let (v, w) = self.meaning_vector(m);
            let w = w * area.sqrt();
            content
                .iter_mut()
                .zip(v.iter())
                .for_each(|(x, y)| *x += w * y);
            let name = m.name();
            key.push_str(&format!("/{name}:{area:.3}"));
        }
        self.finish(content, &self.image_dir, &key)
    }

    /// Content plus the shared and modality directions and the input's noise, normalised.
    fn finish(&self, mut content: Vec<f32>, modality: &[f32], noise_key: &str) -> Vec<f32> {
        normalize(&mut content);
        let p = &self.params;
        let noise = noise_unit(p.dim, seed_for(p.seed, noise_key));
        for i in 0..p.dim {
            content[i] += p.common * self.common[i] + p.gap * modality[i] + p.noise * noise[i];
        }
        normalize(&mut content);
        content
    }
}

/// A unit vector with independent normal components, from `seed`.
fn random_unit(dim: usize, seed: u64) -> Vec<f32> {
    let mut rng = Rng::new(seed);
    let mut v = Vec::with_capacity(dim);
    while v.len() < dim {
        // Box–Muller: two normals from two uniforms.
        let u1 = rng.f32().max(1e-7);
        let u2 = rng.f32();
        let r = (-2.0 * u1.ln()).sqrt();
        let (s, c) = (std::f32::consts::TAU * u2).sin_cos();
        v.push(r * c);
        if v.len() < dim {
            v.push(r * s);
        }
    }
    normalize(&mut v);
    v
}

/// A unit vector in a random direction, from `seed`: uniform components, cheaper than
/// [`random_unit`] for the per-input noise, which only needs to point somewhere new each time.
fn noise_unit(dim: usize, seed: u64) -> Vec<f32> {
    let mut rng = Rng::new(seed);
    let mut v: Vec<f32> = (0..dim).map(|_| 2.0 * rng.f32() - 1.0).collect();
    normalize(&mut v);
    v
}

impl GoalEncoder for ConceptEncoder {
    fn name(&self) -> String {
        "concept".into()
    }

    fn dim(&self) -> usize {
        self.params.dim
    }

    fn outputs(&self) -> Outputs {
        Outputs::SEMANTIC
    }

    fn fingerprint(&self) -> String {
        // Its parameters decide every embedding (their seed draws the directions).
        fingerprint_of(format!("{:?}", self.params).as_bytes())
    }

    fn embed_view(&self, view: View<'_>) -> Result<Vec<f32>, EncoderError> {
        Ok(self.image_of(&Shown::of(&view, "concept")?.meanings()))
    }

    fn embed_text(&self, text: &str) -> Result<Vec<f32>, EncoderError> {
        let mut content = vec![0.0f32; self.params.dim];
        for word in words(text) {
            if STOP_WORDS.contains(&word.as_str()) {
                continue;
            }
            let (v, w) = match lookup(&word) {
                Some(m) => self.meaning_vector(m),
                // Unknown words get a vector of their own, matching nothing else.
                None => (self.concept(&format!("word/{word}")), 1.0),
            };
            content
                .iter_mut()
                .zip(v.iter())
                .for_each(|(x, y)| *x += w * y);
        }
        Ok(self.finish(
            content,
            &self.text_dir,
            &format!("text/{}", text.trim().to_lowercase()),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::encoder::similarity;
    use std::sync::Arc;
    use zson_sim::config::AgentConfig;
    use zson_sim::episodes::objectnav_episodes;
    use zson_sim::generator::{SceneGenerator, Split};
    use zson_sim::geom::{Vec2, heading_of};
    use zson_sim::geometry::SceneGeometry;
    use zson_sim::geometry::{SemanticKind, SemanticLabels};
    use zson_sim::nav::NavGrid;
    use zson_sim::render::{Frame, Outputs, Renderer};
    use zson_sim::task::Goal;

    fn enc() -> ConceptEncoder {
        ConceptEncoder::new(ConceptParams::default())
    }

    fn image(e: &ConceptEncoder, c: Category) -> Vec<f32> {
        e.image_of(&[(Meaning::Object(c), 0.3)])
    }

    fn text(e: &ConceptEncoder, t: &str) -> Vec<f32> {
        e.embed_text(t).unwrap()
    }

    #[test]
    fn embeddings_are_unit_length_deterministic_and_1024_wide() {
        let e = enc();
        let t = text(&e, "sofa");
        assert_eq!(t.len(), 1024);
        assert!((similarity(&t, &t) - 1.0).abs() < 1e-4);
        assert_eq!(t, text(&enc(), "sofa"));
        assert_eq!(image(&e, Category::Bed), image(&enc(), Category::Bed));
    }

    /// The matched and unmatched image–text cosines over the 25 categories (unrelated pairs
    /// only) and the distance between the image and text centroids, as measured on `e`.
    fn measured(e: &ConceptEncoder) -> (f32, f32, f32) {
        let (mut matched, mut unmatched, mut n_un) = (0.0, 0.0, 0);
        let mut ci = vec![0.0f32; e.params.dim];
        let mut ct = vec![0.0f32; e.params.dim];
        for a in Category::ALL {
            let ia = image(e, a);
            let ta = text(e, a.name());
            matched += similarity(&ia, &ta);
            ci.iter_mut().zip(&ia).for_each(|(x, y)| *x += y / 25.0);
            ct.iter_mut().zip(&ta).for_each(|(x, y)| *x += y / 25.0);
            for b in Category::ALL {
                let related = FAMILIES
                    .iter()
                    .any(|(_, m)| m.contains(&a) && m.contains(&b));
                if a != b && !related {
                    unmatched += similarity(&ia, &text(e, b.name()));
                    n_un += 1;
                }
            }
        }
        let gap: f32 = ci
            .iter()
            .zip(&ct)
            .map(|(a, b)| (a - b) * (a - b))
            .sum::<f32>()
            .sqrt();
        (matched / 25.0, unmatched / n_un as f32, gap)
    }

    /// What the construction predicts (module documentation) for unit content c, c' (equal
    /// for a matched pair, nearly orthogonal otherwise) and the encoder's fixed unit directions
    /// u (common), m, m' (image, text): an image is (c + a·u + g·m + η·n)/√S and a text
    /// (c' + a·u + g·m' + η·n')/√S', with S = 1 + a² + g² + η² + 2ag·u·m (the per-input noise
    /// n and the contents nearly orthogonal to everything in 1024 dimensions). Their cosine is
    /// (c·c' + a² + ag·(u·m + u·m') + g²·m·m')/√(S·S'); the image and text centroids differ by
    /// g·(m − m') scaled by 1/√S and 1/√S'.
    fn predicted(e: &ConceptEncoder) -> (f32, f32, f32) {
        let p = &e.params;
        let dot = |x: &[f32], y: &[f32]| similarity(x, y);
        let (a, g, n) = (p.common, p.gap, p.noise);
        let (um, ut, mt) = (
            dot(&e.common, &e.image_dir),
            dot(&e.common, &e.text_dir),
            dot(&e.image_dir, &e.text_dir),
        );
        let si = 1.0 + a * a + g * g + n * n + 2.0 * a * g * um;
        let st = 1.0 + a * a + g * g + n * n + 2.0 * a * g * ut;
        let shared = a * a + a * g * (um + ut) + g * g * mt;
        let norm = (si * st).sqrt();
        let gap: f32 = (0..p.dim)
            .map(|i| {
                let d = g * (e.image_dir[i] / si.sqrt() - e.text_dir[i] / st.sqrt())
                    + a * e.common[i] * (1.0 / si.sqrt() - 1.0 / st.sqrt());
                d * d
            })
            .sum::<f32>()
            .sqrt();
        ((1.0 + shared) / norm, shared / norm, gap)
    }

    #[test]
    fn clip_like_numbers_follow_from_the_parameters() {
        // The defaults give CLIP's numbers (about 0.30, 0.15 and 0.82), and another setting
        // gives what the same formulas say for it: the encoder is the construction, not tuned
        // constants. Random unit vectors in 1024 dimensions have cosines of about ±0.03, so
        // means over 25 (and 500) pairs sit within 0.02 of the prediction; the centroids of 25
        // noise vectors add about 1/5 of the noise's share to the gap.
        let other = ConceptParams {
            common: 0.5,
            gap: 1.0,
            noise: 1.0,
            ..ConceptParams::default()
        };
        for (p, clip_like) in [(ConceptParams::default(), true), (other, false)] {
            let e = ConceptEncoder::new(p.clone());
            let (m, u, g) = measured(&e);
            let (pm, pu, pg) = predicted(&e);
            assert!((m - pm).abs() < 0.02, "matched {m}, predicted {pm} ({p:?})");
            assert!(
                (u - pu).abs() < 0.02,
                "unmatched {u}, predicted {pu} ({p:?})"
            );
            assert!((g - pg).abs() < 0.06, "gap {g}, predicted {pg} ({p:?})");
            if clip_like {
                // CLIP's numbers, as the module documentation gives them.
                assert!(
                    (m - 0.30).abs() < 0.03 && (u - 0.15).abs() < 0.03,
                    "{m} {u}"
                );
                assert!((g - 0.82).abs() < 0.06, "{g}");
            }
        }
    }

    #[test]
    fn look_alikes_synonyms_phrases_and_rooms() {
        let e = enc();
        let dresser = image(&e, Category::Dresser);
        let near = similarity(&dresser, &text(&e, "cabinet"));
        let far = similarity(&dresser, &text(&e, "toilet"));
        assert!(near > far + 0.05, "cabinet {near} vs toilet {far}");
        for (word, cat) in [
            ("couch", Category::Sofa),
            ("TV", Category::TvMonitor),
            ("chest of drawers", Category::ChestOfDrawers),
            ("the fridge", Category::Refrigerator),
        ] {
            let i = image(&e, cat);
            let m = similarity(&i, &text(&e, word));
            let other = similarity(&i, &text(&e, "toilet"));
            assert!(m > other + 0.08, "{word}: {m} vs {other}");
        }
        // A room word pulls towards views of that room.
        let kitchen_view = e.image_of(&[
            (Meaning::Object(Category::Sink), 0.2),
            (Meaning::Room(RoomType::Kitchen), 0.6),
        ]);
        let bath_view = e.image_of(&[
            (Meaning::Object(Category::Sink), 0.2),
            (Meaning::Room(RoomType::Bathroom), 0.6),
        ]);
        let t = text(&e, "kitchen sink");
        assert!(similarity(&kitchen_view, &t) > similarity(&bath_view, &t));
    }

    #[test]
    fn unknown_words_match_nothing() {
        let e = enc();
        let t = text(&e, "zebra");
        let mut mean = 0.0;
        for c in Category::ALL {
            let s = similarity(&image(&e, c), &t);
            // The unmatched level (0.15) give or take the noise: well below a match (0.30).
            assert!(s < 0.25, "zebra ~ {c}: {s}");
            mean += s / 25.0;
        }
        assert!(mean < 0.18, "zebra's mean similarity {mean}");
    }

    #[test]
    fn a_view_of_several_rooms_of_one_kind_embeds_the_same_every_time() {
        // A house with three rooms of one kind, and a floor id of each.
        let (geo, floors) = (0..100)
            .find_map(|i| {
                let scene = SceneGenerator::new().split_scene(Split::Train, i).unwrap();
                let geo = SceneGeometry::new(scene).unwrap();
                let floor = |r: usize| {
                    (0..geo.semantic_count() as u16).find(|&id| {
                        geo.semantic_info(id).is_some_and(|s| {
                            matches!(s.kind, SemanticKind::Floor) && s.room == Some(r as u16)
                        })
                    })
                };
                let rooms = &geo.scene.rooms;
                let count = |k: RoomType| rooms.iter().filter(|o| o.kind == k).count();
                let kind = rooms.iter().map(|r| r.kind).find(|&k| count(k) >= 3)?;
                let same: Vec<u16> = (0..rooms.len())
                    .filter(|&r| rooms[r].kind == kind)
                    .filter_map(floor)
                    .take(3)
                    .collect();
                (same.len() == 3).then_some((geo, same))
            })
            .expect("a house with three rooms of one kind");
        let object = (0..geo.semantic_count() as u16)
            .find(|&id| {
                geo.semantic_info(id)
                    .is_some_and(|s| matches!(s.kind, SemanticKind::Object(_)))
            })
            .expect("an object");
        let Some(zson_sim::geometry::SemanticInfo {
            kind: SemanticKind::Object(category),
            ..
        }) = geo.semantic_info(object)
        else {
            unreachable!("found as an object")
        };
        let room =
            geo.scene.rooms[geo.semantic_info(floors[0]).unwrap().room.unwrap() as usize].kind;
        let e = enc();
        // Pixel counts whose rooms' areas, summed in different orders, give different
        // embeddings (f32 sums of three differ in their last bit for some values).
        let (n, objects) = (1000u32, 100u32);
        let counts = (1..500u32)
            .map(|c| [c, c + 7, 3 * c + 1])
            .find(|k| {
                let f: Vec<f32> = k.iter().map(|&x| x as f32 / n as f32).collect();
                let embed = |area: f32| {
                    e.image_of(&[
                        (Meaning::Object(category), objects as f32 / n as f32),
                        (Meaning::Room(room), area),
                    ])
                };
                let first = embed((f[0] + f[1]) + f[2]);
                [(f[0] + f[2]) + f[1], (f[1] + f[2]) + f[0]]
                    .iter()
                    .any(|&a| embed(a) != first)
            })
            .expect("order-dependent areas");
        let mut semantic = Vec::new();
        for (id, &k) in floors.iter().zip(&counts) {
            semantic.extend(std::iter::repeat_n(*id, k as usize));
        }
        semantic.extend(std::iter::repeat_n(object, objects as usize));
        let void = (0..geo.semantic_count() as u16)
            .find(|&id| {
                geo.semantic_info(id)
                    .is_some_and(|s| matches!(s.kind, SemanticKind::Void))
            })
            .unwrap_or(u16::MAX);
        semantic.resize(n as usize, void);
        let frame = Frame {
            width: n as usize,
            height: 1,
            rgb: vec![0; 3 * n as usize],
            depth: vec![1.0; n as usize],
            semantic,
        };
        let view = View {
            frame: &frame,
            labels: SemanticLabels::of(&geo),
        };
        let first = e.embed_view(view).unwrap();
        // Each call's hash maps get fresh random keys, so while rooms were kept in one this
        // met a different summation order within a few calls.
        for _ in 0..64 {
            let again = e.embed_view(View {
                frame: &frame,
                labels: SemanticLabels::of(&geo),
            });
            assert!(
                again
                    .unwrap()
                    .iter()
                    .zip(&first)
                    .all(|(a, b)| a.to_bits() == b.to_bits())
            );
        }
    }

    #[test]
    fn a_rendered_view_of_an_object_matches_its_name() {
        let e = enc();
        let scene = SceneGenerator::new().split_scene(Split::Val, 0).unwrap();
        let geo = Arc::new(SceneGeometry::new(scene).unwrap());
        let cfg = AgentConfig::B;
        let nav = NavGrid::new(&geo, cfg.radius, cfg.height);
        let eps = objectnav_episodes(&geo, &nav, &Category::HM3D, 6, 1, 1.0);
        let mut checked = 0;
        for ep in &eps {
            let Goal::Object(g) = &ep.goal else { continue };
            let inst = &g.instances[0];
            let Some(vp) = inst.view_points.first() else {
                continue;
            };
            let (from, to) = (Vec2::from(*vp), Vec2::from(inst.position));
            let mut frame = Frame::default();
            Renderer::new().render(
                &geo,
                &cfg.camera,
                from,
                heading_of(to - from),
                Outputs::ALL,
                &mut frame,
            );
            let v = e
                .embed_view(View {
                    frame: &frame,
                    labels: SemanticLabels::of(&geo),
                })
                .unwrap();
            let own = similarity(&v, &text(&e, g.category.name()));
            let best_other = Category::HM3D
                .iter()
                .filter(|c| **c != g.category)
                .map(|c| similarity(&v, &text(&e, c.name())))
                .fold(f32::MIN, f32::max);
            assert!(own > best_other, "{}: {own} vs {best_other}", g.category);
            checked += 1;
        }
        assert!(checked >= 3, "only {checked} goals checked");
        let empty = Frame {
            width: 4,
            height: 4,
            ..Default::default()
        };
        assert!(
            e.embed_view(View {
                frame: &empty,
                labels: SemanticLabels::of(&geo),
            })
            .is_err()
        );
    }
}
