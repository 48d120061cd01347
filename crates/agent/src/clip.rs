//! The `clip:PATH` goal encoder: real CLIP from a TorchScript archive with `encode_image` and
//! `encode_text` methods (OpenAI's released `RN50.pt` and `ViT-B-32.pt` are such archives), run
//! through tch's `CModule`.
//!
//! Images get CLIP's preprocessing: bicubic resize of the shorter side to 224, centre crop to
//! 224×224, scaling to [0, 1] and normalisation by CLIP's mean and standard deviation. Texts get
//! CLIP's BPE tokenizer (OpenAI's vocabulary, from the `instant-clip-tokenizer` crate) between the
//! start and end tokens, cut or zero-padded to the context of 77. The dimension is read from the
//! model when it loads.

use std::path::{Path, PathBuf};

use instant_clip_tokenizer::{Token, Tokenizer};
use tch::{CModule, Device, Kind, Tensor};
use zson_sim::render::Outputs;

use crate::encoder::{EncoderError, GoalEncoder, View, fingerprint_of, normalize, require_rgb};

/// CLIP's input side.
pub const INPUT_SIZE: i64 = 224;
/// CLIP's text context length.
pub const CONTEXT: usize = 77;
/// CLIP's per-channel mean (RGB).
pub const MEAN: [f64; 3] = [0.481_454_66, 0.457_827_5, 0.408_210_73];
/// CLIP's per-channel standard deviation (RGB).
pub const STD: [f64; 3] = [0.268_629_54, 0.261_302_58, 0.275_777_11];

/// Errors of loading or running a CLIP archive.
#[derive(Debug, thiserror::Error)]
pub enum ClipError {
    /// The archive could not be loaded.
    #[error("{path}: not a TorchScript archive libtorch can load: {message}")]
    Load {
        /// The file.
        path: PathBuf,
        /// What libtorch said.
        message: String,
    },
    /// A method is missing or failed on a test input.
    #[error(
        "{path}: {method} failed (a CLIP archive has encode_image(images) and encode_text(tokens)): {message}"
    )]
    Method {
        /// The file.
        path: PathBuf,
        /// The method.
        method: &'static str,
        /// What libtorch said.
        message: String,
    },
    /// The two methods disagree on the dimension.
    #[error("{path}: encode_image gives {image}-d embeddings but encode_text {text}-d")]
    Dimensions {
        /// The file.
        path: PathBuf,
        /// Image embedding size.
        image: i64,
        /// Text embedding size.
        text: i64,
    },
}

/// CLIP from a TorchScript archive.
pub struct ClipEncoder {
    path: PathBuf,
    module: CModule,
    tokenizer: Tokenizer,
    device: Device,
    dim: usize,
    fingerprint: String,
}

impl std::fmt::Debug for ClipEncoder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ClipEncoder")
            .field("path", &self.path)
            .field("dim", &self.dim)
            .finish()
    }
}

impl ClipEncoder {
    /// Loads `path` on `device` and checks both methods on a test input.
    pub fn load(path: &Path, device: Device) -> Result<Self, ClipError> {
        let mut module = CModule::load_on_device(path, device).map_err(|e| ClipError::Load {
            path: path.to_path_buf(),
            message: libtorch_message(&e),
        })?;
        module.set_eval();
        let bytes = std::fs::read(path).map_err(|e| ClipError::Load {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        let tokenizer = Tokenizer::new();
        let mut enc = Self {
            path: path.to_path_buf(),
            module,
            tokenizer,
            device,
            dim: 0,
            fingerprint: fingerprint_of(&bytes),
        };
        let image = enc.run_image(&Tensor::zeros(
            [1, 3, INPUT_SIZE, INPUT_SIZE],
            (Kind::Float, device),
        ))?;
        let text = enc.run_text(&enc.tokens("a photo of a chair"))?;
        let (di, dt) = (image.size().last().copied(), text.size().last().copied());
        match (di, dt) {
            (Some(a), Some(b)) if a == b && a > 0 => enc.dim = a as usize,
            (a, b) => {
                return Err(ClipError::Dimensions {
                    path: path.to_path_buf(),
                    image: a.unwrap_or(0),
                    text: b.unwrap_or(0),
                });
            }
        }
        Ok(enc)
    }

    fn method(&self, method: &'static str, input: &Tensor) -> Result<Tensor, ClipError> {
        tch::no_grad(|| self.module.method_ts(method, &[input])).map_err(|e| ClipError::Method {
            path: self.path.clone(),
            method,
            message: e.to_string(),
        })
    }

    fn run_image(&self, images: &Tensor) -> Result<Tensor, ClipError> {
        self.method("encode_image", images)
    }

    fn run_text(&self, tokens: &Tensor) -> Result<Tensor, ClipError> {
        self.method("encode_text", tokens)
    }

    fn tokens(&self, text: &str) -> Tensor {
        Tensor::from_slice(&tokens(&self.tokenizer, text))
            .view([1, CONTEXT as i64])
            .to_device(self.device)
    }

    fn preprocess(&self, width: usize, height: usize, rgb: &[u8]) -> Tensor {
        preprocess(width, height, rgb).to_device(self.device)
    }

    fn to_vec(&self, t: &Tensor) -> Vec<f32> {
        let flat = t.to_kind(Kind::Float).to_device(Device::Cpu).flatten(0, -1);
        let mut v: Vec<f32> = Vec::<f32>::try_from(&flat).unwrap_or_default();
        normalize(&mut v);
        v
    }
}

/// libtorch's message without the C++ stack trace it appends.
fn libtorch_message(e: &tch::TchError) -> String {
    let text = e.to_string();
    let cut = text.find("\nException raised from").unwrap_or(text.len());
    let first = text[..cut].trim();
    // Its first sentence is the useful part ("... not a ZIP archive. This is an internal ...").
    first.lines().next().unwrap_or(first).trim().to_string()
}

/// CLIP's tokens of `text`: start, BPE tokens, end, cut or zero-padded to the context of 77.
pub fn tokens(tokenizer: &Tokenizer, text: &str) -> Vec<i64> {
    let mut ids: Vec<Token> = vec![tokenizer.start_of_text()];
    tokenizer.encode(text, &mut ids);
    ids.truncate(CONTEXT - 1);
    ids.push(tokenizer.end_of_text());
    let mut row: Vec<i64> = ids.into_iter().map(|t| i64::from(t.to_u16())).collect();
    row.resize(CONTEXT, 0);
    row
}

/// CLIP's preprocessing of an RGB image (3 bytes a pixel, row-major): `[1, 3, 224, 224]` on the
/// CPU.
pub fn preprocess(width: usize, height: usize, rgb: &[u8]) -> Tensor {
    {
        let img = Tensor::from_slice(rgb)
            .view([height as i64, width as i64, 3])
            .permute([2, 0, 1])
            .unsqueeze(0)
            .to_kind(Kind::Float)
            / 255.0;
        // Shorter side to 224, bicubic, then the centre 224×224.
        let (h, w) = (height as f64, width as f64);
        let scale = INPUT_SIZE as f64 / h.min(w);
        let (nh, nw) = (
            ((h * scale).round() as i64).max(INPUT_SIZE),
            ((w * scale).round() as i64).max(INPUT_SIZE),
        );
        let resized = img
            .upsample_bicubic2d([nh, nw], false, None, None)
            .clamp(0.0, 1.0);
        let (top, left) = ((nh - INPUT_SIZE) / 2, (nw - INPUT_SIZE) / 2);
        let crop = resized
            .narrow(2, top, INPUT_SIZE)
            .narrow(3, left, INPUT_SIZE);
        let mean = Tensor::from_slice(&MEAN)
            .view([1, 3, 1, 1])
            .to_kind(Kind::Float);
        let std = Tensor::from_slice(&STD)
            .view([1, 3, 1, 1])
            .to_kind(Kind::Float);
        (crop - mean) / std
    }
}

impl GoalEncoder for ClipEncoder {
    fn name(&self) -> String {
        format!("clip:{}", self.path.display())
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
        require_rgb(f, "clip")?;
        let x = self.preprocess(f.width, f.height, &f.rgb);
        let out = self
            .run_image(&x)
            .map_err(|e| EncoderError::Model(e.to_string()))?;
        Ok(self.to_vec(&out))
    }

    fn embed_text(&self, text: &str) -> Result<Vec<f32>, EncoderError> {
        let out = self
            .run_text(&self.tokens(text))
            .map_err(|e| EncoderError::Model(e.to_string()))?;
        Ok(self.to_vec(&out))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tokens_follow_clip_with_its_context_of_77() {
        let t = tokens(&Tokenizer::new(), "Hi there");
        assert_eq!(&t[..4], &[49406, 1883, 997, 49407]);
        assert!(t[4..].iter().all(|&x| x == 0));
        assert_eq!(t.len(), CONTEXT);
        let long = tokens(&Tokenizer::new(), &"chair ".repeat(200));
        assert_eq!(long.len(), CONTEXT);
        assert_eq!(
            long[CONTEXT - 1],
            49407,
            "a long text still ends with the end token"
        );
    }

    #[test]
    fn preprocessing_resizes_crops_and_normalises() {
        // A 128×96 image, grey on the left half and white on the right.
        let (w, h) = (128usize, 96usize);
        let rgb: Vec<u8> = (0..w * h)
            .flat_map(|i| {
                let v = if i % w < w / 2 { 128u8 } else { 255 };
                [v, v, v]
            })
            .collect();
        let x = preprocess(w, h, &rgb);
        assert_eq!(x.size(), vec![1, 3, INPUT_SIZE, INPUT_SIZE]);
        // The shorter side (96) becomes 224, so the width becomes 299 and the crop keeps the
        // middle: both halves are still there, each channel normalised by CLIP's numbers.
        let at = |c: i64, col: i64| x.double_value(&[0, c, 112, col]);
        for c in 0..3 {
            let grey = (128.0 / 255.0 - MEAN[c as usize]) / STD[c as usize];
            let white = (1.0 - MEAN[c as usize]) / STD[c as usize];
            assert!((at(c, 10) - grey).abs() < 1e-3, "grey in channel {c}");
            assert!((at(c, 213) - white).abs() < 1e-3, "white in channel {c}");
        }
    }
}
