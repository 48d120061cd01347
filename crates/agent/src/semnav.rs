//! The SemanticNav policy (ZSON's agent) on tch: a visual encoder of the RGB observation, the
//! normalised goal embedding, a 32-d embedding of the previous action (with a start token), a
//! 2-layer LSTM, a categorical actor over the four actions and a critic.
//!
//! Visual encoders ([`VisualEncoder`], named in every checkpoint): `small` (three convolutions
//! and a linear layer, for CPU training), and GroupNorm ResNets with Habitat's half-width base of
//! 32 planes: ResNet-9 (ZER's: one basic block a stage), ResNet-18 and ResNet-50 (the paper's).
//!
//! Checkpoints are one file: a header (`ZSONCKPT`, format version, the [`SemNavConfig`] as JSON)
//! followed by the weights in libtorch's format, written in name order so that the same weights
//! give the same bytes. Loading rebuilds the network from the file's configuration and refuses one
//! whose goal dimension differs from the goal encoder's.

use std::io::Read;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use tch::nn::{self, Module, RNN};
use tch::{Device, Kind, Tensor};
use zson_sim::motion::Action;
use zson_sim::render::{Frame, Outputs};
use zson_sim::rng::Rng;
use zson_sim::task::{Env, Observation};

use crate::encoder::{GoalEncoder, View, observation_features};
use crate::policy::{Body, Decision, GoalSpec, Policy, PolicyError};

/// The visual encoders of the design.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum VisualEncoder {
    /// Three convolutions and a linear layer (CPU training).
    Small,
    /// ResNet-9 (ZER).
    Resnet9,
    /// ResNet-18.
    Resnet18,
    /// ResNet-50 with GroupNorm (the paper's).
    Resnet50Gn,
}

/// The network's shape: what a checkpoint records.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SemNavConfig {
    /// The visual encoder.
    pub visual: VisualEncoder,
    /// Input image side (square; observations are resized to it).
    pub image_size: i64,
    /// Goal embedding dimension (the goal encoder's).
    pub goal_dim: i64,
    /// The goal encoder the policy was trained with ("zclip", "concept", "clip:…").
    pub goal_encoder: String,
    /// That encoder's [`GoalEncoder::fingerprint`] (empty in checkpoints older than it, which
    /// are checked by the encoder's name instead).
    #[serde(default)]
    pub goal_encoder_fingerprint: String,
    /// Visual feature size.
    pub visual_dim: i64,
    /// Previous-action embedding size.
    pub action_dim: i64,
    /// LSTM hidden size.
    pub hidden: i64,
    /// LSTM layers.
    pub layers: i64,
    /// Width the goal embedding is projected to by a linear layer before the LSTM (0: the
    /// embedding goes in as it is). Keeps the recurrent core, and the shipped checkpoint, small.
    #[serde(default)]
    pub goal_proj: i64,
    /// EmbCLIP's option: the frozen goal encoder's embedding of the observation goes in beside
    /// the visual features (projected like the goal), with its cosine similarity to the goal.
    #[serde(default)]
    pub obs_embedding: bool,
    /// With `obs_embedding`: the view is also split into `patches`×`patches` and each patch's
    /// similarity to the goal goes in (centred; see `encoder::observation_features`), so the
    /// policy sees where in the view the goal is (0: off, as in older checkpoints).
    #[serde(default)]
    pub patches: i64,
}

impl SemNavConfig {
    /// The paper's recurrent core with the small CNN, for a goal encoder of `goal_dim`.
    pub fn small(goal_dim: i64, goal_encoder: &str) -> Self {
        Self {
            visual: VisualEncoder::Small,
            image_size: 128,
            goal_dim,
            goal_encoder: goal_encoder.to_string(),
            goal_encoder_fingerprint: String::new(),
            visual_dim: 512,
            action_dim: 32,
            hidden: 512,
            layers: 2,
            goal_proj: 0,
            obs_embedding: false,
            patches: 0,
        }
    }

    /// The network `zson-train` trains on a CPU by default: the small CNN at 64×64, the goal
    /// and (EmbCLIP) observation embeddings projected to 128 with 3×3 patch similarities, the
    /// paper's 2×512 LSTM. About 5.7 M parameters, a 22.7 MB checkpoint.
    pub fn cpu(goal_dim: i64, goal_encoder: &str) -> Self {
        Self {
            image_size: 64,
            goal_proj: 128,
            obs_embedding: true,
            patches: 3,
            ..Self::small(goal_dim, goal_encoder)
        }
    }

    /// Width of the goal (and observation-embedding) features that enter the LSTM.
    pub fn goal_width(&self) -> i64 {
        if self.goal_proj > 0 {
            self.goal_proj
        } else {
            self.goal_dim
        }
    }

    /// Patch similarities that go in (`patches`², 0 without the observation embedding).
    pub fn patch_count(&self) -> i64 {
        if self.obs_embedding {
            self.patches * self.patches
        } else {
            0
        }
    }

    /// Width of the observation features the network takes beside the image (the goal
    /// encoder's embedding of the view, then the patch similarities); 0 without them.
    pub fn obs_width(&self) -> i64 {
        if self.obs_embedding {
            self.goal_dim + self.patch_count()
        } else {
            0
        }
    }

    /// Width of the LSTM's input.
    pub fn lstm_input(&self) -> i64 {
        let obs = if self.obs_embedding {
            self.goal_width() + 1 + self.patch_count()
        } else {
            0
        };
        self.visual_dim + self.goal_width() + obs + self.action_dim
    }
}

/// Errors of the SemanticNav network and its checkpoints.
#[derive(Debug, thiserror::Error)]
pub enum SemNavError {
    /// The checkpoint could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// The file is not a checkpoint of this format.
    #[error("{path}: not a zson SemanticNav checkpoint ({what})")]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        what: String,
    },
    /// The checkpoint does not fit the goal encoder.
    #[error(
        "{path}: the policy takes {want}-d goal embeddings ({trained}) but the goal encoder {encoder} gives {got}-d"
    )]
    GoalDim {
        /// The file.
        path: PathBuf,
        /// The checkpoint's goal dimension.
        want: i64,
        /// The encoder it was trained with.
        trained: String,
        /// The encoder in use.
        encoder: String,
        /// Its dimension.
        got: usize,
    },
    /// The checkpoint was trained with another goal encoder: its inputs would mean something
    /// else.
    #[error(
        "{path}: trained with the goal encoder {trained} ({recorded}), not {given}; pass --goal-encoder with the weights it was trained with, or retrain it with these"
    )]
    OtherEncoder {
        /// The file.
        path: PathBuf,
        /// The name of the encoder it was trained with.
        trained: String,
        /// That encoder's fingerprint, as recorded ("unrecorded" in older checkpoints).
        recorded: String,
        /// The encoder in use and its fingerprint.
        given: String,
    },
    /// libtorch refused.
    #[error("libtorch: {0}")]
    Torch(#[from] tch::TchError),
}

impl SemNavConfig {
    /// Whether `encoder` is the one this network was trained with: the same fingerprint, or,
    /// for checkpoints that recorded none, the same name.
    pub fn trained_with(&self, encoder: &dyn GoalEncoder) -> bool {
        if self.goal_encoder_fingerprint.is_empty() {
            self.goal_encoder == encoder.name()
        } else {
            self.goal_encoder_fingerprint == encoder.fingerprint()
        }
    }

    /// The error for running this network, read from `path`, with `encoder`: `None` when it
    /// is the one it was trained with ([`trained_with`](Self::trained_with)).
    pub fn encoder_error(&self, path: &Path, encoder: &dyn GoalEncoder) -> Option<SemNavError> {
        (!self.trained_with(encoder)).then(|| SemNavError::OtherEncoder {
            path: path.to_path_buf(),
            trained: self.goal_encoder.clone(),
            recorded: if self.goal_encoder_fingerprint.is_empty() {
                "unrecorded".into()
            } else {
                self.goal_encoder_fingerprint.clone()
            },
            given: format!("{} ({})", encoder.name(), encoder.fingerprint()),
        })
    }
}

/// The network.
#[derive(Debug)]
pub struct SemNavNet {
    /// Its configuration.
    pub config: SemNavConfig,
    visual: nn::Sequential,
    goal_proj: Option<nn::Linear>,
    obs_proj: Option<nn::Linear>,
    action: nn::Embedding,
    lstm: nn::LSTM,
    /// The LSTM's weights per layer (`w_ih`, `w_hh`, `b_ih`, `b_hh`: the same variables), for
    /// single steps.
    cell: Vec<[Tensor; 4]>,
    actor: nn::Linear,
    critic: nn::Linear,
}

/// The small CNN: three convolutions and a linear layer.
fn small_cnn(p: &nn::Path, config: &SemNavConfig) -> Result<nn::Sequential, SemNavError> {
    let layer = |name: &str, i, o, k, stride| {
        let cfg = nn::ConvConfig {
            stride,
            ..Default::default()
        };
        nn::conv2d(p / name, i, o, k, cfg)
    };
    // 128 → 31 → 14 → 12 with these kernels and strides.
    let side = ((config.image_size - 8) / 4 + 1 - 4) / 2 + 1 - 2;
    if side < 1 {
        return Err(SemNavError::Format {
            path: PathBuf::new(),
            what: format!(
                "image size {} is too small (at least 36)",
                config.image_size
            ),
        });
    }
    Ok(nn::seq()
        .add(layer("v1", 3, 32, 8, 4))
        .add_fn(|x| x.relu())
        .add(layer("v2", 32, 64, 4, 2))
        .add_fn(|x| x.relu())
        .add(layer("v3", 64, 64, 3, 1))
        .add_fn(|x| x.relu().flatten(1, -1))
        .add(nn::linear(
            p / "v4",
            64 * side * side,
            config.visual_dim,
            Default::default(),
        ))
        .add_fn(|x| x.relu()))
}

/// ResNet building blocks.
#[derive(Clone, Copy)]
enum Block {
    /// Two 3×3 convolutions (ResNet-9, -18).
    Basic,
    /// 1×1, 3×3, 1×1 with 4× expansion (ResNet-50).
    Bottleneck,
}

/// Channels of the first stage (Habitat's ResNets for navigation use 32, half the usual).
const BASE_PLANES: i64 = 32;
/// GroupNorm groups (Habitat's: base planes / 2).
const GROUPS: i64 = BASE_PLANES / 2;

/// A `k`×`k` convolution without bias, padded to keep the side at stride 1.
pub(crate) fn conv(p: nn::Path, i: i64, o: i64, k: i64, stride: i64) -> nn::Conv2D {
    let cfg = nn::ConvConfig {
        stride,
        padding: k / 2,
        bias: false,
        ..Default::default()
    };
    nn::conv2d(p, i, o, k, cfg)
}

fn gn(p: nn::Path, c: i64) -> nn::GroupNorm {
    nn::group_norm(p, GROUPS, c, Default::default())
}

/// One residual block from `cin` channels; returns the block and its output channels.
fn block(
    p: &nn::Path,
    kind: Block,
    cin: i64,
    planes: i64,
    stride: i64,
) -> (nn::Func<'static>, i64) {
    let cout = match kind {
        Block::Basic => planes,
        Block::Bottleneck => planes * 4,
    };
    let down = (stride != 1 || cin != cout).then(|| {
        (
            conv(p / "down", cin, cout, 1, stride),
            gn(p / "down_gn", cout),
        )
    });
    let layers: Vec<(nn::Conv2D, nn::GroupNorm)> = match kind {
        Block::Basic => vec![
            (conv(p / "c1", cin, planes, 3, stride), gn(p / "g1", planes)),
            (conv(p / "c2", planes, planes, 3, 1), gn(p / "g2", planes)),
        ],
        Block::Bottleneck => vec![
            (conv(p / "c1", cin, planes, 1, 1), gn(p / "g1", planes)),
            (
                conv(p / "c2", planes, planes, 3, stride),
                gn(p / "g2", planes),
            ),
            (conv(p / "c3", planes, cout, 1, 1), gn(p / "g3", cout)),
        ],
    };
    let f = nn::func(move |x| {
        let last = layers.len() - 1;
        let mut y = x.shallow_clone();
        for (i, (c, g)) in layers.iter().enumerate() {
            y = y.apply(c).apply(g);
            if i < last {
                y = y.relu();
            }
        }
        let skip = match &down {
            Some((c, g)) => x.apply(c).apply(g),
            None => x.shallow_clone(),
        };
        (y + skip).relu()
    });
    (f, cout)
}

/// A GroupNorm ResNet: a 7×7 stem and max-pool, four stages, global average pooling and a
/// linear layer to the visual feature size.
fn resnet(p: &nn::Path, kind: Block, depths: &[usize; 4], config: &SemNavConfig) -> nn::Sequential {
    let stem = conv(p / "stem", 3, BASE_PLANES, 7, 2);
    let stem_gn = gn(p / "stem_gn", BASE_PLANES);
    let mut seq = nn::seq()
        .add(stem)
        .add(stem_gn)
        .add_fn(|x| x.relu().max_pool2d([3, 3], [2, 2], [1, 1], [1, 1], false));
    let mut cin = BASE_PLANES;
    for (stage, &n) in depths.iter().enumerate() {
        let planes = BASE_PLANES << stage;
        for b in 0..n {
            let stride = if stage > 0 && b == 0 { 2 } else { 1 };
            let (f, cout) = block(&(p / format!("s{stage}b{b}")), kind, cin, planes, stride);
            seq = seq.add(f);
            cin = cout;
        }
    }
    seq.add_fn(|x| x.adaptive_avg_pool2d([1, 1]).flatten(1, -1))
        .add(nn::linear(
            p / "fc",
            cin,
            config.visual_dim,
            Default::default(),
        ))
        .add_fn(|x| x.relu())
}

/// One step's outputs: action logits `[B, 4]`, values `[B]`, and the next recurrent state.
pub struct StepOut {
    /// Unnormalised action log-probabilities.
    pub logits: Tensor,
    /// Critic values.
    pub value: Tensor,
    /// The LSTM state after this step.
    pub state: nn::LSTMState,
}

/// The start token of the previous-action embedding (after the four actions).
pub const START_TOKEN: i64 = 4;

impl SemNavNet {
    /// Builds the network's variables under `p`.
    pub fn new(p: &nn::Path, config: SemNavConfig) -> Result<Self, SemNavError> {
        let visual = match config.visual {
            VisualEncoder::Small => small_cnn(p, &config)?,
            VisualEncoder::Resnet9 => resnet(&(p / "resnet"), Block::Basic, &[1, 1, 1, 1], &config),
            VisualEncoder::Resnet18 => {
                resnet(&(p / "resnet"), Block::Basic, &[2, 2, 2, 2], &config)
            }
            VisualEncoder::Resnet50Gn => {
                resnet(&(p / "resnet"), Block::Bottleneck, &[3, 4, 6, 3], &config)
            }
        };
        let action = nn::embedding(p / "prev_action", 5, config.action_dim, Default::default());
        let proj = |name: &str| {
            nn::linear(
                p / name,
                config.goal_dim,
                config.goal_proj,
                Default::default(),
            )
        };
        let goal_proj = (config.goal_proj > 0).then(|| proj("goal_proj"));
        let obs_proj = (config.goal_proj > 0 && config.obs_embedding).then(|| proj("obs_proj"));
        let lstm = nn::lstm(
            p / "lstm",
            config.lstm_input(),
            config.hidden,
            nn::RNNConfig {
                num_layers: config.layers,
                batch_first: true,
                ..Default::default()
            },
        );
        let lp = p / "lstm";
        let var = |name: String| {
            lp.get(&name).ok_or_else(|| SemNavError::Format {
                path: PathBuf::new(),
                what: format!("the LSTM has no variable {name}"),
            })
        };
        let mut cell = Vec::new();
        for l in 0..config.layers {
            cell.push([
                var(format!("weight_ih_l{l}"))?,
                var(format!("weight_hh_l{l}"))?,
                var(format!("bias_ih_l{l}"))?,
                var(format!("bias_hh_l{l}"))?,
            ]);
        }
        let actor = nn::linear(p / "actor", config.hidden, 4, Default::default());
        let critic = nn::linear(p / "critic", config.hidden, 1, Default::default());
        Ok(Self {
            config,
            visual,
            goal_proj,
            obs_proj,
            action,
            lstm,
            cell,
            actor,
            critic,
        })
    }

    /// Sets the actor's bias of one action (the trainer starts STOP low: with STOP as likely as
    /// any other action, a fresh policy ends most episodes within a few steps, learns that
    /// stopping at once costs least, and collapses onto it before it ever reaches a goal).
    pub fn set_action_bias(&mut self, action: Action, bias: f64) {
        if let Some(b) = &mut self.actor.bs {
            tch::no_grad(|| {
                let _ = b.get(i64::from(action.id())).fill_(bias);
            });
        }
    }

    /// A zero recurrent state for `batch` episodes.
    pub fn zero_state(&self, batch: i64) -> nn::LSTMState {
        self.lstm.zero_state(batch)
    }

    /// The LSTM's input for a batch: `rgb` `[B, 3, S, S]` in [0, 1], `goal` `[B, goal_dim]`,
    /// `prev_action` `[B]`, and (EmbCLIP option) the observation's embedding `[B, goal_dim]`.
    pub fn features(
        &self,
        rgb: &Tensor,
        goal: &Tensor,
        prev_action: &Tensor,
        obs_embedding: Option<&Tensor>,
    ) -> Tensor {
        let project = |l: &Option<nn::Linear>, t: &Tensor| match l {
            Some(l) => l.forward(t),
            None => t.shallow_clone(),
        };
        let mut parts = vec![self.visual.forward(rgb), project(&self.goal_proj, goal)];
        if self.config.obs_embedding {
            let c = &self.config;
            let o = match obs_embedding {
                Some(o) => o.shallow_clone(),
                None => Tensor::zeros(
                    [goal.size()[0], c.obs_width()],
                    (Kind::Float, goal.device()),
                ),
            };
            let emb = o.narrow(1, 0, c.goal_dim);
            let cosine = (&emb * goal).sum_dim_intlist(1, true, Kind::Float);
            parts.push(project(&self.obs_proj, &emb));
            parts.push(cosine);
            if c.patch_count() > 0 {
                parts.push(o.narrow(1, c.goal_dim, c.patch_count()));
            }
        }
        parts.push(self.action.forward(prev_action));
        Tensor::cat(&parts, 1)
    }

    /// One recurrent step on features `[B, lstm_input]`: the top layer's output and the state.
    /// Written out with the LSTM's own variables (PyTorch's gate order i, f, g, o): libtorch's
    /// fused LSTM lays its weights out anew on every call, which for one step costs more than
    /// the step.
    pub fn core(&self, x: &Tensor, state: &nn::LSTMState) -> (Tensor, nn::LSTMState) {
        let (h, c) = (&state.0.0, &state.0.1);
        let mut input = x.shallow_clone();
        let (mut hs, mut cs) = (Vec::new(), Vec::new());
        for (l, [w_ih, w_hh, b_ih, b_hh]) in self.cell.iter().enumerate() {
            let l = l as i64;
            let gates = input.linear(w_ih, Some(b_ih)) + h.get(l).linear(w_hh, Some(b_hh));
            let g = gates.chunk(4, 1);
            let c2 = g[1].sigmoid() * c.get(l) + g[0].sigmoid() * g[2].tanh();
            let h2 = g[3].sigmoid() * c2.tanh();
            input = h2.shallow_clone();
            hs.push(h2);
            cs.push(c2);
        }
        let state = nn::LSTMState((Tensor::stack(&hs, 0), Tensor::stack(&cs, 0)));
        (input, state)
    }

    /// The LSTM over a sequence `[B, T, lstm_input]` from `state`: the top layer's outputs
    /// `[B, T, hidden]` and the final state (libtorch's fused sequence op: far cheaper than `T`
    /// single steps, forward and backward).
    pub fn core_seq(&self, x: &Tensor, state: &nn::LSTMState) -> (Tensor, nn::LSTMState) {
        self.lstm.seq_init(x, state)
    }

    /// Action logits `[B, 4]` and values `[B]` from the LSTM output `[B, hidden]`.
    pub fn heads(&self, h: &Tensor) -> (Tensor, Tensor) {
        (self.actor.forward(h), self.critic.forward(h).squeeze_dim(1))
    }

    /// One step: `rgb` `[B, 3, S, S]` in [0, 1], `goal` `[B, goal_dim]`, `prev_action` `[B]`,
    /// the observation's embedding when the network takes it.
    pub fn step(
        &self,
        rgb: &Tensor,
        goal: &Tensor,
        prev_action: &Tensor,
        obs_embedding: Option<&Tensor>,
        state: &nn::LSTMState,
    ) -> StepOut {
        let x = self.features(rgb, goal, prev_action, obs_embedding);
        let (h, state) = self.core(&x, state);
        let (logits, value) = self.heads(&h);
        StepOut {
            logits,
            value,
            state,
        }
    }
}

const MAGIC: &[u8; 8] = b"ZSONCKPT";
const FORMAT: u32 = 1;

/// Writes `vs` (holding a [`SemNavNet`] of `config`) to one checkpoint file.
pub fn save_checkpoint(
    path: &Path,
    config: &SemNavConfig,
    vs: &nn::VarStore,
) -> Result<(), SemNavError> {
    let io = |source| SemNavError::Io {
        path: path.to_path_buf(),
        source,
    };
    let json = serde_json::to_vec(config).map_err(|e| SemNavError::Format {
        path: path.to_path_buf(),
        what: e.to_string(),
    })?;
    let mut named: Vec<(String, Tensor)> = vs.variables().into_iter().collect();
    named.sort_by(|a, b| a.0.cmp(&b.0));
    let mut weights = Vec::new();
    Tensor::save_multi_to_stream(&named, &mut weights)?;
    crate::framed::write_file(path, MAGIC, FORMAT, &json, &weights).map_err(io)
}

/// Reads a checkpoint: its configuration and a var store with the network's weights.
pub fn load_checkpoint(
    path: &Path,
    device: Device,
) -> Result<(SemNavConfig, nn::VarStore, SemNavNet), SemNavError> {
    let bad = |what: &str| SemNavError::Format {
        path: path.to_path_buf(),
        what: what.to_string(),
    };
    let mut bytes = Vec::new();
    std::fs::File::open(path)
        .and_then(|mut f| f.read_to_end(&mut bytes))
        .map_err(|source| SemNavError::Io {
            path: path.to_path_buf(),
            source,
        })?;
    let (json, weights) =
        crate::framed::split(&bytes, MAGIC, FORMAT).map_err(|e| bad(&e.to_string()))?;
    let config: SemNavConfig =
        serde_json::from_slice(json).map_err(|e| bad(&format!("configuration: {e}")))?;
    let mut vs = nn::VarStore::new(device);
    let net = SemNavNet::new(&vs.root(), config.clone())?;
    vs.load_from_stream(std::io::Cursor::new(weights))
        .map_err(|e| bad(&format!("weights: {e}")))?;
    Ok((config, vs, net))
}

/// A batch of observations as the network takes it: `[N, 3, S, S]` in [0, 1], resized to the
/// network's side `S` bilinearly (libtorch's `upsample_bilinear2d` without corner alignment,
/// which this replaces: built here in one pass, it costs a fraction of that op's chain of
/// conversions, permutes and resampling on every rollout step).
pub fn frames_tensor(frames: &[&Frame], side: i64, device: Device) -> Tensor {
    let (h, w) = (frames[0].height, frames[0].width);
    let s = side.max(1) as usize;
    let rows = bilinear_taps(h, s);
    let cols = bilinear_taps(w, s);
    let unit: Vec<f32> = (0..=255u8).map(|v| f32::from(v) / 255.0).collect();
    let mut out = vec![0f32; frames.len() * 3 * s * s];
    for (f, dst) in frames.iter().zip(out.chunks_exact_mut(3 * s * s)) {
        let px = |y: usize, x: usize, c: usize| unit[usize::from(f.rgb[(y * w + x) * 3 + c])];
        for (oy, &(y0, y1, wy0, wy1)) in rows.iter().enumerate() {
            for (ox, &(x0, x1, wx0, wx1)) in cols.iter().enumerate() {
                for c in 0..3 {
                    let top = px(y0, x0, c) * wx0 + px(y0, x1, c) * wx1;
                    let bottom = px(y1, x0, c) * wx0 + px(y1, x1, c) * wx1;
                    dst[(c * s + oy) * s + ox] = top * wy0 + bottom * wy1;
                }
            }
        }
    }
    Tensor::from_slice(&out)
        .view([frames.len() as i64, 3, side, side])
        .to_device(device)
}

/// For each of `out` output pixels along an axis of `len` input pixels: the two input pixels
/// it reads and their weights (half-pixel centres, clamped at the edges, as libtorch's
/// bilinear resampling without corner alignment; the identity when `out == len`).
fn bilinear_taps(len: usize, out: usize) -> Vec<(usize, usize, f32, f32)> {
    let scale = len as f32 / out as f32;
    (0..out)
        .map(|o| {
            let src = (scale * (o as f32 + 0.5) - 0.5).max(0.0);
            let i0 = (src as usize).min(len - 1);
            let i1 = if i0 + 1 < len { i0 + 1 } else { i0 };
            let l1 = (src - i0 as f32).clamp(0.0, 1.0);
            (i0, i1, 1.0 - l1, l1)
        })
        .collect()
}

/// One observation as the network takes it: `[1, 3, S, S]` in [0, 1].
pub fn observation_tensor(frame: &Frame, side: i64, device: Device) -> Tensor {
    frames_tensor(&[frame], side, device)
}

/// The SemanticNav agent: a network (from a checkpoint), its goal encoder, and the episode's
/// recurrent state. Actions are sampled, as in the paper; `argmax` on request.
pub struct SemNavPolicy {
    net: SemNavNet,
    _vs: nn::VarStore,
    encoder: Box<dyn GoalEncoder>,
    device: Device,
    argmax: bool,
    state: Option<nn::LSTMState>,
    prev: i64,
    goal: Option<Tensor>,
    /// The goal's embedding as numbers, for the patch similarities.
    goal_vec: Vec<f32>,
    rng: Rng,
}

impl SemNavPolicy {
    /// Loads `checkpoint` for `encoder`, refusing an encoder other than the one it was trained
    /// with, and a goal-dimension mismatch.
    pub fn load(
        checkpoint: &Path,
        encoder: Box<dyn GoalEncoder>,
        argmax: bool,
    ) -> Result<Self, SemNavError> {
        let device = Device::cuda_if_available();
        let (config, vs, net) = load_checkpoint(checkpoint, device)?;
        if let Some(e) = config.encoder_error(checkpoint, encoder.as_ref()) {
            return Err(e);
        }
        if config.goal_dim != encoder.dim() as i64 {
            return Err(SemNavError::GoalDim {
                path: checkpoint.to_path_buf(),
                want: config.goal_dim,
                trained: config.goal_encoder.clone(),
                encoder: encoder.name(),
                got: encoder.dim(),
            });
        }
        Ok(Self::from_parts(net, vs, encoder, device, argmax))
    }

    /// An agent around a network already built.
    pub fn from_parts(
        net: SemNavNet,
        vs: nn::VarStore,
        encoder: Box<dyn GoalEncoder>,
        device: Device,
        argmax: bool,
    ) -> Self {
        Self {
            net,
            _vs: vs,
            encoder,
            device,
            argmax,
            state: None,
            prev: START_TOKEN,
            goal: None,
            goal_vec: Vec::new(),
            rng: Rng::new(0),
        }
    }
}

/// The name episodes record for the SemanticNav agent, and for it acting greedily (`argmax`).
pub const NAME: &str = "semnav";
/// See [`NAME`].
pub const ARGMAX_NAME: &str = "semnav-argmax";

impl Policy for SemNavPolicy {
    fn name(&self) -> &str {
        if self.argmax { ARGMAX_NAME } else { NAME }
    }

    fn outputs(&self) -> Outputs {
        // RGB for the visual encoder; whatever the goal encoder reads for its features.
        Outputs::RGB.union(self.encoder.outputs())
    }

    fn reset(&mut self, goal: GoalSpec<'_>, body: &Body<'_>, seed: u64) -> Result<(), PolicyError> {
        self.state = Some(self.net.zero_state(1));
        self.prev = START_TOKEN;
        self.rng = Rng::new(seed);
        // The goal's embedding: its text's, or the goal image's (ImageNav).
        self.goal_vec = match goal {
            GoalSpec::Text(text) => self.encoder.embed_text(text)?,
            GoalSpec::Image(frame) => self.encoder.embed_view(View {
                frame,
                labels: body.labels,
            })?,
        };
        self.goal = Some(
            Tensor::from_slice(&self.goal_vec)
                .view([1, -1])
                .to_device(self.device),
        );
        Ok(())
    }

    fn act(
        &mut self,
        obs: &Observation,
        body: &Body<'_>,
        _sim: Option<&Env>,
    ) -> Result<Decision, PolicyError> {
        let (Some(goal), Some(state)) = (&self.goal, &self.state) else {
            return Err(PolicyError::Model("act before reset".into()));
        };
        let x = observation_tensor(&obs.frame, self.net.config.image_size, self.device);
        let prev = Tensor::from_slice(&[self.prev]).to_device(self.device);
        let obs_emb = if self.net.config.obs_embedding {
            let c = &self.net.config;
            let e = observation_features(
                self.encoder.as_ref(),
                View {
                    frame: &obs.frame,
                    labels: body.labels,
                },
                &self.goal_vec,
                c.patches as usize,
            )?;
            Some(Tensor::from_slice(&e).view([1, -1]).to_device(self.device))
        } else {
            None
        };
        let out = tch::no_grad(|| self.net.step(&x, goal, &prev, obs_emb.as_ref(), state));
        let probs_t = out.logits.softmax(-1, Kind::Float).to_device(Device::Cpu);
        let p: Vec<f32> = Vec::<f32>::try_from(probs_t.flatten(0, -1))
            .map_err(|e| PolicyError::Model(e.to_string()))?;
        let mut probs = [0.25f32; 4];
        for (d, s) in probs.iter_mut().zip(&p) {
            *d = *s;
        }
        let id = if self.argmax {
            (0..4)
                .max_by(|&a, &b| probs[a].total_cmp(&probs[b]))
                .unwrap_or(0)
        } else {
            // Sampled from the policy with the episode's own generator: deterministic.
            crate::policy::sample_index(probs, self.rng.f32())
        };
        let value = out
            .value
            .f_double_value(&[0])
            .map_err(|e| PolicyError::Model(e.to_string()))?;
        self.prev = id as i64;
        self.state = Some(out.state);
        Ok(Decision {
            action: Action::from_id(id as u8).unwrap_or(Action::Stop),
            probs: Some(probs),
            value: Some(value as f32),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::concept::{ConceptEncoder, ConceptParams};
    use std::sync::Arc;
    use zson_sim::category::Category;
    use zson_sim::config::AgentConfig;
    use zson_sim::episodes::objectnav_episodes;
    use zson_sim::generator::{SceneGenerator, Split};
    use zson_sim::geometry::SceneGeometry;

    fn build(goal_dim: i64) -> (nn::VarStore, SemNavNet) {
        tch::manual_seed(3);
        let vs = nn::VarStore::new(Device::Cpu);
        let net = SemNavNet::new(&vs.root(), SemNavConfig::small(goal_dim, "concept")).unwrap();
        (vs, net)
    }

    #[test]
    fn a_written_out_step_is_the_fused_lstm() {
        let (_vs, net) = build(16);
        let b = 5;
        let x = Tensor::randn([b, net.config.lstm_input()], (Kind::Float, Device::Cpu));
        let shape = [net.config.layers, b, net.config.hidden];
        let state = nn::LSTMState((
            Tensor::randn(shape, (Kind::Float, Device::Cpu)),
            Tensor::randn(shape, (Kind::Float, Device::Cpu)),
        ));
        let (h, s) = net.core(&x, &state);
        let (seq, s2) = net.core_seq(&x.unsqueeze(1), &state);
        let close = |a: &Tensor, b: &Tensor| (a - b).abs().max().double_value(&[]) < 1e-5;
        assert!(close(&h, &seq.squeeze_dim(1)));
        assert!(close(&s.0.0, &s2.0.0) && close(&s.0.1, &s2.0.1));
    }

    #[test]
    fn frames_tensor_is_libtorch_bilinear_resampling() {
        let mut rng = zson_sim::rng::Rng::new(4);
        for (w, h, side) in [
            (160usize, 120usize, 64i64),
            (128, 128, 128),
            (37, 29, 16),
            (8, 6, 20),
        ] {
            let frames: Vec<Frame> = (0..3)
                .map(|_| Frame {
                    width: w,
                    height: h,
                    rgb: (0..w * h * 3).map(|_| rng.below(256) as u8).collect(),
                    depth: Vec::new(),
                    semantic: Vec::new(),
                })
                .collect();
            let refs: Vec<&Frame> = frames.iter().collect();
            let got = frames_tensor(&refs, side, Device::Cpu);
            let bytes: Vec<u8> = frames.iter().flat_map(|f| f.rgb.iter().copied()).collect();
            let want = (Tensor::from_slice(&bytes)
                .view([3, h as i64, w as i64, 3])
                .permute([0, 3, 1, 2])
                .to_kind(Kind::Float)
                / 255.0)
                .upsample_bilinear2d([side, side], false, None, None);
            assert_eq!(got.size(), vec![3, 3, side, side]);
            let diff = (&got - &want).abs().max().double_value(&[]);
            assert!(diff < 1e-6, "{w}x{h} to {side}: max difference {diff}");
        }
    }

    #[test]
    fn a_step_gives_logits_values_and_a_new_state_and_gradients_flow() {
        let (vs, net) = build(16);
        let x = Tensor::rand([2, 3, 128, 128], (Kind::Float, Device::Cpu));
        let g = Tensor::rand([2, 16], (Kind::Float, Device::Cpu));
        let a = Tensor::from_slice(&[START_TOKEN, 1]);
        let out = net.step(&x, &g, &a, None, &net.zero_state(2));
        assert_eq!(out.logits.size(), vec![2, 4]);
        assert_eq!(out.value.size(), vec![2]);
        assert_eq!(out.state.h().size(), vec![2, 2, 512]);
        // Two steps: the recurrent weights act on the first step's (non-zero) state.
        let out2 = net.step(&x, &g, &a, None, &out.state);
        let loss = out2.logits.sum(Kind::Float) + out2.value.sum(Kind::Float);
        loss.backward();
        let missing: Vec<String> = vs
            .variables()
            .into_iter()
            .filter(|(_, t)| {
                !(t.grad().defined() && t.grad().abs().sum(Kind::Float).double_value(&[]) > 0.0)
            })
            .map(|(n, _)| n)
            .collect();
        assert!(missing.is_empty(), "no gradient for {missing:?}");
    }

    #[test]
    fn every_visual_encoder_builds_steps_and_trains() {
        for visual in [
            VisualEncoder::Resnet9,
            VisualEncoder::Resnet18,
            VisualEncoder::Resnet50Gn,
        ] {
            let vs = nn::VarStore::new(Device::Cpu);
            let config = SemNavConfig {
                visual,
                ..SemNavConfig::small(8, "concept")
            };
            let net = SemNavNet::new(&vs.root(), config).unwrap();
            let x = Tensor::rand([1, 3, 128, 128], (Kind::Float, Device::Cpu));
            let g = Tensor::rand([1, 8], (Kind::Float, Device::Cpu));
            let a = Tensor::from_slice(&[START_TOKEN]);
            let out = net.step(&x, &g, &a, None, &net.zero_state(1));
            assert_eq!(out.logits.size(), vec![1, 4], "{visual:?}");
            out.value.sum(Kind::Float).backward();
            let stem = vs
                .variables()
                .into_iter()
                .find(|(n, _)| n.ends_with("stem.weight"))
                .map(|(_, t)| t)
                .unwrap();
            assert!(
                stem.grad().abs().sum(Kind::Float).double_value(&[]) > 0.0,
                "{visual:?}: the stem learns"
            );
        }
    }

    #[test]
    fn checkpoints_round_trip_and_refuse_what_does_not_fit() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.zsonckpt");
        let (vs, net) = build(1024);
        save_checkpoint(&path, &net.config, &vs).unwrap();
        let first = std::fs::read(&path).unwrap();
        save_checkpoint(&path, &net.config, &vs).unwrap();
        assert_eq!(
            first,
            std::fs::read(&path).unwrap(),
            "the same weights, the same bytes"
        );
        let (config, _vs2, net2) = load_checkpoint(&path, Device::Cpu).unwrap();
        assert_eq!(config, net.config);
        let x = Tensor::rand([1, 3, 128, 128], (Kind::Float, Device::Cpu));
        let g = Tensor::rand([1, 1024], (Kind::Float, Device::Cpu));
        let a = Tensor::from_slice(&[START_TOKEN]);
        let (o1, o2) = tch::no_grad(|| {
            (
                net.step(&x, &g, &a, None, &net.zero_state(1)),
                net2.step(&x, &g, &a, None, &net2.zero_state(1)),
            )
        });
        assert!(o1.logits.allclose(&o2.logits, 1e-6, 1e-6, false));
        // A goal encoder of another dimension is refused, naming the file and both sizes.
        let (_vs3, small) = build(16);
        let p16 = dir.path().join("p16.zsonckpt");
        save_checkpoint(&p16, &small.config, &_vs3).unwrap();
        let enc = Box::new(ConceptEncoder::new(ConceptParams::default()));
        let e = SemNavPolicy::load(&p16, enc, false)
            .err()
            .unwrap()
            .to_string();
        assert!(
            e.contains("p16.zsonckpt") && e.contains("16") && e.contains("1024"),
            "{e}"
        );
        // Junk and truncation are refused too.
        std::fs::write(dir.path().join("junk"), b"hello").unwrap();
        let e = load_checkpoint(&dir.path().join("junk"), Device::Cpu)
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("junk") && e.contains("not a zson"), "{e}");
        std::fs::write(dir.path().join("cut"), &first[..first.len() / 2]).unwrap();
        assert!(load_checkpoint(&dir.path().join("cut"), Device::Cpu).is_err());
    }

    #[test]
    fn a_checkpoint_runs_only_with_the_encoder_weights_it_was_trained_with() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("f.zsonckpt");
        let trained = ConceptEncoder::new(ConceptParams::default());
        let other = ConceptEncoder::new(ConceptParams {
            seed: 7,
            ..ConceptParams::default()
        });
        assert_ne!(trained.fingerprint(), other.fingerprint());
        let (vs, net) = build(1024);
        let config = SemNavConfig {
            goal_encoder_fingerprint: trained.fingerprint(),
            ..net.config.clone()
        };
        save_checkpoint(&path, &config, &vs).unwrap();
        assert!(SemNavPolicy::load(&path, Box::new(trained.clone()), false).is_ok());
        // The same name, other weights: refused, naming both fingerprints.
        let e = SemNavPolicy::load(&path, Box::new(other.clone()), false)
            .err()
            .unwrap()
            .to_string();
        assert!(
            e.contains("f.zsonckpt")
                && e.contains(&trained.fingerprint())
                && e.contains(&other.fingerprint()),
            "{e}"
        );
        // Without a recorded fingerprint the name decides.
        assert!(net.config.goal_encoder_fingerprint.is_empty());
        assert!(net.config.trained_with(&other));
        let renamed = SemNavConfig {
            goal_encoder: "zclip".into(),
            ..net.config.clone()
        };
        assert!(!renamed.trained_with(&trained));
    }

    #[test]
    fn patch_similarities_reach_the_lstm_input() {
        tch::manual_seed(4);
        let vs = nn::VarStore::new(Device::Cpu);
        let c = SemNavConfig::cpu(16, "concept");
        assert_eq!(c.obs_width(), 16 + 9);
        let net = SemNavNet::new(&vs.root(), c.clone()).unwrap();
        let x = Tensor::rand([1, 3, 64, 64], (Kind::Float, Device::Cpu));
        let g = Tensor::rand([1, 16], (Kind::Float, Device::Cpu));
        let a = Tensor::from_slice(&[START_TOKEN]);
        let plain = Tensor::zeros([1, 25], (Kind::Float, Device::Cpu));
        let patched = plain.copy();
        let _ = patched.narrow(1, 16, 9).fill_(1.0);
        let f1 = net.features(&x, &g, &a, Some(&plain));
        let f2 = net.features(&x, &g, &a, Some(&patched));
        assert_eq!(f1.size(), vec![1, c.lstm_input()]);
        let diff: Vec<f32> = Vec::try_from((f2 - f1).abs().flatten(0, -1)).unwrap();
        let changed: Vec<usize> = (0..diff.len()).filter(|&i| diff[i] > 0.0).collect();
        // Exactly the nine patch inputs, which sit before the previous-action embedding.
        let end = (c.lstm_input() - c.action_dim) as usize;
        assert_eq!(changed, (end - 9..end).collect::<Vec<_>>());
    }

    #[test]
    fn the_policy_acts_with_probabilities_and_is_seeded() {
        for config in [
            SemNavConfig::small(1024, "concept"),
            SemNavConfig::cpu(1024, "concept"),
        ] {
            policy_acts_with_probabilities_and_is_seeded(config);
        }
    }

    fn policy_acts_with_probabilities_and_is_seeded(config: SemNavConfig) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.zsonckpt");
        tch::manual_seed(3);
        let vs = nn::VarStore::new(Device::Cpu);
        let net = SemNavNet::new(&vs.root(), config).unwrap();
        save_checkpoint(&path, &net.config, &vs).unwrap();
        let geo = Arc::new(
            SceneGeometry::new(SceneGenerator::new().split_scene(Split::Val, 0).unwrap()).unwrap(),
        );
        let mut env = Env::new(geo.clone(), AgentConfig::A, Some(Outputs::ALL));
        let ep = objectnav_episodes(&geo, env.nav(), &Category::HM3D, 1, 2, 1.0).remove(0);
        let run = |env: &mut Env| {
            let enc = Box::new(ConceptEncoder::new(ConceptParams::default()));
            let mut p = SemNavPolicy::load(&path, enc, false).unwrap();
            let text = ep.goal_text();
            p.reset(GoalSpec::Text(&text), &Body::of(env), 5).unwrap();
            let mut obs = env.reset(&ep).unwrap();
            let mut actions = Vec::new();
            for _ in 0..20 {
                let d = p.act(&obs, &Body::of(env), None).unwrap();
                let probs = d.probs.unwrap();
                assert!((probs.iter().sum::<f32>() - 1.0).abs() < 1e-4);
                assert!(d.value.is_some());
                actions.push(d.action);
                let r = env.step(d.action).unwrap();
                let done = r.done();
                obs = r.observation;
                if done {
                    break;
                }
            }
            actions
        };
        assert_eq!(run(&mut env), run(&mut env));
    }
}
