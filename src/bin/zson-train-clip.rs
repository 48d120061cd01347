//! zson-train-clip: train zclip, a CLIP learned from RGB renders of zson's train houses.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::Parser;
use indicatif::{ProgressBar, ProgressStyle};
use zson::train_clip::{TrainClip, TrainClipOptions};

/// Train zclip: contrastive image–text training (CLIP's recipe) on RGB views of the train houses
/// against captions of what each view shows, evaluated on the val houses as `zson-analyze clip`
/// reports an encoder (retrieval top-1 / top-5 both ways, the modality gap).
///
/// The run's folder gets zclip.ckpt (for `--goal-encoder zclip:PATH`), curves.csv and what
/// --resume needs.
#[derive(Debug, Parser)]
#[command(name = "zson-train-clip", version, about, long_about = None)]
struct Args {
    /// The run's folder.
    #[arg(long, value_name = "DIR", default_value = "recordings/zclip")]
    out: PathBuf,

    /// Optimiser steps in all (a resumed run counts its earlier steps).
    #[arg(long, default_value_t = 4000)]
    steps: u64,

    /// Views a step.
    #[arg(long, default_value_t = 128)]
    batch: usize,

    /// Adam's peak learning rate: a linear warm-up over the first 100 steps, then a cosine
    /// decay to 0 at --steps (CLIP's schedule).
    #[arg(long, default_value_t = 5e-4)]
    lr: f64,

    /// Train-split houses to draw views from (of 800).
    #[arg(long, default_value_t = 800)]
    houses: usize,

    /// Val houses to evaluate on (of 20).
    #[arg(long, default_value_t = 20)]
    eval_houses: usize,

    /// Steps between evaluations and checkpoints.
    #[arg(long, default_value_t = 250)]
    eval_every: u64,

    /// Seed of houses, views, captions and initial weights.
    #[arg(long, default_value_t = 0)]
    seed: u64,

    /// Continue the run in --out from its last checkpoint (same options; --steps may grow).
    #[arg(long)]
    resume: bool,
}

fn main() -> ExitCode {
    let args = Args::parse();
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("zson-train-clip: error: {}", zson::report::error_text(&e));
            ExitCode::FAILURE
        }
    }
}

fn run(a: &Args) -> Result<()> {
    let options = TrainClipOptions {
        steps: a.steps,
        batch: a.batch,
        lr: a.lr,
        houses: a.houses,
        eval_houses: a.eval_houses,
        eval_every: a.eval_every.max(1),
        seed: a.seed,
        resume: a.resume,
        ..TrainClipOptions::new(a.out.clone())
    };
    eprintln!("zson-train-clip: {}", zson_agent::device::describe());
    let mut t = TrainClip::start(options)?;
    let bar = ProgressBar::new(t.options.steps);
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {bar:30} {pos}/{len} steps  {msg}  (eta {eta})",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.set_position(t.step);
    let start = std::time::Instant::now();
    let mut last_eval = String::from("not yet evaluated");
    while !t.done() {
        let (loss, evaluation) = t.step()?;
        if let Some(e) = evaluation {
            let a = &e.alignment;
            last_eval = format!(
                "val: text→image top-1 {:.1}% top-5 {:.1}%, image→text top-1 {:.1}% top-5 {:.1}%",
                100.0 * a.text_to_image_top1,
                100.0 * a.text_to_image_top5,
                100.0 * a.image_to_text_top1,
                100.0 * a.image_to_text_top5
            );
            // Without a terminal (nohup, CI logs) the bar is hidden: a line an evaluation.
            if bar.is_hidden() {
                eprintln!(
                    "zson-train-clip: step {} after {:.1} min: loss {loss:.3}; {last_eval}",
                    t.step,
                    start.elapsed().as_secs_f64() / 60.0
                );
            }
        }
        bar.set_position(t.step);
        bar.set_message(format!(
            "loss {loss:.3}  temperature {:.3}  {last_eval}",
            t.temperature()
        ));
    }
    bar.finish();
    println!(
        "\ntrained {} steps in {:.1} min; checkpoint {} (--goal-encoder zclip:{}), curves {}; {last_eval}",
        t.step,
        start.elapsed().as_secs_f64() / 60.0,
        t.options.checkpoint().display(),
        t.options.checkpoint().display(),
        t.options.csv().display()
    );
    Ok(())
}
