//! Renders many frames (for profilers):
//! `cargo run -p zson-sim --example render_loop -- N [A|B] [all|rgb]`.

use zson_sim::config::AgentConfig;
use zson_sim::generator::{SceneGenerator, Split};
use zson_sim::geometry::SceneGeometry;
use zson_sim::nav::NavGrid;
use zson_sim::render::{Frame, Outputs, Renderer};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let n: usize = std::env::args().nth(1).map_or(Ok(1000), |s| s.parse())?;
    let cfg = AgentConfig::preset(&std::env::args().nth(2).unwrap_or_else(|| "A".into()))
        .ok_or("config: A or B")?;
    let outputs = match std::env::args().nth(3).as_deref() {
        Some("rgb") => Outputs::RGB,
        _ => Outputs::ALL,
    };
    let geo = SceneGeometry::new(SceneGenerator::new().split_scene(Split::Val, 0)?)?;
    let nav = NavGrid::new(&geo, 0.1, 1.5);
    let cells: Vec<usize> = nav
        .cells_in(nav.main_component().ok_or("no area")?)
        .collect();
    let mut r = Renderer::new();
    let mut f = Frame::default();
    let t = std::time::Instant::now();
    let mut sum = 0u64;
    for i in 0..n {
        let p = nav.cell_center(cells[(i * 7919) % cells.len()]);
        r.render(&geo, &cfg.camera, p, i as f32 * 0.37, outputs, &mut f);
        sum += u64::from(f.rgb[i % f.rgb.len()]);
    }
    let dt = t.elapsed().as_secs_f64();
    println!(
        "{n} frames in {dt:.3} s: {:.0} frames/s (checksum {sum})",
        n as f64 / dt
    );
    Ok(())
}
