//! Triage reports: failed episodes grouped by failure mode, each with its trajectory drawn on
//! the top-down map, its last frame, its numbers and the command that opens it in the rerun
//! viewer; as Markdown (pictures beside it) and as one self-contained HTML page (pictures
//! inlined).

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use base64::Engine as _;
use image::{Rgb, RgbImage};
use zson_record::schema::{EpisodeRecord, ImageData};

use crate::failures::Failure;

/// One failed episode of the report.
#[derive(Debug, Clone)]
pub struct Entry {
    /// Its classification.
    pub failure: Failure,
    /// The goal text.
    pub goal: String,
    /// SPL, SoftSPL, distance_to_goal, steps, collisions, geodesic start distance.
    pub numbers: [f64; 6],
    /// The map with the trajectory (PNG bytes).
    pub map: Option<Vec<u8>>,
    /// The last frame (bytes and MIME type).
    pub last_frame: Option<(Vec<u8>, &'static str)>,
    /// The command that opens the episode in the rerun viewer.
    pub command: String,
}

/// A triage problem.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {message}")]
pub struct TriageError {
    /// The file.
    pub path: PathBuf,
    /// What failed.
    pub message: String,
}

fn line(img: &mut RgbImage, a: (f32, f32), b: (f32, f32), c: Rgb<u8>, w: i32) {
    let n = ((b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil() as i32).max(1);
    for k in 0..=n {
        let t = k as f32 / n as f32;
        let (x, y) = (a.0 + (b.0 - a.0) * t, a.1 + (b.1 - a.1) * t);
        for dy in -w..=w {
            for dx in -w..=w {
                let (px, py) = (x.round() as i32 + dx, y.round() as i32 + dy);
                if px >= 0 && py >= 0 && (px as u32) < img.width() && (py as u32) < img.height() {
                    img.put_pixel(px as u32, py as u32, c);
                }
            }
        }
    }
}

/// The episodes' map (the first's) with the shortest path (green), each trajectory in its own
/// colour (`colours`, in turn), the start (blue square) and each stop (black square inside its
/// trajectory's colour), as PNG bytes; `None` without a map or episodes.
fn paths_map(eps: &[&EpisodeRecord], colours: &[Rgb<u8>]) -> Option<Vec<u8>> {
    let s = &eps.first()?.start;
    let ImageData::Png { bytes, .. } = s.map.as_ref()? else {
        return None;
    };
    let mut img = image::load_from_memory(bytes).ok()?.to_rgb8();
    let px = |p: [f32; 3]| {
        (
            (p[0] - s.map_origin[0]) * s.map_pixels_per_metre,
            (p[2] - s.map_origin[1]) * s.map_pixels_per_metre,
        )
    };
    for w in s.shortest_path.windows(2) {
        line(&mut img, px(w[0]), px(w[1]), Rgb([40, 170, 60]), 1);
    }
    let mut stops = Vec::new();
    for (ep, colour) in eps.iter().zip(colours.iter().cycle()) {
        let path: Vec<(f32, f32)> = std::iter::once(px(ep.start.start_position))
            .chain(ep.steps.iter().map(|st| px(st.position)))
            .collect();
        for w in path.windows(2) {
            line(&mut img, w[0], w[1], *colour, 1);
        }
        stops.extend(path.last().map(|&p| (p, *colour)));
    }
    let mark = |img: &mut RgbImage, p: (f32, f32), c: Rgb<u8>, w: i32| line(img, p, p, c, w);
    mark(&mut img, px(s.start_position), Rgb([30, 60, 220]), 4);
    for (p, colour) in stops {
        mark(&mut img, p, Rgb([0, 0, 0]), 4);
        if eps.len() > 1 {
            mark(&mut img, p, colour, 2);
        }
    }
    let mut out = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut out), image::ImageFormat::Png)
        .ok()?;
    Some(out)
}

/// The episode's map with its shortest path (green), its trajectory (red), the start (blue
/// square) and the stop (black square), as PNG bytes; `None` without a map.
pub fn trajectory_map(ep: &EpisodeRecord) -> Option<Vec<u8>> {
    paths_map(&[ep], &[Rgb([220, 30, 30])])
}

/// Colours of [`rollouts_map`]'s trajectories, in turn (distinct from the map's room colours'
/// pastels, the green shortest path and the blue start).
pub const ROLLOUT_COLOURS: [[u8; 3]; 8] = [
    [220, 30, 30],
    [240, 140, 0],
    [150, 40, 190],
    [0, 150, 160],
    [200, 0, 120],
    [120, 80, 20],
    [90, 90, 90],
    [230, 200, 0],
];

/// Several rollouts of one episode (the same start and goal, other seeds: `zson-eval --seeds`)
/// on its map, each trajectory in its colour of [`ROLLOUT_COLOURS`] (the paper's qualitative
/// figure), as PNG bytes; `None` without a map.
pub fn rollouts_map(eps: &[&EpisodeRecord]) -> Option<Vec<u8>> {
    paths_map(eps, &ROLLOUT_COLOURS.map(Rgb))
}

/// The last recorded RGB frame: JPEG as it is, raw RGB as PNG.
pub fn last_frame(ep: &EpisodeRecord) -> Option<(Vec<u8>, &'static str)> {
    match ep.steps.iter().rev().find_map(|s| s.rgb.as_ref())? {
        ImageData::Jpeg { bytes, .. } => Some((bytes.clone(), "image/jpeg")),
        ImageData::Png { bytes, .. } => Some((bytes.clone(), "image/png")),
        ImageData::Rgb {
            width,
            height,
            pixels,
        } => {
            let img = RgbImage::from_raw(*width, *height, pixels.clone())?;
            let mut out = Vec::new();
            img.write_to(&mut std::io::Cursor::new(&mut out), image::ImageFormat::Png)
                .ok()?;
            Some((out, "image/png"))
        }
        ImageData::Depth { .. } => None,
    }
}

/// An entry for a failed episode; `command` opens it in the viewer.
pub fn entry(ep: &EpisodeRecord, failure: Failure, command: String) -> Entry {
    let o = &ep.outcome;
    Entry {
        goal: ep.start.goal.clone(),
        numbers: [
            f64::from(o.spl),
            f64::from(o.soft_spl),
            f64::from(o.distance_to_goal),
            f64::from(o.num_steps),
            f64::from(o.collisions),
            f64::from(ep.start.geodesic_distance),
        ],
        map: trajectory_map(ep),
        last_frame: last_frame(ep),
        command,
        failure,
    }
}

fn file_stem(e: &Entry) -> String {
    format!("{}_ep{}", e.failure.scene_id, e.failure.episode_id).replace(['/', ' ', '\\'], "_")
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// Writes `triage.md` (pictures under `img/`) and `triage.html` (pictures inlined) to `dir`;
/// `episodes` is how many episodes the report covers. Returns the two report paths.
pub fn write_report(
    dir: &Path,
    entries: &[Entry],
    episodes: usize,
) -> Result<[PathBuf; 2], TriageError> {
    let err = |path: &Path, e: &dyn std::fmt::Display| TriageError {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let img_dir = dir.join("img");
    std::fs::create_dir_all(&img_dir).map_err(|e| err(&img_dir, &e))?;
    let mut by_mode: BTreeMap<_, Vec<&Entry>> = BTreeMap::new();
    for e in entries {
        by_mode.entry(e.failure.mode).or_default().push(e);
    }
    for list in by_mode.values_mut() {
        list.sort_by(|a, b| a.failure.closest.total_cmp(&b.failure.closest));
    }
    let mut md = format!(
        "# Triage\n\n{} of {episodes} episodes failed.\n\n| mode | episodes |\n|---|---:|\n",
        entries.len()
    );
    let mut html = String::from(
        "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>zson triage</title><style>\
         body{font-family:sans-serif;margin:2em;max-width:1100px}\
         .ep{border:1px solid #ccc;border-radius:6px;padding:1em;margin:1em 0}\
         .pics img{height:260px;margin-right:1em;border:1px solid #ddd}\
         code{background:#f4f4f4;padding:2px 4px}table{border-collapse:collapse}\
         td,th{border:1px solid #ccc;padding:3px 8px}</style></head><body>\n<h1>Triage</h1>\n",
    );
    let _ = write!(
        html,
        "<p>{} of {episodes} episodes failed.</p>\n<table><tr><th>mode</th><th>episodes</th></tr>\n",
        entries.len()
    );
    for (mode, list) in &by_mode {
        let _ = writeln!(
            md,
            "| [{}](#{}) | {} |",
            mode.name(),
            mode.name(),
            list.len()
        );
        let _ = writeln!(
            html,
            "<tr><td><a href=\"#{0}\">{0}</a></td><td>{1}</td></tr>",
            mode.name(),
            list.len()
        );
    }
    html.push_str("</table>\n");
    let b64 = base64::engine::general_purpose::STANDARD;
    for (mode, list) in &by_mode {
        let _ = write!(md, "\n## {}\n\nClosest first.\n", mode.name());
        let _ = write!(
            html,
            "<h2 id=\"{0}\">{0}</h2>\n<p>Closest first.</p>\n",
            mode.name()
        );
        for e in list {
            let f = &e.failure;
            let n = &e.numbers;
            let flags: Vec<&str> = f.flags.iter().map(|m| m.name()).collect();
            let mut facts = format!(
                "closest {:.2} m · SPL {:.3} · SoftSPL {:.3} · distance_to_goal {:.2} m · {} steps · {} collisions · start {:.2} m",
                f.closest, n[0], n[1], n[2], n[3], n[4], n[5]
            );
            if !flags.is_empty() {
                let _ = write!(facts, " · also {}", flags.join(", "));
            }
            if let Some(c) = &f.confusion {
                let _ = write!(facts, " · stopped by a {c}");
            }
            let stem = file_stem(e);
            let _ = write!(
                md,
                "\n### {} · episode {} · {}\n\n{facts}\n\n```\n{}\n```\n\n",
                f.scene_id, f.episode_id, e.goal, e.command
            );
            let _ = write!(
                html,
                "<div class=\"ep\"><h3>{} · episode {} · {}</h3><p>{}</p><p><code>{}</code></p><div class=\"pics\">",
                escape(&f.scene_id),
                escape(&f.episode_id),
                escape(&e.goal),
                escape(&facts),
                escape(&e.command)
            );
            if let Some(m) = &e.map {
                let p = img_dir.join(format!("{stem}_map.png"));
                std::fs::write(&p, m).map_err(|x| err(&p, &x))?;
                let _ = write!(md, "![map and trajectory](img/{stem}_map.png) ");
                let _ = write!(
                    html,
                    "<img alt=\"map and trajectory\" src=\"data:image/png;base64,{}\">",
                    b64.encode(m)
                );
            }
            if let Some((bytes, mime)) = &e.last_frame {
                let ext = if *mime == "image/jpeg" { "jpg" } else { "png" };
                let p = img_dir.join(format!("{stem}_last.{ext}"));
                std::fs::write(&p, bytes).map_err(|x| err(&p, &x))?;
                let _ = write!(md, "![last frame](img/{stem}_last.{ext})");
                let _ = write!(
                    html,
                    "<img alt=\"last frame\" src=\"data:{mime};base64,{}\">",
                    b64.encode(bytes)
                );
            }
            md.push('\n');
            html.push_str("</div></div>\n");
        }
    }
    if entries.is_empty() {
        md.push_str("\nNo episode failed.\n");
        html.push_str("<p>No episode failed.</p>\n");
    }
    html.push_str("</body></html>\n");
    let md_path = dir.join("triage.md");
    let html_path = dir.join("triage.html");
    std::fs::write(&md_path, md).map_err(|x| err(&md_path, &x))?;
    std::fs::write(&html_path, html).map_err(|x| err(&html_path, &x))?;
    Ok([md_path, html_path])
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The fixture's episode `n` of `steps` steps (0.25 m nearer the goal a step from 3.5 m,
    /// the goal seen from step 1), failed with `outcome`, under `task`.
    fn failed(n: u32, steps: u32, outcome: &str, task: &str, soft_spl: f32) -> EpisodeRecord {
        let mut ep = zson_record::fixture::episode("synth/val/0", n, steps);
        ep.start.task = task.into();
        if task == "imagenav" {
            ep.start.goal = "image".into();
            ep.start.goal_category = None;
        }
        ep.outcome.success = 0.0;
        ep.outcome.spl = 0.0;
        ep.outcome.soft_spl = soft_spl;
        ep.outcome.outcome = zson_sim::task::Outcome::from_name(outcome);
        ep.outcome.distance_to_goal = 3.5 - 0.25 * steps as f32;
        ep.outcome.num_steps = steps;
        ep.outcome.collisions = 1;
        ep
    }

    #[test]
    fn the_report_lists_each_episode_under_its_mode_with_its_numbers() {
        let eps = [
            // Came to 1.5 m, never stopped: no_stop.
            failed(1, 8, "step_limit", "objectnav", 0.5714),
            // Stopped at 2.5 m after seeing the sofa: stop_too_far.
            failed(2, 4, "stopped_outside", "objectnav", 0.2857),
            // ImageNav, came to 0.5 m (inside its 1 m) and ran out of steps: stop_failure.
            failed(3, 12, "step_limit", "imagenav", 0.8571),
            // Stopped at 1.0 m: stop_too_far, nearer than episode 2, so listed first.
            failed(4, 10, "stopped_outside", "objectnav", 0.7143),
        ];
        let entries: Vec<Entry> = eps
            .iter()
            .map(|ep| {
                let f = crate::failures::classify(ep).unwrap();
                entry(ep, f, format!("rerun ep{}.rrd", ep.start.episode_id))
            })
            .collect();
        let dir = tempfile::tempdir().unwrap();
        let [md, _] = write_report(dir.path(), &entries, 9).unwrap();
        let md = std::fs::read_to_string(md).unwrap();
        assert!(md.contains("4 of 9 episodes failed."), "{md}");
        // The mode table, in the taxonomy's order.
        assert!(
            md.contains(
                "| [stop_failure](#stop_failure) | 1 |\n\
                 | [stop_too_far](#stop_too_far) | 2 |\n\
                 | [no_stop](#no_stop) | 1 |\n"
            ),
            "{md}"
        );
        let at = |t: &str| md.find(t).unwrap_or_else(|| panic!("no {t:?} in\n{md}"));
        // Each episode under its mode, with its numbers.
        let facts = [
            (
                "### synth/val/0 · episode 3 · image",
                "closest 0.50 m · SPL 0.000 · SoftSPL 0.857 · distance_to_goal 0.50 m · 12 steps \
                 · 1 collisions · start 3.50 m",
            ),
            (
                "### synth/val/0 · episode 4 · sofa",
                "closest 1.00 m · SPL 0.000 · SoftSPL 0.714 · distance_to_goal 1.00 m · 10 steps \
                 · 1 collisions · start 3.50 m",
            ),
            (
                "### synth/val/0 · episode 2 · sofa",
                "closest 2.50 m · SPL 0.000 · SoftSPL 0.286 · distance_to_goal 2.50 m · 4 steps \
                 · 1 collisions · start 3.50 m",
            ),
            (
                "### synth/val/0 · episode 1 · sofa",
                "closest 1.50 m · SPL 0.000 · SoftSPL 0.571 · distance_to_goal 1.50 m · 8 steps \
                 · 1 collisions · start 3.50 m",
            ),
        ];
        for (head, line) in facts {
            assert!(md.contains(&format!("{head}\n\n{line}\n")), "{head}: {md}");
        }
        // Sections in the taxonomy's order, episodes closest first within one.
        let order = [
            at("## stop_failure"),
            at("episode 3 ·"),
            at("## stop_too_far"),
            at("episode 4 ·"),
            at("episode 2 ·"),
            at("## no_stop"),
            at("episode 1 ·"),
        ];
        assert!(order.windows(2).all(|w| w[0] < w[1]), "{order:?}\n{md}");
        assert!(md.contains("```\nrerun ep4.rrd\n```"));
    }

    #[test]
    fn the_map_shows_the_trajectory_and_the_report_has_every_part() {
        let mut ep = zson_record::fixture::episode("synth/val/0", 3, 8);
        ep.outcome.success = 0.0;
        ep.outcome.outcome = Some(zson_sim::task::Outcome::StepLimit);
        // A 100 × 100 px map at 20 px/m: the fixture's path (x 1–3 m, z 2 m) lies on it.
        let blank = RgbImage::from_pixel(100, 100, Rgb([255, 255, 255]));
        let mut png = Vec::new();
        blank
            .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
            .unwrap();
        ep.start.map = Some(ImageData::Png {
            width: 100,
            height: 100,
            bytes: png,
        });
        let before = match ep.start.map.as_ref().unwrap() {
            ImageData::Png { bytes, .. } => image::load_from_memory(bytes).unwrap().to_rgb8(),
            _ => panic!("the fixture's map is a PNG"),
        };
        let map = trajectory_map(&ep).unwrap();
        let after = image::load_from_memory(&map).unwrap().to_rgb8();
        let red = after
            .pixels()
            .zip(before.pixels())
            .filter(|(a, b)| a != b && a.0 == [220, 30, 30])
            .count();
        assert!(red > 0, "no trajectory pixels drawn");
        let failure = crate::failures::classify(&ep).unwrap();
        let e = entry(&ep, failure, "rerun x.rrd".into());
        assert!(e.last_frame.is_some());
        let dir = tempfile::tempdir().unwrap();
        let [md, html] = write_report(dir.path(), &[e], 2).unwrap();
        let md = std::fs::read_to_string(md).unwrap();
        let html = std::fs::read_to_string(html).unwrap();
        assert!(
            md.contains("1 of 2 episodes failed") && md.contains("rerun x.rrd"),
            "{md}"
        );
        assert!(md.contains("img/synth_val_0_ep3_map.png"));
        assert!(dir.path().join("img/synth_val_0_ep3_map.png").is_file());
        assert!(
            html.contains("data:image/png;base64,") && html.contains("data:image/jpeg;base64,")
        );
        assert!(
            !html.contains("src=\"img/"),
            "the HTML must not depend on other files"
        );
    }
}
