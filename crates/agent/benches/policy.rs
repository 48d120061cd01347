//! SemanticNav forward steps per second on the CPU, at batch 1 (acting) and batch 32 (PPO's
//! rollouts), for each visual encoder.
//!
//! `cargo bench --workspace --profile dev --bench policy`

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use tch::{Device, Kind, Tensor, nn};
use zson_agent::semnav::{START_TOKEN, SemNavConfig, SemNavNet, VisualEncoder};

fn bench(c: &mut Criterion) {
    for (name, visual) in [
        ("small", VisualEncoder::Small),
        ("resnet9", VisualEncoder::Resnet9),
        ("resnet18", VisualEncoder::Resnet18),
        ("resnet50_gn", VisualEncoder::Resnet50Gn),
    ] {
        one(c, name, visual);
    }
}

fn one(c: &mut Criterion, name: &str, visual: VisualEncoder) {
    tch::manual_seed(0);
    let vs = nn::VarStore::new(Device::Cpu);
    let config = SemNavConfig {
        visual,
        ..SemNavConfig::small(1024, "concept")
    };
    let net = SemNavNet::new(&vs.root(), config).expect("network");
    let mut g = c.benchmark_group(format!("semnav_{name}_forward"));
    g.sample_size(10);
    for batch in [1i64, 32] {
        let x = Tensor::rand([batch, 3, 128, 128], (Kind::Float, Device::Cpu));
        let goal = Tensor::rand([batch, 1024], (Kind::Float, Device::Cpu));
        let prev = Tensor::full([batch], START_TOKEN, (Kind::Int64, Device::Cpu));
        let state = net.zero_state(batch);
        g.throughput(Throughput::Elements(batch as u64));
        g.bench_function(format!("batch_{batch}"), |b| {
            b.iter(|| tch::no_grad(|| net.step(&x, &goal, &prev, None, &state).logits))
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
