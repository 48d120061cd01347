//! The run's episodes: from a dataset, or generated house by house as one thread would.

use super::options::EvalOptions;
use anyhow::{Context, Result, bail};
use std::sync::Arc;
use zson_sim::dataset::{Dataset, TaskKind};
use zson_sim::episodes::{imagenav_episodes, objectnav_episodes};
use zson_sim::generator::SceneGenerator;
use zson_sim::geometry::SceneGeometry;
use zson_sim::nav::NavGrid;
use zson_sim::task::Episode;

/// An episode of the plan. Houses are not kept: workers rebuild each from its scene id when
/// they reach it, so memory does not grow with the number of houses in a run.
#[derive(Debug, Clone)]
pub struct Planned {
    /// Position in the whole (unsharded) run.
    pub run_index: usize,
    /// The episode.
    pub episode: Episode,
    /// The evaluation seed its agent draws from (`--seed`, and the next ones with `--seeds`).
    pub seed: u64,
}

/// The id an episode is recorded under when evaluated with seed `seed` of a `--seeds` run whose
/// first seed is `first`: its own for the first seed (so that part of the run is the plain run),
/// `<id>-s<seed>` for the others, so that every recording and row has its own key.
pub fn seeded_id(id: &str, seed: u64, first: u64) -> String {
    if seed == first {
        id.to_string()
    } else {
        format!("{id}-s{seed}")
    }
}

/// The episodes of a run in order (after sharding).
pub fn plan(opts: &EvalOptions) -> Result<Vec<Planned>> {
    let generator = SceneGenerator::new();
    let mut all: Vec<Episode> = Vec::new();
    if let Some(path) = &opts.dataset {
        let d = Dataset::load(path, &generator, opts.scenes_dir.as_deref())
            .with_context(|| format!("--dataset {}", path.display()))?;
        if d.config != opts.config.name {
            bail!(
                "--dataset {}: its starts were checked for configuration {}, not {} (pass --config {})",
                path.display(),
                d.config,
                opts.config.name,
                d.config
            );
        }
        // Loading checked every episode against its house.
        all.extend(d.episodes.into_iter().take(opts.episodes));
    } else {
        let houses = opts.split.len();
        let per_house = opts.episodes.div_ceil(houses).max(1);
        // Houses are independent, so they are generated on the run's threads. Each is asked for
        // the share it gets when every house before it gives its full share; the loop below
        // then takes them in order, as one thread would, and regenerates a house whose share
        // turned out different (only after a house that gave fewer episodes than asked).
        let wanted = opts.episodes.div_ceil(per_house).min(houses);
        let shares: Vec<usize> = (0..wanted)
            .map(|i| per_house.min(opts.episodes - i * per_house))
            .collect();
        let mut generated = shares.iter().copied().zip(generate_houses(opts, &shares)?);
        let mut left = opts.episodes;
        for i in 0..houses {
            if left == 0 {
                break;
            }
            let share = per_house.min(left);
            let mut eps = match generated.next() {
                Some((asked, eps)) if asked == share => eps?,
                _ => house_episodes(opts, &generator, i, share)?,
            };
            eps.truncate(left);
            left -= eps.len();
            all.extend(eps);
        }
    }
    // With --seeds N the episodes again under each further seed, seed by seed.
    let first = opts.seed;
    let all: Vec<(Episode, u64)> = (0..opts.seeds.max(1) as u64)
        .flat_map(|k| {
            all.iter().map(move |ep| {
                let seed = first + k;
                let mut ep = ep.clone();
                ep.episode_id = seeded_id(&ep.episode_id, seed, first);
                (ep, seed)
            })
        })
        .collect();
    let n = all.len();
    let (lo, hi) = match opts.shard {
        Some((k, of)) => (k * n / of, (k + 1) * n / of),
        None => (0, n),
    };
    Ok(all
        .into_iter()
        .enumerate()
        .skip(lo)
        .take(hi - lo)
        .map(|(run_index, (episode, seed))| Planned {
            run_index,
            episode,
            seed,
        })
        .collect())
}

/// The generated episodes of house `i` of the split, `count` of them.
pub(super) fn house_episodes(
    opts: &EvalOptions,
    generator: &SceneGenerator,
    i: usize,
    count: usize,
) -> Result<Vec<Episode>> {
    let scene = generator
        .split_scene(opts.split, i)
        .with_context(|| format!("generating house {i} of {}", opts.split.name()))?;
    let geo = Arc::new(SceneGeometry::new(scene)?);
    let nav = NavGrid::new(&geo, opts.config.radius, opts.config.height);
    Ok(match opts.task {
        TaskKind::ObjectNav => {
            objectnav_episodes(&geo, &nav, &opts.categories, count, opts.seed, 1.0)
        }
        TaskKind::ImageNav => imagenav_episodes(&geo, &nav, count, opts.seed, 1.5, 10.0),
    })
}

/// The episodes of houses `0..shares.len()`, house `i` asked for `shares[i]`, generated on
/// `opts.threads` threads; in house order.
pub(super) fn generate_houses(
    opts: &EvalOptions,
    shares: &[usize],
) -> Result<Vec<Result<Vec<Episode>>>> {
    use rayon::prelude::*;
    let generator = SceneGenerator::new();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(opts.threads.max(1))
        .build()
        .context("starting the threads that generate episodes")?;
    Ok(pool.install(|| {
        shares
            .par_iter()
            .enumerate()
            .map(|(i, &count)| house_episodes(opts, &generator, i, count))
            .collect()
    }))
}
