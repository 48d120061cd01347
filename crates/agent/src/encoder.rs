//! Goal encoders: one trait for everything that embeds a view and a text into one space, as CLIP
//! does for ZSON. Outputs are L2-normalised, so a dot product is a cosine similarity.

use zson_sim::config::CameraSpec;
use zson_sim::geom::Vec2;
use zson_sim::geometry::{SceneGeometry, SemanticLabels};
use zson_sim::render::{Frame, Outputs, Renderer};
use zson_sim::task::Goal;

/// What an encoder sees of a view: the rendered frame (RGB for CLIP; the semantic pixels for the
/// concept encoder) and what its semantic ids stand for.
#[derive(Clone, Copy)]
pub struct View<'a> {
    /// The frame.
    pub frame: &'a Frame,
    /// The labels of the frame's semantic ids.
    pub labels: SemanticLabels<'a>,
}

/// Errors of the goal encoders.
#[derive(Debug, thiserror::Error)]
pub enum EncoderError {
    /// The encoder needs an output the frame was rendered without.
    #[error("the {encoder} encoder needs {what} in the frame")]
    MissingOutput {
        /// The encoder.
        encoder: &'static str,
        /// What is missing.
        what: &'static str,
    },
    /// The model failed on an input.
    #[error("the goal encoder's model failed: {0}")]
    Model(String),
}

/// Embeds views and texts into one L2-normalised space.
pub trait GoalEncoder: Send + Sync {
    /// The name, as `--goal-encoder` takes it.
    fn name(&self) -> String;
    /// Dimension of the embeddings.
    fn dim(&self) -> usize;
    /// The renderer's outputs its views need: RGB for the encoders that see pixels, semantic ids
    /// for `concept` (which makes a run that uses it privileged).
    fn outputs(&self) -> Outputs;
    /// What identifies the weights or parameters behind the embeddings (`sha256:` and the hex
    /// digest of a checkpoint file, as `sha256sum` prints it). A SemanticNav checkpoint records
    /// its encoder's, and refuses an encoder with another.
    fn fingerprint(&self) -> String;
    /// Embeds a view (image goal or observation).
    fn embed_view(&self, view: View<'_>) -> Result<Vec<f32>, EncoderError>;
    /// Embeds a text (an object goal: "sofa", "kitchen sink", "a sink and a stove").
    fn embed_text(&self, text: &str) -> Result<Vec<f32>, EncoderError>;
    /// Embeds each of the `k`×`k` patches of a view, row by row from the top left. By default
    /// each patch is cut out ([`sub_frame`], `width / k` × `height / k` pixels) and embedded as
    /// a view; an encoder with a dense feature map pools it by region instead, in one pass.
    fn embed_patches(&self, view: View<'_>, k: usize) -> Result<Vec<Vec<f32>>, EncoderError> {
        let frame = view.frame;
        let (pw, ph) = (frame.width / k.max(1), frame.height / k.max(1));
        let mut out = Vec::with_capacity(k * k);
        for py in 0..k {
            for px in 0..k {
                let patch = sub_frame(frame, px * pw, py * ph, pw, ph);
                out.push(self.embed_view(View {
                    frame: &patch,
                    labels: view.labels,
                })?);
            }
        }
        Ok(out)
    }
    /// [`embed_view`](Self::embed_view) and [`embed_patches`](Self::embed_patches) of one view
    /// (one pass for an encoder that pools a feature map).
    fn embed_view_and_patches(
        &self,
        view: View<'_>,
        k: usize,
    ) -> Result<(Vec<f32>, Vec<Vec<f32>>), EncoderError> {
        Ok((self.embed_view(view)?, self.embed_patches(view, k)?))
    }
}

/// `sha256:` and the hex SHA-256 of `bytes`: a checkpoint's [`GoalEncoder::fingerprint`].
pub fn fingerprint_of(bytes: &[u8]) -> String {
    use sha2::Digest;
    let digest = sha2::Sha256::digest(bytes);
    let hex: String = digest.iter().map(|b| format!("{b:02x}")).collect();
    format!("sha256:{hex}")
}

/// An error unless `frame` has its RGB pixels (the encoders that see RGB alone need them).
pub fn require_rgb(frame: &Frame, encoder: &'static str) -> Result<(), EncoderError> {
    if frame.rgb.is_empty() || frame.rgb.len() != frame.width * frame.height * 3 {
        return Err(EncoderError::MissingOutput {
            encoder,
            what: "RGB pixels",
        });
    }
    Ok(())
}

/// The view an image goal is given by: from the goal pose, with every output (RGB for CLIP and
/// the recordings, semantic pixels for `concept`).
pub fn goal_view(geo: &SceneGeometry, cam: &CameraSpec, position: [f32; 2], heading: f32) -> Frame {
    let mut view = Frame::default();
    Renderer::new().render(
        geo,
        cam,
        Vec2::from(position),
        heading,
        Outputs::ALL,
        &mut view,
    );
    view
}

/// A goal's embedding: its text's for an object goal, its goal view's for an image goal.
pub fn embed_goal(
    encoder: &dyn GoalEncoder,
    goal: &Goal,
    geo: &SceneGeometry,
    cam: &CameraSpec,
) -> Result<Vec<f32>, EncoderError> {
    match goal {
        Goal::Object(g) => encoder.embed_text(&g.text),
        Goal::Image { position, heading } => encoder.embed_view(View {
            frame: &goal_view(geo, cam, *position, *heading),
            labels: SemanticLabels::of(geo),
        }),
    }
}

/// The goal encoder's cosine similarity to `goal` of each of the `k`×`k` patches of a view, row
/// by row from the top left (CoW's goal localisation, and the SemanticNav policy's clue to where
/// in the view the goal is). Patches are `width / k` × `height / k` pixels.
pub fn patch_similarities(
    encoder: &dyn GoalEncoder,
    view: View<'_>,
    goal: &[f32],
    k: usize,
) -> Result<Vec<f32>, EncoderError> {
    Ok(encoder
        .embed_patches(view, k)?
        .iter()
        .map(|v| similarity(v, goal))
        .collect())
}

/// How much the SemanticNav policy's patch similarities are scaled after centring.
pub const PATCH_SCALE: f32 = 10.0;

/// What the SemanticNav policy takes from the goal encoder about an observation (EmbCLIP's
/// input): the view's embedding, then (with `patches` > 0) the `patches`² patch similarities to
/// the goal, centred on their mean and scaled by [`PATCH_SCALE`]. Centring keeps only *where* the
/// view resembles the goal most, which survives the change from image goals (training) to text
/// goals (zero-shot evaluation), whose cosines sit far lower (the modality gap).
pub fn observation_features(
    encoder: &dyn GoalEncoder,
    view: View<'_>,
    goal: &[f32],
    patches: usize,
) -> Result<Vec<f32>, EncoderError> {
    if patches == 0 {
        return encoder.embed_view(view);
    }
    let (mut out, embedded) = encoder.embed_view_and_patches(view, patches)?;
    let sims: Vec<f32> = embedded.iter().map(|v| similarity(v, goal)).collect();
    let mean = sims.iter().sum::<f32>() / sims.len() as f32;
    out.extend(sims.iter().map(|s| (s - mean) * PATCH_SCALE));
    Ok(out)
}

/// The `w`×`h` patch of `frame` at (`x0`, `y0`), with whichever outputs the frame has.
pub fn sub_frame(frame: &Frame, x0: usize, y0: usize, w: usize, h: usize) -> Frame {
    let fw = frame.width;
    let mut out = Frame {
        width: w,
        height: h,
        ..Default::default()
    };
    for y in y0..y0 + h {
        let (a, b) = (y * fw + x0, y * fw + x0 + w);
        if frame.semantic.len() == frame.width * frame.height {
            out.semantic.extend_from_slice(&frame.semantic[a..b]);
        }
        if frame.depth.len() == frame.width * frame.height {
            out.depth.extend_from_slice(&frame.depth[a..b]);
        }
        if frame.rgb.len() == frame.width * frame.height * 3 {
            out.rgb.extend_from_slice(&frame.rgb[a * 3..b * 3]);
        }
    }
    out
}

/// Cosine similarity of two L2-normalised embeddings.
pub fn similarity(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Scales `v` to unit length (a zero vector stays zero).
pub fn normalize(v: &mut [f32]) {
    let n = v.iter().map(|x| x * x).sum::<f32>().sqrt();
    if n > 0.0 {
        for x in v {
            *x /= n;
        }
    }
}
