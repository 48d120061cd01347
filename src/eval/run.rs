//! The worker pool: episodes on threads, handed to the sinks in episode order.

use super::agents::{make_agent, make_encoder};
use super::episode::Worker;
use super::options::EvalOptions;
use super::plan::{Planned, plan};
use super::resume::create_or_resume;
use super::sinks::{EncodedEpisode, EpisodeResult};
use anyhow::{Context, Result, bail};
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Condvar, Mutex, mpsc};
use zson_record::schema::EpisodeRecord;

/// Consecutive episodes of one house a worker claims at once.
pub(super) const HOUSE_BLOCK: usize = 4;

/// Where a run stands, as the progress callback sees it after each episode.
#[derive(Debug, Clone, Copy)]
pub struct Progress<'a> {
    /// Episodes of the run.
    pub total: usize,
    /// Episodes carried over by `--resume` (not this process's work): the first of `results`.
    pub resumed: usize,
    /// Every finished episode so far, in run order.
    pub results: &'a [EpisodeResult],
    /// When this process started running episodes (after building the episode list, and for
    /// `--resume` after copying the episodes done): the pace is this process's from then.
    pub running_since: std::time::Instant,
}

impl Progress<'_> {
    /// Episodes done, those carried over by `--resume` included.
    pub fn done(&self) -> usize {
        self.results.len()
    }
}

pub(super) fn category_of(ep: &EpisodeRecord) -> String {
    ep.start.category_or_task()
}

/// Runs the evaluation, calling `progress` after each episode (and once at the start of a
/// resumed run, for the episodes carried over).
pub fn run(opts: &EvalOptions, progress: impl FnMut(Progress)) -> Result<Vec<EpisodeResult>> {
    make_agent(opts)?;
    let plan = plan(opts)?;
    run_planned(opts, &plan, progress)
}

/// A worker's episode, with its encoding when the worker made it.
pub(super) type Finished = (EpisodeRecord, Option<EncodedEpisode>);

/// Runs the episodes of `plan` (from [`plan`]) and writes the files.
pub fn run_planned(
    opts: &EvalOptions,
    plan: &[Planned],
    mut progress: impl FnMut(Progress),
) -> Result<Vec<EpisodeResult>> {
    if plan.is_empty() {
        bail!(
            "no episodes: the {} split gave no goals of the chosen categories{}",
            opts.split.name(),
            if opts.shard.is_some() {
                " in this shard"
            } else {
                ""
            }
        );
    }
    let total = plan.len();
    // The encoder first: a bad one must fail before any file is created.
    let encoder = make_encoder(opts)?;
    let encoder = &encoder;
    let mut sinks = create_or_resume(opts, plan)?;
    let mut results: Vec<EpisodeResult> = sinks.done.clone();
    let first = results.len();
    let running_since = std::time::Instant::now();
    if first > 0 {
        progress(Progress {
            total,
            resumed: first,
            results: &results,
            running_since,
        });
    }
    let threads = opts.threads.clamp(1, (total - first).max(1));
    let window = 4 * threads;
    let next = Mutex::new(first);
    let written = Mutex::new(first);
    let room = Condvar::new();
    let abort = AtomicBool::new(false);
    let (tx, rx) = mpsc::sync_channel::<(usize, Result<Finished>)>(window);
    let episode_encoder = &sinks.inner.encoder();
    // With one worker the writer has time to spare (the two threads were balanced with the
    // encoding on the writer); with more, the writer alone would cap the run.
    let encode_on_workers = threads > 1;
    let outcome: Result<()> = std::thread::scope(|scope| {
        for _ in 0..threads {
            let tx = tx.clone();
            let (next, written, room, abort) = (&next, &written, &room, &abort);
            scope.spawn(move || {
                let mut worker = match make_agent(opts) {
                    Ok(agent) => Worker {
                        opts,
                        agent,
                        encoder: encoder.as_deref(),
                        house: None,
                    },
                    Err(e) => {
                        let _ = tx.send((usize::MAX, Err(e)));
                        return;
                    }
                };
                loop {
                    // Claim the next few episodes of one house, so that two workers do not
                    // both build the same house for one short episode each.
                    let block = {
                        let mut n = next.lock().unwrap_or_else(|e| e.into_inner());
                        let i = *n;
                        let mut j = (i + 1).min(plan.len());
                        while j < plan.len()
                            && j - i < HOUSE_BLOCK
                            && plan[j].episode.scene_id == plan[i].episode.scene_id
                        {
                            j += 1;
                        }
                        *n = j;
                        i..j
                    };
                    if block.is_empty() || abort.load(Ordering::SeqCst) {
                        return;
                    }
                    for i in block {
                        // Wait until the writer is within the window of this episode.
                        let mut w = written.lock().unwrap_or_else(|e| e.into_inner());
                        while i >= *w + window && !abort.load(Ordering::SeqCst) {
                            w = room.wait(w).unwrap_or_else(|e| e.into_inner());
                        }
                        drop(w);
                        if abort.load(Ordering::SeqCst) {
                            return;
                        }
                        let r = worker
                            .run(&plan[i])
                            .and_then(|ep| {
                                let e = encode_on_workers
                                    .then(|| episode_encoder.encode(&ep, plan[i].run_index))
                                    .transpose()?;
                                Ok((ep, e))
                            })
                            .with_context(|| {
                                format!(
                                    "episode {} of {}",
                                    plan[i].episode.episode_id, plan[i].episode.scene_id
                                )
                            });
                        if tx.send((i, r)).is_err() {
                            return;
                        }
                    }
                }
            });
        }
        drop(tx);
        let mut pending: BTreeMap<usize, Finished> = BTreeMap::new();
        let mut expect = first;
        let stop = |e: anyhow::Error| {
            abort.store(true, Ordering::SeqCst);
            room.notify_all();
            Err(e)
        };
        for (i, r) in rx.iter() {
            match r {
                Ok(ep) => {
                    pending.insert(i, ep);
                }
                Err(e) => return stop(e),
            }
            while let Some((ep, encoded)) = pending.remove(&expect) {
                let run_index = plan[expect].run_index;
                let done = match encoded {
                    Some(e) => Ok(e),
                    None => episode_encoder.encode(&ep, run_index),
                }
                .and_then(|e| sinks.inner.write_encoded(&ep, e, run_index));
                if let Err(e) = done {
                    return stop(e);
                }
                results.push(EpisodeResult {
                    run_index: plan[expect].run_index,
                    category: category_of(&ep),
                    seed: plan[expect].seed,
                    outcome: ep.outcome.clone(),
                });
                expect += 1;
                *written.lock().unwrap_or_else(|e| e.into_inner()) = expect;
                room.notify_all();
                progress(Progress {
                    total,
                    resumed: first,
                    results: &results,
                    running_since,
                });
            }
        }
        if expect < total {
            bail!("the workers stopped after {expect} of {total} episodes");
        }
        Ok(())
    });
    outcome?;
    sinks.inner.finish()?;
    Ok(results)
}
