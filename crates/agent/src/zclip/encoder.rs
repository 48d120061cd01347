//! The `zclip` goal encoder: a trained zclip checkpoint through [`GoalEncoder`]. Views are
//! embedded from their RGB pixels alone, texts from their words, so its embeddings carry no
//! privileged input.

use std::path::{Path, PathBuf};

use tch::{Device, Kind, Tensor, nn};
use zson_sim::render::Outputs;

use crate::encoder::{EncoderError, GoalEncoder, View, fingerprint_of, require_rgb};
use crate::zclip::model::{Zclip, ZclipConfig};

const MAGIC: &[u8; 8] = b"ZSONCLIP";
const FORMAT: u32 = 1;

/// What a checkpoint says about itself, besides its weights.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ZclipHeader {
    /// The model's sizes.
    pub config: ZclipConfig,
    /// Optimiser steps it was trained for.
    pub steps: u64,
    /// The command (or test) that trained it.
    pub trained_by: String,
}

/// Errors of reading or writing a zclip checkpoint.
#[derive(Debug, thiserror::Error)]
pub enum ZclipError {
    /// The file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// The file is not a zclip checkpoint of this format.
    #[error("{path}: not a zclip checkpoint ({what})")]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        what: String,
    },
}

/// Writes `vs` (holding a [`Zclip`] of `header.config`) to `path`, through a temporary file
/// renamed into place.
pub fn save(path: &Path, header: &ZclipHeader, vs: &nn::VarStore) -> Result<(), ZclipError> {
    let io = |source| ZclipError::Io {
        path: path.to_path_buf(),
        source,
    };
    let format = |what: String| ZclipError::Format {
        path: path.to_path_buf(),
        what,
    };
    let json = serde_json::to_vec(header).map_err(|e| format(e.to_string()))?;
    let mut named: Vec<(String, Tensor)> = vs.variables().into_iter().collect();
    named.sort_by(|a, b| a.0.cmp(&b.0));
    let mut weights = Vec::new();
    Tensor::save_multi_to_stream(&named, &mut weights).map_err(|e| format(e.to_string()))?;
    crate::framed::write_file(path, MAGIC, FORMAT, &json, &weights).map_err(io)
}

/// Reads a checkpoint into a model on `device`.
pub fn load(path: &Path, device: Device) -> Result<(ZclipHeader, nn::VarStore, Zclip), ZclipError> {
    let bytes = std::fs::read(path).map_err(|source| ZclipError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    load_bytes(path, &bytes, device)
}

/// [`load`] of a checkpoint's bytes, read from `path` (which errors name).
fn load_bytes(
    path: &Path,
    bytes: &[u8],
    device: Device,
) -> Result<(ZclipHeader, nn::VarStore, Zclip), ZclipError> {
    let bad = |what: String| ZclipError::Format {
        path: path.to_path_buf(),
        what,
    };
    let (json, weights) =
        crate::framed::split(bytes, MAGIC, FORMAT).map_err(|e| bad(e.to_string()))?;
    let header: ZclipHeader =
        serde_json::from_slice(json).map_err(|e| bad(format!("header: {e}")))?;
    let mut vs = nn::VarStore::new(device);
    let model = Zclip::new(&vs.root(), header.config);
    vs.load_from_stream(std::io::Cursor::new(weights))
        .map_err(|e| bad(format!("weights: {e}")))?;
    Ok((header, vs, model))
}

/// A zclip checkpoint as a goal encoder.
pub struct ZclipEncoder {
    path: PathBuf,
    /// The name `--goal-encoder` knows it by.
    name: String,
    dim: usize,
    fingerprint: String,
    // tch's modules are `Send` but not `Sync`; workers take turns.
    model: std::sync::Mutex<Zclip>,
    // Owns the model's variables.
    _vs: nn::VarStore,
}

impl std::fmt::Debug for ZclipEncoder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ZclipEncoder")
            .field("path", &self.path)
            .finish()
    }
}

impl ZclipEncoder {
    /// Loads the checkpoint at `path` (on the CPU: goal embeddings are a few a step), named
    /// `zclip:PATH`.
    pub fn load(path: &Path) -> Result<Self, ZclipError> {
        Self::load_named(path, &format!("zclip:{}", path.display()))
    }

    /// Loads the checkpoint at `path` under the name `name` (the shipped one is `zclip`).
    pub fn load_named(path: &Path, name: &str) -> Result<Self, ZclipError> {
        let bytes = std::fs::read(path).map_err(|source| ZclipError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let (header, vs, model) = load_bytes(path, &bytes, Device::Cpu)?;
        Ok(Self {
            path: path.to_path_buf(),
            name: name.to_string(),
            dim: header.config.dim as usize,
            fingerprint: fingerprint_of(&bytes),
            model: std::sync::Mutex::new(model),
            _vs: vs,
        })
    }

    fn with_model<T>(
        &self,
        f: impl FnOnce(&Zclip) -> Result<T, EncoderError>,
    ) -> Result<T, EncoderError> {
        // A worker that panicked mid-embedding leaves the weights as they were: read-only here.
        let m = self.model.lock().unwrap_or_else(|p| p.into_inner());
        tch::no_grad(|| f(&m))
    }

    fn to_vec(t: &Tensor) -> Result<Vec<f32>, EncoderError> {
        Vec::<f32>::try_from(t.to_kind(Kind::Float).flatten(0, -1))
            .map_err(|e| EncoderError::Model(e.to_string()))
    }
}

impl GoalEncoder for ZclipEncoder {
    fn name(&self) -> String {
        self.name.clone()
    }

    fn dim(&self) -> usize {
        self.dim
    }

    fn outputs(&self) -> Outputs {
        Outputs::RGB
    }

    fn fingerprint(&self) -> String {
        self.fingerprint.clone()
    }

    fn embed_view(&self, view: View<'_>) -> Result<Vec<f32>, EncoderError> {
        let f = view.frame;
        require_rgb(f, "zclip")?;
        self.with_model(|m| Self::to_vec(&m.encode_images(&m.images(&[f]))))
    }

    fn embed_patches(&self, view: View<'_>, k: usize) -> Result<Vec<Vec<f32>>, EncoderError> {
        Ok(self.embed_view_and_patches(view, k)?.1)
    }

    fn embed_view_and_patches(
        &self,
        view: View<'_>,
        k: usize,
    ) -> Result<(Vec<f32>, Vec<Vec<f32>>), EncoderError> {
        let f = view.frame;
        require_rgb(f, "zclip")?;
        self.with_model(|m| {
            let (whole, patches) = m.encode_image_regions(&m.images(&[f]), k as i64);
            let patches = Self::to_vec(&patches)?;
            Ok((
                Self::to_vec(&whole)?,
                patches.chunks(self.dim).map(<[f32]>::to_vec).collect(),
            ))
        })
    }

    fn embed_text(&self, text: &str) -> Result<Vec<f32>, EncoderError> {
        self.with_model(|m| Self::to_vec(&m.encode_texts(&[text])))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::encoder::similarity;
    use std::sync::Arc;
    use zson_sim::config::AgentConfig;
    use zson_sim::generator::{SceneGenerator, Split};
    use zson_sim::geometry::{SceneGeometry, SemanticLabels};
    use zson_sim::rng::Rng;

    fn tiny() -> ZclipConfig {
        ZclipConfig {
            image_size: 32,
            width: 8,
            buckets: 512,
            token_dim: 32,
            dim: 64,
        }
    }

    fn write(dir: &Path) -> PathBuf {
        tch::manual_seed(3);
        let vs = nn::VarStore::new(Device::Cpu);
        let _ = Zclip::new(&vs.root(), tiny());
        let path = dir.join("z.ckpt");
        let header = ZclipHeader {
            config: tiny(),
            steps: 0,
            trained_by: "a test".into(),
        };
        save(&path, &header, &vs).unwrap();
        path
    }

    #[test]
    fn a_saved_checkpoint_embeds_views_from_rgb_alone_and_texts_by_their_words() {
        let dir = tempfile::tempdir().unwrap();
        let path = write(dir.path());
        let (a, b) = (
            ZclipEncoder::load(&path).unwrap(),
            ZclipEncoder::load(&path).unwrap(),
        );
        assert_eq!(a.dim(), 64);
        assert!(a.name().starts_with("zclip:"));
        let scene = SceneGenerator::new().split_scene(Split::Val, 0).unwrap();
        let geo = Arc::new(SceneGeometry::new(scene).unwrap());
        let mut views = crate::zclip::views::HouseViews::new(geo.clone(), AgentConfig::A);
        let v = views.draw(&mut Rng::new(2)).unwrap();
        let embed = |e: &ZclipEncoder, frame: &zson_sim::render::Frame| {
            e.embed_view(View {
                frame,
                labels: SemanticLabels::of(&geo),
            })
            .unwrap()
        };
        let e = embed(&a, &v.frame);
        assert_eq!(e.len(), 64);
        assert!((similarity(&e, &e) - 1.0).abs() < 1e-4);
        assert_eq!(e, embed(&b, &v.frame), "loading twice gives one model");
        // The semantic pixels are not an input: blanking them changes nothing; the RGB does.
        let mut blank = v.frame.clone();
        blank.semantic.iter_mut().for_each(|s| *s = 0);
        assert_eq!(embed(&a, &blank), e);
        let mut darker = v.frame.clone();
        darker.rgb.iter_mut().for_each(|p| *p /= 2);
        assert_ne!(embed(&a, &darker), e);
        let mut none = v.frame.clone();
        none.rgb.clear();
        let err = a
            .embed_view(View {
                frame: &none,
                labels: SemanticLabels::of(&geo),
            })
            .unwrap_err();
        assert!(err.to_string().contains("RGB"), "{err}");
        let t = a.embed_text("a sink in the kitchen").unwrap();
        assert_eq!(t, b.embed_text("a sink in the kitchen").unwrap());
        assert_ne!(t, a.embed_text("a bed").unwrap());
    }

    #[test]
    fn files_that_are_not_checkpoints_are_refused_naming_them() {
        let dir = tempfile::tempdir().unwrap();
        let junk = dir.path().join("junk.ckpt");
        std::fs::write(&junk, b"not a checkpoint at all").unwrap();
        let err = ZclipEncoder::load(&junk).unwrap_err().to_string();
        assert!(
            err.contains("junk.ckpt") && err.contains("not a zclip checkpoint"),
            "{err}"
        );
        let missing = dir.path().join("missing.ckpt");
        let err = ZclipEncoder::load(&missing).unwrap_err().to_string();
        assert!(err.contains("missing.ckpt"), "{err}");
        // A checkpoint cut short: the weights do not load.
        let path = write(dir.path());
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
        let err = ZclipEncoder::load(&path).unwrap_err().to_string();
        assert!(err.contains("weights"), "{err}");
    }
}
