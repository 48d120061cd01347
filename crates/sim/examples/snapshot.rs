//! Writes the top-down map and four ego views (configurations A and B) of a generated house:
//! `cargo run -p zson-sim --example snapshot -- val 0 OUT_DIR`.

use zson_sim::config::AgentConfig;
use zson_sim::generator::{SceneGenerator, Split};
use zson_sim::geometry::SceneGeometry;
use zson_sim::map::{MapStyle, TopDownMap};
use zson_sim::nav::NavGrid;
use zson_sim::render::{Frame, Outputs, Renderer};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let split = Split::from_name(args.get(1).map_or("val", String::as_str))
        .ok_or("split: train, val or test")?;
    let index: usize = args.get(2).map_or(Ok(0), |s| s.parse())?;
    let out = std::path::PathBuf::from(args.get(3).map_or("recordings", String::as_str));
    std::fs::create_dir_all(&out)?;
    let geo = SceneGeometry::new(SceneGenerator::new().split_scene(split, index)?)?;
    let nav = NavGrid::new(&geo, 0.18, 0.88);
    TopDownMap::new(&geo, Some(&nav), &MapStyle::default()).save(&out.join("map.png"))?;
    let main = nav.main_component().ok_or("no navigable area")?;
    let cells: Vec<usize> = nav.cells_in(main).collect();
    for (k, cfg) in [AgentConfig::A, AgentConfig::B].iter().enumerate() {
        for v in 0..2 {
            let c = cells[(cells.len() / 5) * (1 + 2 * v + k) % cells.len()];
            let mut f = Frame::default();
            Renderer::new().render(
                &geo,
                &cfg.camera,
                nav.cell_center(c),
                0.8 + v as f32 * 2.0,
                Outputs::ALL,
                &mut f,
            );
            let img = image::RgbImage::from_raw(f.width as u32, f.height as u32, f.rgb.clone())
                .ok_or("size")?;
            img.save(out.join(format!("ego_{}_{v}.png", cfg.name)))?;
            let depth: Vec<u8> = f
                .depth
                .iter()
                .map(|d| {
                    if d.is_finite() {
                        (255.0 - d * 30.0).clamp(0.0, 255.0) as u8
                    } else {
                        0
                    }
                })
                .collect();
            image::GrayImage::from_raw(f.width as u32, f.height as u32, depth)
                .ok_or("size")?
                .save(out.join(format!("depth_{}_{v}.png", cfg.name)))?;
        }
    }
    println!("wrote {}", out.display());
    Ok(())
}
