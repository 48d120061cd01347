//! zclip's two towers and its loss. The image tower is a small convolutional network over RGB
//! alone (128×128, GroupNorm, then a learned spatial pooling: a softmax over the feature map's
//! cells, so the view's embedding can weigh what is where, as CLIP RN50's attention pooling has
//! positional embeddings); the text tower is a bag of CLIP BPE tokens
//! (CLIP's tokenizer, each token hashed into two of [`ZclipConfig::buckets`] rows whose sum is
//! its vector, so no two tokens of the vocabulary share one) followed by a two-layer MLP. Both
//! end in CLIP RN50's 1024 dimensions, unit length. The loss is CLIP's symmetric InfoNCE with a
//! learned temperature, with one change: the targets are weights, so a caption is a positive of
//! every view of the batch it is true of, not only of its own (the views of one category in a
//! batch do not push each other's captions away), and more so of the views that are of its subject
//! (`zson-train-clip`'s `positives`).

use instant_clip_tokenizer::{Token, Tokenizer};
use tch::nn::{self, Module};
use tch::{Device, Kind, Tensor};
use zson_sim::render::Frame;

use crate::semnav::{conv, frames_tensor};

/// zclip's sizes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct ZclipConfig {
    /// Side of the square RGB input, pixels.
    pub image_size: i64,
    /// Channels of the first convolution (the next stages double it, up to 8×).
    pub width: i64,
    /// Rows of the text tower's hashed token table.
    pub buckets: i64,
    /// Width of a token vector.
    pub token_dim: i64,
    /// The shared embedding's dimension.
    pub dim: i64,
}

impl Default for ZclipConfig {
    fn default() -> Self {
        Self {
            image_size: 128,
            width: 32,
            buckets: 8192,
            token_dim: 256,
            dim: 1024,
        }
    }
}

/// CLIP's starting temperature, 0.07 (its logit scale is learned as a logarithm, clamped at 100).
pub const INITIAL_TEMPERATURE: f64 = 0.07;

/// The two towers and the temperature.
pub struct Zclip {
    config: ZclipConfig,
    /// The convolutions, to the 8×8 feature map.
    image: nn::Sequential,
    /// The spatial pooling's logits, one a feature-map cell (row by row).
    pool_logits: Tensor,
    image_proj: nn::Linear,
    tokens: nn::Embedding,
    text: nn::Sequential,
    log_scale: Tensor,
    tokenizer: Tokenizer,
    device: Device,
}

impl std::fmt::Debug for Zclip {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Zclip")
            .field("config", &self.config)
            .finish()
    }
}

/// CLIP's per-channel mean and standard deviation, as zclip normalises its input too.
const MEAN: [f64; 3] = crate::clip::MEAN;
const STD: [f64; 3] = crate::clip::STD;

/// Rows scaled to unit length.
fn unit(e: &Tensor) -> Tensor {
    e / e.norm_scalaropt_dim(2, [1], true).clamp_min(1e-6)
}

fn gn(p: nn::Path, c: i64) -> nn::GroupNorm {
    nn::group_norm(p, 8, c, Default::default())
}

impl Zclip {
    /// A freshly initialised model with its variables under `p`.
    pub fn new(p: &nn::Path, config: ZclipConfig) -> Self {
        let w = config.width;
        let mut image = nn::seq();
        let mut cin = 3;
        // The feature map's side: each convolution divides it by its stride, rounding up
        // (padding k / 2).
        let mut side = config.image_size;
        // 128 → 64 → 32 → 16 → 8, then one more 3×3 at 8×8.
        for (k, (cout, kernel, stride)) in [
            (w, 5, 2),
            (2 * w, 3, 2),
            (4 * w, 3, 2),
            (8 * w, 3, 2),
            (8 * w, 3, 1),
        ]
        .into_iter()
        .enumerate()
        {
            image = image
                .add(conv(p / format!("conv{k}"), cin, cout, kernel, stride))
                .add(gn(p / format!("norm{k}"), cout))
                .add_fn(|x| x.relu());
            cin = cout;
            side = (side + stride - 1) / stride;
        }
        // Zero logits: average pooling to start with.
        let pool_logits = p.var("pool_logits", &[side * side], nn::Init::Const(0.0));
        let image_proj = nn::linear(p / "image_proj", cin, config.dim, Default::default());
        let tokens = nn::embedding(
            p / "tokens",
            config.buckets,
            config.token_dim,
            Default::default(),
        );
        let text = nn::seq()
            .add(nn::linear(
                p / "text1",
                config.token_dim,
                2 * config.token_dim,
                Default::default(),
            ))
            .add_fn(|x| x.gelu("none"))
            .add(nn::linear(
                p / "text_proj",
                2 * config.token_dim,
                config.dim,
                Default::default(),
            ));
        let log_scale = p.var(
            "log_scale",
            &[],
            nn::Init::Const((1.0 / INITIAL_TEMPERATURE).ln()),
        );
        Self {
            config,
            image,
            pool_logits,
            image_proj,
            tokens,
            text,
            log_scale,
            tokenizer: Tokenizer::new(),
            device: p.device(),
        }
    }

    /// The sizes.
    pub fn config(&self) -> ZclipConfig {
        self.config
    }

    /// The learned logit scale (1 / temperature), clamped at 100 as CLIP clamps it.
    pub fn logit_scale(&self) -> Tensor {
        self.log_scale.exp().clamp_max(100.0)
    }

    /// Frames' RGB as the image tower's input: `[n, 3, s, s]` at the model's side `s` (resized
    /// bilinearly as SemanticNav's input is), scaled to [0, 1] and normalised by CLIP's mean and
    /// standard deviation. Every frame needs RGB pixels.
    pub fn images(&self, frames: &[&Frame]) -> Tensor {
        let mean = Tensor::from_slice(&MEAN)
            .view([1, 3, 1, 1])
            .to_kind(Kind::Float)
            .to_device(self.device);
        let std = Tensor::from_slice(&STD)
            .view([1, 3, 1, 1])
            .to_kind(Kind::Float)
            .to_device(self.device);
        (frames_tensor(frames, self.config.image_size, self.device) - mean) / std
    }

    /// The feature map `[n, c, h, w]` pooled over its cells by the learned weights: `[n, c]`.
    fn pool(&self, map: &Tensor) -> Tensor {
        let w = self
            .pool_logits
            .softmax(0, Kind::Float)
            .view([1, 1, map.size()[2], map.size()[3]]);
        (map * w).sum_dim_intlist(&[2i64, 3][..], false, Kind::Float)
    }

    /// Unit image embeddings `[n, dim]` of preprocessed images.
    pub fn encode_images(&self, x: &Tensor) -> Tensor {
        let pooled = self.pool(&self.image.forward(x));
        unit(&self.image_proj.forward(&pooled))
    }

    /// One image's unit embedding `[1, dim]` and the unit embeddings `[k·k, dim]` of its `k`×`k`
    /// regions, row by row from the top left, from one pass: the feature map is pooled over the
    /// whole as [`encode_images`](Self::encode_images) pools it, and average-pooled over each
    /// region (adaptive pooling, as MaskCLIP reads CLIP's dense features), then projected.
    pub fn encode_image_regions(&self, x: &Tensor, k: i64) -> (Tensor, Tensor) {
        let map = self.image.forward(x);
        let whole = self.pool(&map);
        let regions = map
            .adaptive_avg_pool2d([k, k])
            .flatten(2, 3)
            .squeeze_dim(0)
            .transpose(0, 1);
        (
            unit(&self.image_proj.forward(&whole)),
            unit(&self.image_proj.forward(&regions)),
        )
    }

    /// The two table rows of each CLIP BPE token of `text` (its start and end tokens included).
    pub fn token_rows(&self, text: &str) -> Vec<i64> {
        let mut ids: Vec<Token> = vec![self.tokenizer.start_of_text()];
        self.tokenizer.encode(&text.to_lowercase(), &mut ids);
        ids.push(self.tokenizer.end_of_text());
        let b = self.config.buckets as u64;
        ids.into_iter()
            .flat_map(|t| {
                let t = u64::from(t.to_u16());
                // Two multiplicative hashes: a token's pair of rows is its own.
                let h1 = t.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 17;
                let h2 = t.wrapping_mul(0xC2B2_AE3D_27D4_EB4F) >> 23;
                [(h1 % b) as i64, (h2 % b) as i64]
            })
            .collect()
    }

    /// Unit text embeddings `[n, dim]`: each text's token vectors averaged, then the MLP.
    pub fn encode_texts(&self, texts: &[&str]) -> Tensor {
        let rows: Vec<Vec<i64>> = texts.iter().map(|t| self.token_rows(t)).collect();
        let len = rows.iter().map(Vec::len).max().unwrap_or(1).max(1);
        let mut flat = Vec::with_capacity(rows.len() * len);
        let mut mask = Vec::with_capacity(rows.len() * len);
        for r in &rows {
            for k in 0..len {
                flat.push(r.get(k).copied().unwrap_or(0));
                mask.push(if k < r.len() { 1.0f32 } else { 0.0 });
            }
        }
        let n = rows.len() as i64;
        let ids = Tensor::from_slice(&flat)
            .view([n, len as i64])
            .to_device(self.device);
        let mask = Tensor::from_slice(&mask)
            .view([n, len as i64, 1])
            .to_device(self.device);
        let v = self.tokens.forward(&ids) * &mask;
        let bag = v.sum_dim_intlist(&[1i64][..], false, Kind::Float)
            / mask.sum_dim_intlist(&[1i64][..], false, Kind::Float);
        unit(&self.text.forward(&bag))
    }
}

/// CLIP's symmetric InfoNCE over a batch of image embeddings `images` `[n, d]` and text
/// embeddings `texts` `[m, d]` (unit length), at logit scale `scale`. `positive` `[n, m]` (weights
/// ≥ 0) says how true each text is of each image; every image and every text needs a positive
/// one. The image→text loss is the cross-entropy of each image's softmax over texts against its
/// row of weights, normalised to sum to 1; the text→image loss likewise by columns; the result is
/// their mean.
pub fn contrastive_loss(
    images: &Tensor,
    texts: &Tensor,
    positive: &Tensor,
    scale: &Tensor,
) -> Tensor {
    let logits = images.matmul(&texts.tr()) * scale;
    let pos = positive.to_kind(Kind::Float);
    let i2t = -(logits.log_softmax(1, Kind::Float)
        * (&pos / pos.sum_dim_intlist(&[1i64][..], true, Kind::Float)))
    .sum_dim_intlist(&[1i64][..], false, Kind::Float)
    .mean(Kind::Float);
    let t2i = -(logits.log_softmax(0, Kind::Float)
        * (&pos / pos.sum_dim_intlist(&[0i64][..], true, Kind::Float)))
    .sum_dim_intlist(&[0i64][..], false, Kind::Float)
    .mean(Kind::Float);
    (i2t + t2i) / 2.0
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::nn::OptimizerConfig;

    fn tiny() -> ZclipConfig {
        ZclipConfig {
            image_size: 16,
            width: 8,
            buckets: 512,
            token_dim: 32,
            dim: 64,
        }
    }

    #[test]
    fn the_loss_is_ln_n_for_equal_logits_and_near_zero_for_a_perfect_match() {
        let n = 8;
        let eye = Tensor::eye(n, (Kind::Float, Device::Cpu));
        let flat = Tensor::ones([n, 4], (Kind::Float, Device::Cpu)) / 2.0;
        let l = contrastive_loss(&flat, &flat, &eye, &Tensor::from(10.0f32));
        assert!((l.double_value(&[]) - (n as f64).ln()).abs() < 1e-5);
        let l = contrastive_loss(&eye, &eye, &eye, &Tensor::from(100.0f32));
        assert!(l.double_value(&[]) < 1e-6);
        // Two positives an image: each gets half its probability, so image → text costs ln 2
        // and text → image (one image a text) nothing.
        let images = Tensor::from_slice(&[1.0f32, 0.0, 0.0, 1.0]).view([2, 2]);
        let texts = Tensor::from_slice(&[1.0f32, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 1.0]).view([4, 2]);
        let pos = Tensor::from_slice(&[1.0f32, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0]).view([2, 4]);
        let l = contrastive_loss(&images, &texts, &pos, &Tensor::from(100.0f32));
        assert!((l.double_value(&[]) - 2f64.ln() / 2.0).abs() < 1e-4, "{l}");
    }

    #[test]
    fn regions_pool_the_feature_map_and_the_whole_is_the_image_embedding() {
        tch::manual_seed(3);
        let vs = nn::VarStore::new(Device::Cpu);
        // 48 px in: a 3×3 feature map, so each of the 3×3 regions is one cell.
        let m = Zclip::new(
            &vs.root(),
            ZclipConfig {
                image_size: 48,
                ..tiny()
            },
        );
        let x = Tensor::rand([1, 3, 48, 48], (Kind::Float, Device::Cpu));
        let (whole, regions) = m.encode_image_regions(&x, 3);
        assert_eq!(regions.size(), [9, 64]);
        let max_diff = |a: &Tensor, b: &Tensor| (a - b).abs().max().double_value(&[]);
        assert!(max_diff(&whole, &m.encode_images(&x)) < 1e-5);
        let map = m.image.forward(&x);
        assert_eq!(map.size(), [1, 64, 3, 3]);
        // Zero logits pool evenly; logits favouring the centre cell make the whole that cell.
        let mean = map.mean_dim(&[2i64, 3][..], false, Kind::Float);
        assert!(max_diff(&whole, &unit(&m.image_proj.forward(&mean))) < 1e-5);
        let centre = unit(&m.image_proj.forward(&map.select(2, 1).select(2, 1)));
        tch::no_grad(|| {
            let logits = m.pool_logits.shallow_clone();
            let _ = logits.get(4).fill_(50.0);
        });
        assert!(max_diff(&m.encode_images(&x), &centre) < 1e-5);
        for (i, (y, xx)) in (0..3).flat_map(|y| (0..3).map(move |x| (y, x))).enumerate() {
            let cell = map.select(2, y).select(2, xx);
            let want = unit(&m.image_proj.forward(&cell));
            assert!(
                max_diff(&regions.get(i as i64).unsqueeze(0), &want) < 1e-5,
                "region {i}"
            );
        }
    }

    #[test]
    fn distinct_tokens_get_distinct_rows() {
        let vs = nn::VarStore::new(Device::Cpu);
        let m = Zclip::new(&vs.root(), ZclipConfig::default());
        let mut seen = std::collections::HashMap::new();
        let words: Vec<String> = crate::vocab::SYNONYMS
            .iter()
            .map(|(w, _)| w.to_string())
            .chain(
                zson_sim::category::Category::ALL
                    .iter()
                    .map(|c| c.name().replace('_', " ")),
            )
            .chain(
                [
                    "image",
                    "rendering",
                    "view",
                    "close-up",
                    "small",
                    "large",
                    "kitchen",
                    "bedroom",
                ]
                .map(String::from),
            )
            .collect();
        for w in &words {
            let rows = m.token_rows(w);
            // Start and end tokens, then the word's.
            let word_rows = rows[2..rows.len() - 2].to_vec();
            if let Some(prev) = seen.insert(word_rows.clone(), w.clone()) {
                assert_eq!(&prev, w, "{prev:?} and {w:?} share rows {word_rows:?}");
            }
        }
    }

    /// A tiny model learns to pair eight coloured images with eight words: the loss falls and
    /// retrieval is right both ways.
    #[test]
    fn a_tiny_model_learns_to_pair_colours_with_words() {
        tch::manual_seed(0);
        let vs = nn::VarStore::new(Device::Cpu);
        let m = Zclip::new(&vs.root(), tiny());
        let mut opt = nn::Adam::default().build(&vs, 3e-3).unwrap();
        let words = [
            "sofa", "bed", "toilet", "sink", "stove", "plant", "chair", "desk",
        ];
        let colours: [[u8; 3]; 8] = [
            [200, 30, 30],
            [30, 200, 30],
            [30, 30, 200],
            [200, 200, 30],
            [200, 30, 200],
            [30, 200, 200],
            [240, 240, 240],
            [20, 20, 20],
        ];
        let s = 16usize;
        let frames: Vec<Frame> = colours
            .iter()
            .map(|c| Frame {
                width: s,
                height: s,
                rgb: c.iter().copied().cycle().take(s * s * 3).collect(),
                ..Frame::default()
            })
            .collect();
        let x = m.images(&frames.iter().collect::<Vec<_>>());
        let texts: Vec<String> = words
            .iter()
            .map(|w| format!("an image of a {w}."))
            .collect();
        let texts: Vec<&str> = texts.iter().map(String::as_str).collect();
        let eye = Tensor::eye(8, (Kind::Float, Device::Cpu));
        let loss_now = |m: &Zclip| {
            contrastive_loss(
                &m.encode_images(&x),
                &m.encode_texts(&texts),
                &eye,
                &m.logit_scale(),
            )
        };
        let first = loss_now(&m).double_value(&[]);
        for _ in 0..150 {
            let l = loss_now(&m);
            opt.backward_step(&l);
        }
        let last = loss_now(&m).double_value(&[]);
        assert!(last < first / 10.0, "loss {first} → {last}");
        let sim = m.encode_images(&x).matmul(&m.encode_texts(&texts).tr());
        let arange = Tensor::arange(8, (Kind::Int64, Device::Cpu));
        assert!(sim.argmax(1, false).equal(&arange), "image → text");
        assert!(sim.argmax(0, false).equal(&arange), "text → image");
    }
}
