//! The goal-embedding cache, as ZSON keeps one: the goal encoder's embedding of every ImageNav
//! episode's goal image at its four headings (the goal heading and 90°, 180°, 270° from it, the
//! paper's augmentation), computed once and read by training.
//!
//! One file: `ZSONGOAL`, a format version, a JSON header (encoder, dimension, headings, episode
//! keys in order), then the embeddings as little-endian `f32`, episode by episode, heading by
//! heading. The same episodes and encoder give the same bytes.

use std::collections::HashMap;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde::{Deserialize, Serialize};
use zson_sim::config::AgentConfig;
use zson_sim::generator::SceneGenerator;
use zson_sim::geom::Vec2;
use zson_sim::geometry::SceneGeometry;
use zson_sim::geometry::SemanticLabels;
use zson_sim::render::{Outputs, goal_views};
use zson_sim::task::{Episode, Goal};

use crate::encoder::{EncoderError, GoalEncoder, View};

/// Headings per goal.
pub const HEADINGS: usize = 4;

/// Errors of building, writing or reading a cache.
#[derive(Debug, thiserror::Error)]
pub enum GoalCacheError {
    /// The file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// The file is not a goal cache of this format.
    #[error("{path}: not a zson goal-embedding cache ({what})")]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        what: String,
    },
    /// An episode's house could not be rebuilt.
    #[error("episode {episode}: unknown or invalid scene {scene}")]
    Scene {
        /// The episode.
        episode: String,
        /// Its scene id.
        scene: String,
    },
    /// The encoder failed.
    #[error(transparent)]
    Encoder(#[from] EncoderError),
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Header {
    encoder: String,
    dim: usize,
    headings: usize,
    keys: Vec<(String, String)>,
}

/// Image-goal embeddings by episode key `(scene_id, episode_id)`.
#[derive(Debug, Clone, PartialEq)]
pub struct GoalCache {
    header: Header,
    data: Vec<f32>,
    index: HashMap<(String, String), usize>,
}

impl GoalCache {
    /// Embeds the goal views of every ImageNav episode of `episodes` (others are skipped), at
    /// configuration `config`'s camera.
    pub fn build(
        episodes: &[Episode],
        encoder: &dyn GoalEncoder,
        config: &AgentConfig,
    ) -> Result<Self, GoalCacheError> {
        let generator = SceneGenerator::new();
        let mut geo: Option<Arc<SceneGeometry>> = None;
        let mut parts = Vec::new();
        let mut i = 0;
        while i < episodes.len() {
            // Runs of episodes of one scene are embedded in that scene.
            let scene_id = &episodes[i].scene_id;
            let n = episodes[i..]
                .iter()
                .take_while(|e| &e.scene_id == scene_id)
                .count();
            let run = &episodes[i..i + n];
            if run.iter().any(|e| matches!(e.goal, Goal::Image { .. })) {
                if geo.as_ref().map(|g| &g.scene.id) != Some(scene_id) {
                    let scene = generator
                        .from_scene_id(scene_id)
                        .and_then(Result::ok)
                        .and_then(|s| SceneGeometry::new(s).ok())
                        .ok_or_else(|| GoalCacheError::Scene {
                            episode: run[0].episode_id.clone(),
                            scene: scene_id.clone(),
                        })?;
                    geo = Some(Arc::new(scene));
                }
                if let Some(g) = &geo {
                    parts.push(Self::build_in(run, g, encoder, config)?);
                }
            }
            i += n;
        }
        let mut keys = Vec::new();
        let mut data = Vec::new();
        for p in parts {
            keys.extend(p.header.keys);
            data.extend(p.data);
        }
        Ok(Self::of_encoder(encoder, keys, data))
    }

    /// As [`GoalCache::build`], for episodes of the one house `geo` (others are skipped).
    pub fn build_in(
        episodes: &[Episode],
        geo: &SceneGeometry,
        encoder: &dyn GoalEncoder,
        config: &AgentConfig,
    ) -> Result<Self, GoalCacheError> {
        let mut keys = Vec::new();
        let mut data = Vec::new();
        for ep in episodes.iter().filter(|e| e.scene_id == geo.scene.id) {
            let Goal::Image { position, heading } = &ep.goal else {
                continue;
            };
            let views = goal_views(
                geo,
                &config.camera,
                Vec2::from(*position),
                *heading,
                Outputs::ALL,
            );
            for v in &views {
                data.extend(encoder.embed_view(View {
                    frame: v,
                    labels: SemanticLabels::of(geo),
                })?);
            }
            keys.push((ep.scene_id.clone(), ep.episode_id.clone()));
        }
        Ok(Self::of_encoder(encoder, keys, data))
    }

    fn of_encoder(encoder: &dyn GoalEncoder, keys: Vec<(String, String)>, data: Vec<f32>) -> Self {
        Self::from_parts(
            Header {
                encoder: encoder.name(),
                dim: encoder.dim(),
                headings: HEADINGS,
                keys,
            },
            data,
        )
    }

    fn from_parts(header: Header, data: Vec<f32>) -> Self {
        let index = header
            .keys
            .iter()
            .enumerate()
            .map(|(i, k)| (k.clone(), i))
            .collect();
        Self {
            header,
            data,
            index,
        }
    }

    /// The encoder the embeddings came from.
    pub fn encoder(&self) -> &str {
        &self.header.encoder
    }

    /// Embedding dimension.
    pub fn dim(&self) -> usize {
        self.header.dim
    }

    /// Number of episodes.
    pub fn len(&self) -> usize {
        self.header.keys.len()
    }

    /// Whether the cache holds no episode.
    pub fn is_empty(&self) -> bool {
        self.header.keys.is_empty()
    }

    /// The embedding of episode (`scene_id`, `episode_id`) at heading `k` (0: the goal heading).
    pub fn get(&self, scene_id: &str, episode_id: &str, k: usize) -> Option<&[f32]> {
        let i = *self
            .index
            .get(&(scene_id.to_string(), episode_id.to_string()))?;
        if k >= self.header.headings {
            return None;
        }
        let d = self.header.dim;
        let at = (i * self.header.headings + k) * d;
        self.data.get(at..at + d)
    }

    /// Writes the cache to `path` (a temporary file, then renamed).
    pub fn save(&self, path: &Path) -> Result<(), GoalCacheError> {
        let io = |source| GoalCacheError::Io {
            path: path.to_path_buf(),
            source,
        };
        let json = serde_json::to_vec(&self.header).map_err(|e| GoalCacheError::Format {
            path: path.to_path_buf(),
            what: e.to_string(),
        })?;
        // A temporary file of its own, renamed over `path`: environments building the same
        // house at once each write theirs, and the last rename wins with identical bytes.
        let dir = path
            .parent()
            .filter(|d| !d.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        let tmp = tempfile::NamedTempFile::new_in(dir).map_err(io)?;
        let mut f = std::io::BufWriter::new(tmp);
        f.write_all(&crate::framed::header(MAGIC, FORMAT, &json))
            .map_err(io)?;
        for x in &self.data {
            f.write_all(&x.to_le_bytes()).map_err(io)?;
        }
        let tmp = f.into_inner().map_err(|e| io(e.into_error()))?;
        tmp.persist(path).map_err(|e| io(e.error))?;
        Ok(())
    }

    /// Reads a cache written by [`GoalCache::save`].
    pub fn load(path: &Path) -> Result<Self, GoalCacheError> {
        let bad = |what: String| GoalCacheError::Format {
            path: path.to_path_buf(),
            what,
        };
        let mut bytes = Vec::new();
        std::fs::File::open(path)
            .and_then(|mut f| f.read_to_end(&mut bytes))
            .map_err(|source| GoalCacheError::Io {
                path: path.to_path_buf(),
                source,
            })?;
        let (json, body) =
            crate::framed::split(&bytes, MAGIC, FORMAT).map_err(|e| bad(e.to_string()))?;
        let header: Header =
            serde_json::from_slice(json).map_err(|e| bad(format!("header: {e}")))?;
        let want = header.keys.len() * header.headings * header.dim * 4;
        if body.len() != want {
            return Err(bad(format!(
                "{} bytes of embeddings, expected {want} for {} episodes",
                body.len(),
                header.keys.len()
            )));
        }
        let data = body
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect();
        Ok(Self::from_parts(header, data))
    }
}

const MAGIC: &[u8; 8] = b"ZSONGOAL";
const FORMAT: u32 = 1;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::concept::{ConceptEncoder, ConceptParams};
    use crate::encoder::similarity;
    use zson_sim::episodes::imagenav_episodes;
    use zson_sim::generator::Split;
    use zson_sim::nav::NavGrid;

    #[test]
    fn embeddings_of_four_headings_round_trip_and_are_deterministic() {
        let cfg = AgentConfig::A;
        let geo = SceneGeometry::new(SceneGenerator::new().split_scene(Split::Train, 3).unwrap())
            .unwrap();
        let nav = NavGrid::new(&geo, cfg.radius, cfg.height);
        let eps = imagenav_episodes(&geo, &nav, 3, 7, 1.5, 10.0);
        let enc = ConceptEncoder::new(ConceptParams::default());
        let cache = GoalCache::build(&eps, &enc, &cfg).unwrap();
        assert_eq!(cache.len(), eps.len());
        assert_eq!(cache.dim(), 1024);
        let e0 = cache.get(&eps[0].scene_id, &eps[0].episode_id, 0).unwrap();
        assert!((similarity(e0, e0) - 1.0).abs() < 1e-4);
        let e2 = cache.get(&eps[0].scene_id, &eps[0].episode_id, 2).unwrap();
        assert_ne!(e0, e2, "a view the other way embeds differently");
        assert!(cache.get(&eps[0].scene_id, &eps[0].episode_id, 4).is_none());
        assert!(cache.get("synth/train/3", "nope", 0).is_none());

        let dir = tempfile::tempdir().unwrap();
        let (a, b) = (dir.path().join("a.goals"), dir.path().join("b.goals"));
        cache.save(&a).unwrap();
        GoalCache::build(&eps, &enc, &cfg)
            .unwrap()
            .save(&b)
            .unwrap();
        assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
        assert_eq!(GoalCache::load(&a).unwrap(), cache);
        let bytes = std::fs::read(&a).unwrap();
        std::fs::write(&b, &bytes[..bytes.len() - 8]).unwrap();
        let e = GoalCache::load(&b).unwrap_err().to_string();
        assert!(e.contains("b.goals") && e.contains("expected"), "{e}");
    }
}
