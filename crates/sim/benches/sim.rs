//! Simulator speed: rendering at configurations A and B, stepping without rendering, building a
//! house with its navigable area and a distance field, sampling its ImageNav episodes, and
//! drawing its top-down map. Run with
//! `cargo bench --workspace --profile dev --bench sim` (the README lists the figures).

use std::hint::black_box;
use std::sync::Arc;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use zson_sim::category::Category;
use zson_sim::config::AgentConfig;
use zson_sim::episodes::{imagenav_episodes, objectnav_episodes};
use zson_sim::generator::{SceneGenerator, Split};
use zson_sim::geometry::SceneGeometry;
use zson_sim::map::{MapStyle, TopDownMap};
use zson_sim::motion::Action;
use zson_sim::nav::{DistanceField, NavGrid};
use zson_sim::render::{Frame, Outputs, Renderer};
use zson_sim::rng::Rng;
use zson_sim::task::Env;

/// The val house whose area is nearest 100 m².
fn house_100() -> zson_sim::scene::Scene {
    let g = SceneGenerator::new();
    (0..Split::Val.len())
        .map(|i| g.split_scene(Split::Val, i).expect("val house"))
        .min_by(|a, b| {
            (a.area() - 100.0)
                .abs()
                .total_cmp(&(b.area() - 100.0).abs())
        })
        .expect("val split is not empty")
}

fn poses(nav: &NavGrid, n: usize) -> Vec<(zson_sim::geom::Vec2, f32)> {
    let main = nav.main_component().expect("navigable");
    let cells: Vec<usize> = nav.cells_in(main).collect();
    let mut rng = Rng::new(1);
    (0..n)
        .map(|_| {
            (
                nav.cell_center(cells[rng.below(cells.len())]),
                rng.range(-std::f32::consts::PI, std::f32::consts::PI),
            )
        })
        .collect()
}

fn render(c: &mut Criterion) {
    let geo = SceneGeometry::new(house_100()).expect("house");
    let nav = NavGrid::new(&geo, 0.18, 0.88);
    let ps = poses(&nav, 64);
    let mut g = c.benchmark_group("render");
    g.throughput(Throughput::Elements(1));
    for (name, cfg, out) in [
        ("A_rgb_depth_semantic_128x128", AgentConfig::A, Outputs::ALL),
        ("B_rgb_640x480", AgentConfig::B, Outputs::RGB),
        ("B_rgb_depth_semantic_640x480", AgentConfig::B, Outputs::ALL),
    ] {
        let mut r = Renderer::new();
        let mut f = Frame::default();
        let mut k = 0;
        g.bench_function(name, |b| {
            b.iter(|| {
                let (p, h) = ps[k % ps.len()];
                k += 1;
                r.render(&geo, &cfg.camera, p, h, out, &mut f);
                black_box(&f.rgb);
            })
        });
    }
    g.finish();
}

fn step(c: &mut Criterion) {
    let geo = Arc::new(SceneGeometry::new(house_100()).expect("house"));
    let mut env = Env::new(geo.clone(), AgentConfig::A, None);
    let ep = objectnav_episodes(&geo, env.nav(), &Category::HM3D, 1, 3, 1.0).remove(0);
    env.max_steps = u32::MAX;
    env.reset(&ep).expect("reset");
    let mut rng = Rng::new(5);
    let mut g = c.benchmark_group("env");
    g.throughput(Throughput::Elements(1));
    g.bench_function("step_no_render", |b| {
        b.iter(|| {
            let a = Action::from_id(1 + rng.below(3) as u8).unwrap_or(Action::MoveForward);
            black_box(env.step(a).expect("step"));
        })
    });
    g.finish();
}

fn build(c: &mut Criterion) {
    let scene = house_100();
    let goal = {
        let geo = SceneGeometry::new(scene.clone()).expect("house");
        let nav = NavGrid::new(&geo, 0.18, 0.88);
        poses(&nav, 1)[0].0
    };
    let mut g = c.benchmark_group("house");
    g.sample_size(20);
    g.bench_function("generate_100m2", |b| {
        let generator = SceneGenerator::new();
        b.iter(|| black_box(generator.generate(&scene.id, 42).expect("generate")))
    });
    g.bench_function("geometry_navgrid_distance_field_100m2", |b| {
        b.iter(|| {
            let geo = SceneGeometry::new(scene.clone()).expect("house");
            let nav = NavGrid::new(&geo, 0.18, 0.88);
            let field = DistanceField::new(&nav, &[goal]);
            // The field is lazy: finish it, as the target is about the whole field.
            field.complete(&nav);
            black_box(field)
        })
    });
    // The top-down map every recorded episode carries (zson-eval draws it once per house).
    let geo = SceneGeometry::new(scene.clone()).expect("house");
    let nav = NavGrid::new(&geo, 0.18, 0.88);
    // The sweep alone (its line-of-sight walks are most of an evaluation's time).
    g.bench_function("distance_field_100m2", |b| {
        b.iter(|| {
            let field = DistanceField::new(&nav, &[goal]);
            field.complete(&nav);
            black_box(field)
        })
    });
    // What building an episode list does in each house: ImageNav starts 1.5–10 m from their
    // goals, each attempt sweeping its goal's field out to its start (or past the bound).
    g.bench_function("imagenav_episodes_20_100m2", |b| {
        b.iter(|| black_box(imagenav_episodes(&geo, &nav, 20, 0, 1.5, 10.0)))
    });
    g.bench_function("top_down_map_100m2", |b| {
        b.iter(|| black_box(TopDownMap::new(&geo, Some(&nav), &MapStyle::default())))
    });
    // Its PNG (a palette, unfiltered rows): what the recordings carry.
    let map = TopDownMap::new(&geo, Some(&nav), &MapStyle::default());
    g.bench_function("top_down_map_png_100m2", |b| {
        b.iter(|| black_box(map.png().expect("png")))
    });
    g.finish();
}

criterion_group!(benches, render, step, build);
criterion_main!(benches);
