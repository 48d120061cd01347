//! Training zclip (`zson-train-clip`): batches of views of the train houses, each with one caption
//! drawn from what it shows, through CLIP's contrastive loss; periodic evaluation on the val
//! houses with the same alignment `zson-analyze clip` reports; checkpoints a run resumes from.
//!
//! Views come from a pool of houses: [`POOL`] houses are loaded at once and one is replaced
//! after every step, walking a seeded shuffle of the train split, so each batch mixes many
//! houses without rebuilding a house a view.

use std::io::Write;
use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{Context, Result, bail};
use tch::{Device, Tensor, nn};
use zson_agent::adam::{Adam, AdamConfig};
use zson_agent::framed;
use zson_agent::zclip::captions;
use zson_agent::zclip::encoder::{self, ZclipEncoder, ZclipHeader};
use zson_agent::zclip::model::{Zclip, ZclipConfig, contrastive_loss};
use zson_agent::zclip::views::{HouseViews, LabelledView};
use zson_analysis::clip::{Alignment, alignment};
use zson_sim::category::Category;
use zson_sim::config::AgentConfig;
use zson_sim::generator::{SceneGenerator, Split};
use zson_sim::geometry::SceneGeometry;
use zson_sim::rng::{Rng, seed_for};

/// Houses loaded at once.
pub const POOL: usize = 16;

/// Steps of linear learning-rate warm-up (CLIP warms up, then decays by a cosine).
pub const WARMUP: u64 = 100;

/// The learning rate of step `step` (0-based) of a `steps`-step run peaking at `peak`: a linear
/// warm-up over [`WARMUP`] steps, then a cosine from `peak` down to 0 at `steps` (CLIP's schedule).
/// A resumed run with more `--steps` continues on the longer run's curve.
pub fn learning_rate(peak: f64, step: u64, steps: u64) -> f64 {
    if step < WARMUP {
        return peak * (step + 1) as f64 / WARMUP as f64;
    }
    let span = steps.saturating_sub(WARMUP).max(1) as f64;
    let t = ((step - WARMUP) as f64 / span).min(1.0);
    peak * 0.5 * (1.0 + (std::f64::consts::PI * t).cos())
}

/// The columns of `curves.csv`.
pub const CURVE_COLUMNS: [&str; 8] = [
    "step",
    "loss",
    "temperature",
    "text_to_image_top1",
    "text_to_image_top5",
    "image_to_text_top1",
    "image_to_text_top5",
    "modality_gap",
];

/// A zclip training run's options.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TrainClipOptions {
    /// The run's folder.
    pub out: PathBuf,
    /// Optimiser steps in all.
    pub steps: u64,
    /// Views a step.
    pub batch: usize,
    /// Adam's peak learning rate (after the warm-up; cosine decay to 0 at `steps`).
    pub lr: f64,
    /// Train-split houses drawn from.
    pub houses: usize,
    /// Val houses evaluated on.
    pub eval_houses: usize,
    /// Steps between evaluations and checkpoints.
    pub eval_every: u64,
    /// The seed of houses, views, captions and initial weights.
    pub seed: u64,
    /// The model's sizes.
    pub config: ZclipConfig,
    /// Continue the run in `out`.
    #[serde(skip)]
    pub resume: bool,
}

impl TrainClipOptions {
    /// The defaults for a run in `out`.
    pub fn new(out: PathBuf) -> Self {
        Self {
            out,
            steps: 4000,
            batch: 128,
            lr: 5e-4,
            houses: Split::Train.len(),
            eval_houses: Split::Val.len(),
            eval_every: 250,
            seed: 0,
            config: ZclipConfig::default(),
            resume: false,
        }
    }

    /// The checkpoint `--goal-encoder zclip:PATH` takes.
    pub fn checkpoint(&self) -> PathBuf {
        self.out.join("zclip.ckpt")
    }

    /// What `--resume` needs besides the checkpoint: the optimiser's moments and the step.
    pub fn trainer(&self) -> PathBuf {
        self.out.join("trainer.state")
    }

    /// The training and evaluation curves.
    pub fn csv(&self) -> PathBuf {
        self.out.join("curves.csv")
    }
}

/// One evaluation on the val houses.
#[derive(Debug, Clone, PartialEq)]
pub struct Evaluation {
    /// At this step.
    pub step: u64,
    /// What `zson-analyze clip` reports.
    pub alignment: Alignment,
}

/// A training run in progress.
pub struct TrainClip {
    /// Its options.
    pub options: TrainClipOptions,
    /// Steps taken.
    pub step: u64,
    /// The last step's loss.
    pub loss: f64,
    vs: nn::VarStore,
    model: Zclip,
    adam: Adam,
    order: Vec<usize>,
    pool: Vec<HouseViews>,
    csv: std::io::BufWriter<std::fs::File>,
}

const TRAINER_MAGIC: &[u8; 8] = b"ZSONZCTR";
const TRAINER_FORMAT: u32 = 1;

#[derive(serde::Serialize, serde::Deserialize)]
struct TrainerState {
    options: TrainClipOptions,
    step: u64,
}

fn house(index: usize) -> Result<HouseViews> {
    let scene = SceneGenerator::new()
        .split_scene(Split::Train, index)
        .with_context(|| format!("generating train house {index}"))?;
    Ok(HouseViews::new(
        Arc::new(SceneGeometry::new(scene)?),
        AgentConfig::A,
    ))
}

/// The options other than `steps` (and `resume`) in which `now` differs from `then`, as
/// "name: then → now".
fn changed_options(then: &TrainClipOptions, now: &TrainClipOptions) -> Result<Vec<String>> {
    let (a, b) = (serde_json::to_value(then)?, serde_json::to_value(now)?);
    let (Some(a), Some(b)) = (a.as_object(), b.as_object()) else {
        bail!("options do not serialise as an object");
    };
    Ok(a.iter()
        .filter(|(k, v)| k.as_str() != "steps" && b.get(k.as_str()) != Some(v))
        .map(|(k, v)| {
            let now = b.get(k.as_str()).map_or("none".into(), |x| x.to_string());
            format!("--{}: {v} → {now}", k.replace('_', "-"))
        })
        .collect())
}

/// The houses of the pool after `step` steps: the first [`POOL`] of `order`, each slot then
/// refilled by the step that replaced it (step `s` puts house `order[POOL + s − 1]` in slot
/// `s mod POOL`), so a resumed run draws from the pool an uninterrupted one would.
fn pool_at(order: &[usize], step: u64) -> Vec<usize> {
    let n = POOL.min(order.len());
    let mut pool: Vec<usize> = order[..n].to_vec();
    // The last n steps refill every slot once; earlier ones were overwritten.
    let step = step as usize;
    for s in step.saturating_sub(n - 1).max(1)..=step {
        let (slot, house) = replacement(order, s);
        pool[slot] = house;
    }
    pool
}

/// The pool slot step `s` (from 1) refills, and the house it puts there.
fn replacement(order: &[usize], s: usize) -> (usize, usize) {
    let n = POOL.min(order.len());
    (s % n, order[(n + s - 1) % order.len()])
}

/// The weight of a caption as a positive of a view that shows its subject without being of it
/// (a cushion on the sofa a view faces). Captions of the view's own subject weigh 1: the softmax
/// learns to rank a view's subject above the rest it shows, and both above what it does not show.
pub const PRESENT_WEIGHT: f32 = 0.25;

/// The contrastive loss's targets `[n, n]` of a batch: view `i`, caption `j` weigh 1 when the
/// caption names the view's subject ([`captions::subject`]), [`PRESENT_WEIGHT`] when it is
/// otherwise true of the view, else 0. A caption is always true of its own view.
pub fn positives(batch: &[(LabelledView, captions::Caption)]) -> Tensor {
    let n = batch.len();
    let mut w = vec![0f32; n * n];
    for (i, (v, _)) in batch.iter().enumerate() {
        let subject = captions::subject(&v.shown, v.target);
        for (j, (_, c)) in batch.iter().enumerate() {
            w[i * n + j] = if subject == Some(c.subject) {
                1.0
            } else if i == j || captions::true_of(&v.shown, c.subject) {
                PRESENT_WEIGHT
            } else {
                0.0
            };
        }
    }
    Tensor::from_slice(&w).view([n as i64, n as i64])
}

impl TrainClip {
    /// Starts a run in `options.out`, or resumes the one there when `options.resume`.
    pub fn start(options: TrainClipOptions) -> Result<Self> {
        if options.houses == 0 || options.houses > Split::Train.len() {
            bail!(
                "--houses {}: expected 1 to {}",
                options.houses,
                Split::Train.len()
            );
        }
        if options.batch < 2 {
            bail!("--batch {}: expected at least 2", options.batch);
        }
        std::fs::create_dir_all(&options.out).with_context(|| {
            format!("--out {}: cannot create the folder", options.out.display())
        })?;
        tch::manual_seed(seed_for(options.seed, "zclip/init") as i64);
        let mut vs = nn::VarStore::new(Device::Cpu);
        let model = Zclip::new(&vs.root(), options.config);
        let mut adam = Adam::new(
            &vs,
            AdamConfig {
                lr: options.lr,
                beta1: 0.9,
                beta2: 0.98,
                eps: 1e-6,
                weight_decay: 0.0,
            },
        );
        let mut step = 0;
        if options.resume {
            let path = options.trainer();
            let bytes =
                std::fs::read(&path).with_context(|| format!("--resume: {}", path.display()))?;
            let (json, body) = framed::split(&bytes, TRAINER_MAGIC, TRAINER_FORMAT)
                .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
            let state: TrainerState = serde_json::from_slice(json)
                .with_context(|| format!("{}: its header", path.display()))?;
            let differ = changed_options(&state.options, &options)?;
            if !differ.is_empty() {
                bail!(
                    "--resume: {} was trained with other options ({}); only --steps may change",
                    path.display(),
                    differ.join(", ")
                );
            }
            let (_, saved, _) = encoder::load(&options.checkpoint(), Device::Cpu)?;
            vs.copy(&saved)
                .with_context(|| format!("{}: its weights", options.checkpoint().display()))?;
            let moments = Tensor::load_multi_from_stream(std::io::Cursor::new(body))
                .with_context(|| format!("{}: the optimiser's moments", path.display()))?;
            adam.load_state(&moments, state.step as i64)
                .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
            step = state.step;
        }
        let mut order: Vec<usize> = (0..options.houses).collect();
        Rng::new(seed_for(options.seed, "zclip/houses")).shuffle(&mut order);
        let pool = pool_at(&order, step)
            .into_iter()
            .map(house)
            .collect::<Result<_>>()?;
        let csv_path = options.csv();
        let csv = std::fs::OpenOptions::new()
            .create(true)
            .append(options.resume)
            .write(true)
            .truncate(!options.resume)
            .open(&csv_path)
            .with_context(|| format!("writing {}", csv_path.display()))?;
        let mut csv = std::io::BufWriter::new(csv);
        if !options.resume {
            writeln!(csv, "{}", CURVE_COLUMNS.join(","))?;
        }
        Ok(Self {
            options,
            step,
            loss: f64::NAN,
            vs,
            model,
            adam,
            order,
            pool,
            csv,
        })
    }

    /// Whether the run has taken all its steps.
    pub fn done(&self) -> bool {
        self.step >= self.options.steps
    }

    /// The current temperature (1 / the logit scale).
    pub fn temperature(&self) -> f64 {
        1.0 / self.model.logit_scale().double_value(&[])
    }

    /// A batch of views, each with its caption; the views of step `step` are the same in every
    /// run with the same seed and pool.
    fn batch(&mut self) -> Vec<(LabelledView, captions::Caption)> {
        let mut rng = Rng::new(seed_for(
            self.options.seed,
            &format!("zclip/step/{}", self.step),
        ));
        let mut out = Vec::with_capacity(self.options.batch);
        let mut misses = 0;
        while out.len() < self.options.batch && misses < 10 * self.options.batch {
            let h = rng.below(self.pool.len());
            match self.pool[h].draw(&mut rng) {
                Some(v) => match captions::draw(&v.shown, v.target, &mut rng) {
                    Some(c) => out.push((v, c)),
                    None => misses += 1,
                },
                None => misses += 1,
            }
        }
        out
    }

    /// One optimiser step; returns its loss, and the evaluation when the step ends with one.
    pub fn step(&mut self) -> Result<(f64, Option<Evaluation>)> {
        let batch = self.batch();
        if batch.len() < 2 {
            bail!("no views with anything to name in the house pool");
        }
        let frames: Vec<&zson_sim::render::Frame> = batch.iter().map(|(v, _)| &v.frame).collect();
        let texts: Vec<&str> = batch.iter().map(|(_, c)| c.text.as_str()).collect();
        let positive = positives(&batch);
        let images = self.model.encode_images(&self.model.images(&frames));
        let text = self.model.encode_texts(&texts);
        let loss = contrastive_loss(&images, &text, &positive, &self.model.logit_scale());
        self.adam.zero_grad();
        loss.backward();
        self.adam.config.lr = learning_rate(self.options.lr, self.step, self.options.steps);
        self.adam.step();
        self.loss = loss.double_value(&[]);
        self.step += 1;
        // Replace one house of the pool, as `pool_at` says.
        let (slot, next) = replacement(&self.order, self.step as usize);
        self.pool[slot] = house(next)?;
        let evaluation = if self.step.is_multiple_of(self.options.eval_every) || self.done() {
            Some(self.checkpoint_and_evaluate()?)
        } else {
            None
        };
        self.log(evaluation.as_ref())?;
        Ok((self.loss, evaluation))
    }

    fn log(&mut self, e: Option<&Evaluation>) -> Result<()> {
        let cell = |v: Option<f32>| v.map_or(String::new(), |v| format!("{v:.4}"));
        let a = e.map(|e| &e.alignment);
        writeln!(
            self.csv,
            "{},{:.5},{:.5},{},{},{},{},{}",
            self.step,
            self.loss,
            self.temperature(),
            cell(a.map(|a| a.text_to_image_top1)),
            cell(a.map(|a| a.text_to_image_top5)),
            cell(a.map(|a| a.image_to_text_top1)),
            cell(a.map(|a| a.image_to_text_top5)),
            cell(a.map(|a| a.modality_gap)),
        )?;
        // A line a step: a run's curves can be read while it goes, and a killed run keeps them.
        self.csv.flush()?;
        Ok(())
    }

    /// Writes the checkpoint and the optimiser's state, then evaluates the checkpoint as a goal
    /// encoder on the val houses.
    pub fn checkpoint_and_evaluate(&mut self) -> Result<Evaluation> {
        let header = ZclipHeader {
            config: self.options.config,
            steps: self.step,
            // The command that gives these weights: a run stopped here (its evaluations and
            // checkpoints change nothing of the training).
            trained_by: format!(
                "zson-train-clip --steps {} --batch {} --lr {} --houses {} --seed {}",
                self.step,
                self.options.batch,
                self.options.lr,
                self.options.houses,
                self.options.seed
            ),
        };
        encoder::save(&self.options.checkpoint(), &header, &self.vs)?;
        let state = TrainerState {
            options: self.options.clone(),
            step: self.step,
        };
        let mut moments = Vec::new();
        Tensor::save_multi_to_stream(&self.adam.state(), &mut moments)?;
        let path = self.options.trainer();
        let json = serde_json::to_vec(&state)?;
        framed::write_file(&path, TRAINER_MAGIC, TRAINER_FORMAT, &json, &moments)
            .with_context(|| format!("writing {}", path.display()))?;
        let enc = ZclipEncoder::load(&self.options.checkpoint())?;
        let (texts, images) = crate::diagnostics::alignment_set(
            &enc,
            &AgentConfig::A,
            Split::Val,
            self.options.eval_houses,
            &Category::ALL,
        )?;
        Ok(Evaluation {
            step: self.step,
            alignment: alignment(&texts, &images)?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_learning_rate_warms_up_then_decays_by_a_cosine_to_zero() {
        let lr = |s| learning_rate(1e-3, s, 1100);
        assert!((lr(0) - 1e-5).abs() < 1e-12);
        assert!((lr(99) - 1e-3).abs() < 1e-12);
        assert!((lr(100) - 1e-3).abs() < 1e-12);
        assert!((lr(600) - 0.5e-3).abs() < 1e-9, "{}", lr(600));
        assert!(lr(1099) < 1e-8 && lr(1099) >= 0.0);
        assert!((1..1100).all(|s| s <= 100 || lr(s) <= lr(s - 1)));
    }

    /// A view facing a cushion on a sofa, one of the sofa from anywhere, one of a kitchen: each
    /// caption weighs 1 for the views of its subject, 0.25 where it is only true, 0 elsewhere.
    #[test]
    fn targets_weigh_a_views_subject_over_what_else_it_shows() {
        use zson_agent::shown::Shown;
        use zson_agent::vocab::Meaning;
        use zson_sim::room::RoomType;
        let view = |objects: Vec<(Category, f32)>, target| LabelledView {
            scene_id: "s".into(),
            position: [0.0, 0.0],
            heading: 0.0,
            target,
            frame: Default::default(),
            shown: Shown {
                objects,
                rooms: vec![(RoomType::Kitchen, 0.5)],
            },
        };
        let caption = |subject| captions::Caption {
            text: "a caption.".into(),
            subject,
        };
        let (sofa, cushion) = (Category::Sofa, Category::Cushion);
        let batch = vec![
            (
                view(vec![(cushion, 0.1), (sofa, 0.4)], Some(cushion)),
                caption(Meaning::Object(sofa)),
            ),
            (
                view(vec![(sofa, 0.3)], None),
                caption(Meaning::Object(sofa)),
            ),
            (
                view(vec![], None),
                caption(Meaning::Room(RoomType::Kitchen)),
            ),
            (
                view(vec![(cushion, 0.1), (sofa, 0.4)], Some(cushion)),
                caption(Meaning::Object(cushion)),
            ),
        ];
        let w: Vec<f32> = positives(&batch).flatten(0, 1).try_into().unwrap();
        let p = PRESENT_WEIGHT;
        #[rustfmt::skip]
        let want = [
            p, p, p, 1.0,
            1.0, 1.0, p, 0.0,
            0.0, 0.0, 1.0, 0.0,
            p, p, p, 1.0,
        ];
        assert_eq!(w, want);
    }

    /// `pool_at` is the pool the step-by-step replacement leaves, at every step.
    #[test]
    fn the_pool_after_any_step_is_the_one_stepping_leaves() {
        for len in [3usize, 16, 40] {
            let order: Vec<usize> = (100..100 + len).collect();
            let n = POOL.min(len);
            let mut pool: Vec<usize> = order[..n].to_vec();
            for step in 1..=60u64 {
                // Step s puts order[n + s - 1] in slot s mod n.
                pool[step as usize % n] = order[(n + step as usize - 1) % len];
                assert_eq!(pool_at(&order, step), pool, "len {len} step {step}");
            }
            assert_eq!(pool_at(&order, 0), order[..n].to_vec());
        }
    }
}
