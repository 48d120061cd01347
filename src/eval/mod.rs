//! The evaluation loop: the episodes of a run, an agent, and the recorders.
//!
//! Episodes run on worker threads; each yields a whole [`zson_record::schema::EpisodeRecord`] and, when there are
//! several workers, its `.rrd` encoding (most of the recording's work, which needs nothing of the
//! file), and the sinks receive them in episode order, so every file is the same whatever the
//! thread count. A window bounds how far workers run ahead of the writer, so memory stays flat
//! however many episodes there are.
//!
//! `options` (what a run is), [`plan`] (its episodes), `episode` (one episode on a worker),
//! `agents` (the agent and goal encoder from the options), `sinks` (the files), `resume`
//! (continuing an interrupted run) and [`run`] (the worker pool that ties them together).

mod agents;
mod episode;
mod options;
mod plan;
mod resume;
mod run;
mod sinks;

pub use agents::{make_agent, make_encoder};
pub use options::{
    APPLICATION_ID, DEFAULT_AGENT, DEFAULT_EPISODES, DEFAULT_GOAL_ENCODER, DEFAULT_JPEG_QUALITY,
    DEFAULT_MAX_STEPS, EvalOptions, TABLE_FILE, default_checkpoint,
};
pub use plan::{Planned, plan};
pub use resume::create_or_resume;
pub use run::{Progress, run, run_planned};
pub use sinks::{EncodedEpisode, EpisodeEncoder, EpisodeResult, RunSinks, Sinks};

#[cfg(test)]
mod tests {
    use super::plan::house_episodes;
    use super::*;

    use std::path::PathBuf;

    use zson_sim::category::Category;
    use zson_sim::config::AgentConfig;
    use zson_sim::dataset::TaskKind;

    use zson_sim::generator::{SceneGenerator, Split};

    use zson_sim::task::Episode;

    fn options(task: TaskKind, episodes: usize, threads: usize) -> EvalOptions {
        EvalOptions {
            agent: "random".into(),
            seed: 3,
            threads,
            goal_encoder: None,
            ..EvalOptions::new(task, AgentConfig::A, episodes)
        }
    }

    /// The houses' episodes as one thread generates them, house after house.
    fn serial(opts: &EvalOptions) -> Vec<Episode> {
        let generator = SceneGenerator::new();
        let per_house = opts.episodes.div_ceil(opts.split.len()).max(1);
        let mut left = opts.episodes;
        let mut all = Vec::new();
        for i in 0..opts.split.len() {
            if left == 0 {
                break;
            }
            let mut eps =
                house_episodes(opts, &generator, i, per_house.min(left)).expect("a house");
            eps.truncate(left);
            left -= eps.len();
            all.extend(eps);
        }
        all
    }

    #[test]
    fn the_plan_is_the_one_thread_plan_whatever_the_thread_count() {
        // 45 episodes over 20 houses: three a house, and a last house with a smaller share.
        for task in [TaskKind::ImageNav, TaskKind::ObjectNav] {
            let want = serial(&options(task, 45, 1));
            assert_eq!(want.len(), 45);
            for threads in [1, 2, 3] {
                let got: Vec<Episode> = plan(&options(task, 45, threads))
                    .expect("a plan")
                    .into_iter()
                    .map(|p| p.episode)
                    .collect();
                assert_eq!(got, want, "{task:?} on {threads} threads");
            }
        }
    }

    #[test]
    fn a_house_that_gives_fewer_episodes_moves_the_later_shares_as_on_one_thread() {
        // A category some early houses lack: they give no episodes, so houses past the parallel
        // pass's are needed, and its last house (asked for a partial share) is asked for more
        // and generated again, in order.
        let generator = SceneGenerator::new();
        // Each house's scene id, and which categories it has.
        let (ids, has): (Vec<String>, Vec<Vec<bool>>) = (0..Split::Val.len())
            .map(|i| {
                let scene = generator.split_scene(Split::Val, i).expect("a house");
                let has = Category::ALL
                    .iter()
                    .map(|c| scene.objects.iter().any(|o| o.category == *c))
                    .collect();
                (scene.id, has)
            })
            .unzip();
        let rare = (0..Category::ALL.len())
            .find(|&c| {
                let n = has.iter().filter(|h| h[c]).count();
                (0..10).any(|i| !has[i][c]) && n >= 17
            })
            .map(|c| Category::ALL[c])
            .expect("a category that some of the first houses lack");
        // 44 episodes: three a house, the parallel pass's 15th house asked for two.
        let mut opts = options(TaskKind::ObjectNav, 44, 1);
        opts.categories = vec![rare];
        let want = serial(&opts);
        let asked = 3;
        let short = ids[..14]
            .iter()
            .filter(|id| want.iter().filter(|e| e.scene_id == **id).count() < asked)
            .count();
        assert!(
            short > 0,
            "{rare:?}: no house gave fewer episodes than asked"
        );
        assert_eq!(want.len(), 44, "{rare:?}");
        // Which episodes first (short to print), then all of each.
        let keys = |eps: &[Episode]| -> Vec<(String, String)> {
            eps.iter()
                .map(|e| (e.scene_id.clone(), e.episode_id.clone()))
                .collect()
        };
        for threads in [1, 2, 3] {
            opts.threads = threads;
            let got: Vec<Episode> = plan(&opts)
                .expect("a plan")
                .into_iter()
                .map(|p| p.episode)
                .collect();
            assert_eq!(keys(&got), keys(&want), "{rare:?} on {threads} threads");
            assert!(got == want, "{rare:?} on {threads} threads");
        }
    }

    #[test]
    fn recordings_made_before_one_that_cannot_be_made_are_removed() {
        let dir = tempfile::tempdir().unwrap();
        let mut opts = options(TaskKind::ImageNav, 1, 1);
        opts.record = Some(dir.path().join("r.rrd"));
        // sysfs takes no new file, for root too.
        opts.mcap = Some(PathBuf::from("/sys/kernel/zson.mcap"));
        opts.out = Some(dir.path().join("out"));
        let e = Sinks::create(&opts).err().expect("the MCAP cannot be made");
        assert!(
            format!("{e:#}").contains("--mcap /sys/kernel/zson.mcap"),
            "{e:#}"
        );
        assert!(!dir.path().join("r.rrd").exists(), "the .rrd is left");
        assert!(!dir.path().join("out").join(TABLE_FILE).exists());
    }

    #[test]
    fn run_options_are_the_flags_as_given_in_key_order() {
        let mut opts = options(TaskKind::ImageNav, 3, 2);
        let text = opts.run_options_text();
        let keys: Vec<String> =
            serde_json::from_str::<serde_json::Map<String, serde_json::Value>>(&text)
                .unwrap()
                .keys()
                .cloned()
                .collect();
        let mut sorted = keys.clone();
        sorted.sort();
        assert_eq!(keys, sorted, "{text}");
        assert!(
            text.starts_with(r#"{"agent":"random","argmax":false,"categories":["#),
            "{text}"
        );
        // The thread count and the files' places are not the run's options.
        opts.threads = 1;
        opts.out = Some(PathBuf::from("elsewhere"));
        opts.record = Some(PathBuf::from("elsewhere.rrd"));
        assert_eq!(opts.run_options_text(), text);
        opts.max_steps = 30;
        assert_ne!(opts.run_options_text(), text);
    }
}
