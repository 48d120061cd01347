//! PPO environment steps per second on the CPU: whole updates (from a fresh network, STOP
//! biased low as `zson-train` starts one) (a 64-step rollout from every
//! environment, then 2 epochs × 2 mini-batches) of the small-CNN SemanticNav policy on ImageNav
//! in train-split houses, configuration B's body with the training camera of `zson-train`.
//!
//! `cargo bench --workspace --profile dev --bench ppo`

use std::sync::Arc;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use tch::{Device, nn};
use zson_agent::concept::ConceptEncoder;
use zson_agent::encoder::GoalEncoder;
use zson_agent::ppo::{Ppo, PpoConfig, STOP_BIAS};
use zson_agent::semnav::{SemNavConfig, SemNavNet};
use zson_agent::vecenv::{TrainSetup, VecEnv};
use zson_sim::motion::Action;

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("ppo_update");
    g.sample_size(10);
    for envs in [8usize, 16] {
        tch::manual_seed(0);
        let enc: Arc<dyn GoalEncoder> = Arc::new(ConceptEncoder::new(Default::default()));
        let setup = TrainSetup::imagenav_default(1);
        let v = VecEnv::new(setup, enc.clone(), &vec![0; envs]).expect("environments");
        let vs = nn::VarStore::new(Device::Cpu);
        let config = SemNavConfig::cpu(enc.dim() as i64, &enc.name());
        let mut net = SemNavNet::new(&vs.root(), config).expect("network");
        // As zson-train starts a network (STOP unlikely, so episodes run on).
        net.set_action_bias(Action::Stop, STOP_BIAS);
        let mut ppo = Ppo::new(PpoConfig::default(), net, vs, v, 0);
        let steps = (ppo.config.rollout * envs) as u64;
        g.throughput(Throughput::Elements(steps));
        g.bench_function(format!("small_cnn_{envs}_envs"), |b| {
            b.iter(|| ppo.update().expect("update"))
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
