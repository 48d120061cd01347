//! zson-gen: generate episode datasets (Habitat's json.gz layout) and inspect generated houses.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use zson_sim::category::Category;
use zson_sim::config::AgentConfig;
use zson_sim::dataset::{Dataset, TaskKind, scene_path};
use zson_sim::episodes::{
    imagenav_episodes, objectnav_episodes, open_world_episodes, unqualified_twin,
};
use zson_sim::generator::{SceneGenerator, Split};
use zson_sim::geometry::SceneGeometry;
use zson_sim::map::{MapStyle, TopDownMap};
use zson_sim::nav::NavGrid;
use zson_sim::render::{Frame, Outputs, Renderer};

/// Generate zson episode datasets and inspect the procedural houses.
#[derive(Debug, Parser)]
#[command(name = "zson-gen", version, about)]
struct Args {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// ObjectNav episodes: text goals (category names), starts 1–30 m from the nearest view point.
    Objectnav {
        #[command(flatten)]
        common: Common,
        /// Goal categories: hm3d (6), mp3d (21) or all (25).
        #[arg(long, default_value = "hm3d")]
        categories: String,
        /// Also add open-world goals (room-qualified "kitchen sink", compound "a sink and a stove",
        /// "a sink and a toilet"), this many per house, each followed by its control: the same
        /// start with the bare category ("sink"), where that is at least 1 m away.
        #[arg(long, default_value_t = 0, value_name = "N")]
        open_world: usize,
    },
    /// ImageNav episodes: a goal pose, with difficulty by geodesic start–goal distance.
    Imagenav {
        #[command(flatten)]
        common: Common,
        /// easy (1.5–3 m), medium (3–5 m), hard (5–10 m) or all (1.5–10 m).
        #[arg(long, default_value = "all")]
        difficulty: String,
    },
    /// One house: its scene JSON, top-down map PNG and an ego RGB view.
    Scene {
        /// Split: train, val or test.
        #[arg(long, default_value = "val")]
        split: String,
        /// House index within the split.
        #[arg(long, default_value_t = 0)]
        index: usize,
        /// Write the scene JSON here.
        #[arg(long, value_name = "FILE.json")]
        json: Option<PathBuf>,
        /// Write the top-down map here.
        #[arg(long, value_name = "FILE.png")]
        png: Option<PathBuf>,
        /// Write an ego RGB view (configuration B, from the largest room's centre) here.
        #[arg(long, value_name = "FILE.png")]
        rgb: Option<PathBuf>,
    },
}

#[derive(Debug, clap::Args)]
struct Common {
    /// Split: train (800 houses), val (20) or test (20).
    #[arg(long, default_value = "val")]
    split: String,
    /// Episodes per house.
    #[arg(long, default_value_t = 10)]
    per_scene: usize,
    /// Seed of the episode sampling.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Agent configuration the starts must be navigable for: A or B.
    #[arg(long)]
    config: Option<String>,
    /// Output file (.json.gz).
    #[arg(long, value_name = "FILE.json.gz")]
    out: PathBuf,
    /// Also write each house's scene JSON under DIR, at the dataset's scene_id
    /// (`DIR/synth/<split>/<index>.scene.json`), as Habitat's scenes_dir holds scenes; zson-eval
    /// --scenes-dir reads them back.
    #[arg(long, value_name = "DIR")]
    scenes_dir: Option<PathBuf>,
}

fn main() -> ExitCode {
    match run(Args::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("zson-gen: error: {}", zson::report::error_text(&e));
            ExitCode::FAILURE
        }
    }
}

fn split_of(s: &str) -> Result<Split> {
    Split::from_name(s).with_context(|| format!("--split {s}: expected train, val or test"))
}

fn config_of(s: Option<&str>, default: AgentConfig) -> Result<AgentConfig> {
    match s {
        None => Ok(default),
        Some(s) => AgentConfig::preset(s).with_context(|| format!("--config {s}: expected A or B")),
    }
}

fn check_out(p: &Path) -> Result<()> {
    if !p.to_string_lossy().ends_with(".json.gz") {
        bail!("--out {}: expected a path ending in .json.gz", p.display());
    }
    if let Some(dir) = p.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("--out {}: cannot create its folder", p.display()))?;
    }
    Ok(())
}

fn run(args: Args) -> Result<()> {
    let generator = SceneGenerator::new();
    match args.command {
        Command::Objectnav {
            common,
            categories,
            open_world,
        } => {
            let cats = match categories.as_str() {
                "hm3d" => Category::HM3D.to_vec(),
                "mp3d" => Category::MP3D.to_vec(),
                "all" => Category::ALL.to_vec(),
                o => bail!("--categories {o}: expected hm3d, mp3d or all"),
            };
            let config = config_of(common.config.as_deref(), AgentConfig::B)?;
            generate(
                &generator,
                &common,
                config,
                TaskKind::ObjectNav,
                |geo, nav, seed| {
                    let mut eps = objectnav_episodes(geo, nav, &cats, common.per_scene, seed, 1.0);
                    // Each open-world episode, then its control: the same start, the bare
                    // category (the open-world study compares where the two stop).
                    for ep in open_world_episodes(geo, nav, open_world, seed, 1.0) {
                        let twin = unqualified_twin(geo, nav, &ep, 1.0);
                        eps.push(ep);
                        eps.extend(twin);
                    }
                    eps
                },
            )
        }
        Command::Imagenav { common, difficulty } => {
            let (lo, hi) = match difficulty.as_str() {
                "easy" => (1.5, 3.0),
                "medium" => (3.0, 5.0),
                "hard" => (5.0, 10.0),
                "all" => (1.5, 10.0),
                o => bail!("--difficulty {o}: expected easy, medium, hard or all"),
            };
            let config = config_of(common.config.as_deref(), AgentConfig::A)?;
            generate(
                &generator,
                &common,
                config,
                TaskKind::ImageNav,
                |geo, nav, seed| imagenav_episodes(geo, nav, common.per_scene, seed, lo, hi),
            )
        }
        Command::Scene {
            split,
            index,
            json,
            png,
            rgb,
        } => {
            let split = split_of(&split)?;
            if index >= split.len() {
                bail!(
                    "--index {index}: the {} split has houses 0–{}",
                    split.name(),
                    split.len() - 1
                );
            }
            let scene = generator.split_scene(split, index)?;
            println!(
                "{}: {:.1} m², {} rooms, {} doors, {} objects",
                scene.id,
                scene.area(),
                scene.rooms.len(),
                scene.doors.len(),
                scene.objects.len()
            );
            if let Some(p) = &json {
                std::fs::write(p, scene.to_json())
                    .with_context(|| format!("--json {}", p.display()))?;
                println!("wrote {}", p.display());
            }
            let geo = SceneGeometry::new(scene)?;
            let cfg = AgentConfig::B;
            let nav = NavGrid::new(&geo, cfg.radius, cfg.height);
            if let Some(p) = &png {
                TopDownMap::new(&geo, Some(&nav), &MapStyle::default())
                    .save(p)
                    .with_context(|| format!("--png {}", p.display()))?;
                println!("wrote {}", p.display());
            }
            if let Some(p) = &rgb {
                let (room, _) = geo
                    .scene
                    .rooms
                    .iter()
                    .enumerate()
                    .map(|(i, r)| (i, r.rect().area()))
                    .fold((0, 0.0), |b, x| if x.1 > b.1 { x } else { b });
                let c = geo.scene.rooms[room].rect().center();
                let cell = nav
                    .nearest_free(c, 40)
                    .context("no navigable place in the largest room")?;
                let mut f = Frame::default();
                Renderer::new().render(
                    &geo,
                    &cfg.camera,
                    nav.cell_center(cell),
                    0.6,
                    Outputs::RGB,
                    &mut f,
                );
                image::RgbImage::from_raw(f.width as u32, f.height as u32, f.rgb)
                    .context("frame size")?
                    .save_with_format(p, image::ImageFormat::Png)
                    .with_context(|| format!("--rgb {}", p.display()))?;
                println!("wrote {}", p.display());
            }
            Ok(())
        }
    }
}

fn generate(
    generator: &SceneGenerator,
    common: &Common,
    config: AgentConfig,
    task: TaskKind,
    mut episodes_for: impl FnMut(&SceneGeometry, &NavGrid, u64) -> Vec<zson_sim::task::Episode>,
) -> Result<()> {
    let split = split_of(&common.split)?;
    check_out(&common.out)?;
    if common.per_scene == 0 {
        bail!("--per-scene 0: expected at least one episode per house");
    }
    let bar = ProgressBar::new(split.len() as u64);
    bar.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} houses  {msg}  (eta {eta})")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let mut all = Vec::new();
    for i in 0..split.len() {
        let scene = generator.split_scene(split, i)?;
        if let Some(dir) = &common.scenes_dir {
            let file = dir.join(scene_path(&scene.id));
            let written = file
                .parent()
                .map_or(Ok(()), std::fs::create_dir_all)
                .and_then(|()| write_whole(&file, scene.to_json().as_bytes()));
            written.with_context(|| {
                format!("--scenes-dir {}: writing {}", dir.display(), file.display())
            })?;
        }
        let geo = SceneGeometry::new(scene)?;
        let nav = NavGrid::new(&geo, config.radius, config.height);
        for mut e in episodes_for(&geo, &nav, common.seed) {
            // The id is the episode's place in the file, as habitat-lab numbers them.
            e.episode_id = all.len().to_string();
            all.push(e);
        }
        bar.inc(1);
        bar.set_message(format!("{} episodes", all.len()));
    }
    bar.finish();
    let d = Dataset {
        task,
        config: config.name.to_string(),
        episodes: all,
    };
    d.save(&common.out)?;
    println!(
        "wrote {} {} episodes of the {} split to {}",
        d.episodes.len(),
        task.name(),
        split.name(),
        common.out.display()
    );
    if let Some(dir) = &common.scenes_dir {
        println!(
            "wrote {} scene files under {} (zson-eval --dataset {} --scenes-dir {} reads them)",
            split.len(),
            dir.display(),
            common.out.display(),
            dir.display()
        );
    }
    Ok(())
}

/// Writes `bytes` to a temporary file beside `path` and renames it into place, so that no
/// half-written scene file is left looking whole.
fn write_whole(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let tmp = path.with_extension("json.tmp");
    std::fs::write(&tmp, bytes)?;
    std::fs::rename(&tmp, path)
}
