//! Plots (plotters), each written as PNG and SVG: bars with 95% intervals (runs side by side),
//! stacked bars, a heatmap and histograms. Every chart has a title and labelled axes.

use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use crate::stats::Estimate;

/// A plot that could not be drawn or written.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {message}")]
pub struct PlotError {
    /// The file.
    pub path: PathBuf,
    /// What failed.
    pub message: String,
}

/// Grouped bars: one group per x label, one bar per run, each with its interval.
#[derive(Debug, Clone, PartialEq)]
pub struct Bars {
    /// Chart title.
    pub title: String,
    /// X axis description.
    pub x_label: String,
    /// Y axis description.
    pub y_label: String,
    /// The groups (x labels).
    pub groups: Vec<String>,
    /// (run, one estimate a group; None where the run has no episode of the group).
    pub series: Vec<(String, Vec<Option<Estimate>>)>,
    /// Upper end of the y axis (None: from the data).
    pub y_max: Option<f64>,
}

/// Stacked bars: one bar per group, a layer per part (failure modes by category).
#[derive(Debug, Clone, PartialEq)]
pub struct Stacked {
    /// Chart title.
    pub title: String,
    /// X axis description.
    pub x_label: String,
    /// Y axis description.
    pub y_label: String,
    /// The groups.
    pub groups: Vec<String>,
    /// (part, value a group).
    pub layers: Vec<(String, Vec<f64>)>,
}

/// A labelled square matrix drawn as coloured cells.
#[derive(Debug, Clone, PartialEq)]
pub struct Heatmap {
    /// Chart title.
    pub title: String,
    /// Row labels (drawn top to bottom).
    pub rows: Vec<String>,
    /// Column labels.
    pub columns: Vec<String>,
    /// Row-major values.
    pub values: Vec<Vec<f32>>,
    /// Y axis description.
    pub y_label: String,
    /// X axis description.
    pub x_label: String,
}

/// Histograms of runs side by side over shared bins.
#[derive(Debug, Clone, PartialEq)]
pub struct Histogram {
    /// Chart title.
    pub title: String,
    /// X axis description.
    pub x_label: String,
    /// Bin width.
    pub bin: f64,
    /// Upper end of the x axis.
    pub x_max: f64,
    /// (run, values).
    pub series: Vec<(String, Vec<f64>)>,
}

/// Line series over a shared x axis (training curves), each run its own colour.
#[derive(Debug, Clone, PartialEq)]
pub struct Lines {
    /// Chart title.
    pub title: String,
    /// X axis description.
    pub x_label: String,
    /// Y axis description.
    pub y_label: String,
    /// (run, points in x order).
    pub series: Vec<(String, Vec<(f64, f64)>)>,
}

const SIZE: (u32, u32) = (960, 600);

fn palette(i: usize) -> RGBColor {
    const P: [RGBColor; 10] = [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(214, 39, 40),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(127, 127, 127),
        RGBColor(188, 189, 34),
        RGBColor(23, 190, 207),
    ];
    P[i % P.len()]
}

/// Draws `f` into `<stem>.png` and `<stem>.svg`; returns both paths.
// The two closures' types name the backends' borrow of the file path, which a type alias
// cannot leave to inference.
#[allow(clippy::type_complexity)]
fn both(
    stem: &Path,
    f: &dyn Fn(&DrawingArea<BitMapBackend, Shift>) -> Result<(), String>,
    g: &dyn Fn(&DrawingArea<SVGBackend, Shift>) -> Result<(), String>,
) -> Result<Vec<PathBuf>, PlotError> {
    let png = stem.with_extension("png");
    let svg = stem.with_extension("svg");
    let err = |path: &Path, message: String| PlotError {
        path: path.to_path_buf(),
        message,
    };
    {
        let root = BitMapBackend::new(&png, SIZE).into_drawing_area();
        f(&root).map_err(|m| err(&png, m))?;
        root.present().map_err(|e| err(&png, e.to_string()))?;
    }
    {
        let root = SVGBackend::new(&svg, SIZE).into_drawing_area();
        g(&root).map_err(|m| err(&svg, m))?;
        root.present().map_err(|e| err(&svg, e.to_string()))?;
    }
    Ok(vec![png, svg])
}

fn group_label(groups: &[String], x: f64) -> String {
    let k = x.round();
    if (x - k).abs() < 1e-6 && k >= 0.0 && (k as usize) < groups.len() {
        groups[k as usize].clone()
    } else {
        String::new()
    }
}

type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// A chart with one slot per group along x (labels rotated when there are many) and 0–`top`
/// along y.
fn category_axes<'a, DB: DrawingBackend>(
    root: &'a DrawingArea<DB, Shift>,
    title: &str,
    groups: &[String],
    x_label: &str,
    y_label: &str,
    top: f64,
) -> Result<Chart<'a, DB>, String> {
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
    let n = groups.len().max(1);
    let mut chart = ChartBuilder::on(root)
        .caption(title, ("sans-serif", 24))
        .margin(16)
        .x_label_area_size(if n > 6 { 110 } else { 50 })
        .y_label_area_size(70)
        .build_cartesian_2d(-0.5f64..(n as f64 - 0.5), 0f64..top)
        .map_err(e)?;
    let label_style = if n > 6 {
        ("sans-serif", 14)
            .into_text_style(root)
            .transform(FontTransform::Rotate90)
    } else {
        ("sans-serif", 15).into_text_style(root)
    };
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(n)
        .x_label_formatter(&|x| group_label(groups, *x))
        .x_label_style(label_style)
        .x_desc(x_label)
        .y_desc(y_label)
        .draw()
        .map_err(e)?;
    Ok(chart)
}

/// The series legend, top right.
fn legend<'a, DB: DrawingBackend + 'a>(chart: &mut Chart<'a, DB>) -> Result<(), String> {
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(|x| x.to_string())
}

fn draw_bars<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, b: &Bars) -> Result<(), String> {
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
    root.fill(&WHITE).map_err(e)?;
    let top = b.y_max.unwrap_or_else(|| {
        b.series
            .iter()
            .flat_map(|(_, v)| v.iter().flatten())
            .map(|est| est.hi.max(est.mean))
            .filter(|v| v.is_finite())
            .fold(0.0, f64::max)
            * 1.1
    });
    let top = if top > 0.0 { top } else { 1.0 };
    let mut chart = category_axes(root, &b.title, &b.groups, &b.x_label, &b.y_label, top)?;
    let runs = b.series.len().max(1);
    let width = 0.8 / runs as f64;
    for (r, (run, values)) in b.series.iter().enumerate() {
        let color = palette(r);
        let x0 = |g: usize| g as f64 - 0.4 + width * r as f64;
        chart
            .draw_series(values.iter().enumerate().filter_map(|(g, v)| {
                let v = (*v)?;
                v.mean.is_finite().then(|| {
                    Rectangle::new(
                        [(x0(g) + 0.05 * width, 0.0), (x0(g) + 0.95 * width, v.mean)],
                        color.filled(),
                    )
                })
            }))
            .map_err(e)?
            .label(run.clone())
            .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 12, y + 6)], color.filled()));
        chart
            .draw_series(values.iter().enumerate().filter_map(|(g, v)| {
                let v = (*v)?;
                (v.lo.is_finite() && v.hi.is_finite()).then(|| {
                    ErrorBar::new_vertical(
                        x0(g) + 0.5 * width,
                        v.lo,
                        v.mean,
                        v.hi,
                        BLACK.stroke_width(2),
                        8,
                    )
                })
            }))
            .map_err(e)?;
    }
    legend(&mut chart)
}

/// Grouped bars with intervals, to `<stem>.png` and `<stem>.svg`.
pub fn bars(stem: &Path, b: &Bars) -> Result<Vec<PathBuf>, PlotError> {
    both(stem, &|r| draw_bars(r, b), &|r| draw_bars(r, b))
}

fn draw_stacked<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    s: &Stacked,
) -> Result<(), String> {
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
    root.fill(&WHITE).map_err(e)?;
    let totals: Vec<f64> = (0..s.groups.len())
        .map(|g| s.layers.iter().map(|(_, v)| v[g]).sum())
        .collect();
    let top = totals.iter().copied().fold(0.0, f64::max).max(1.0) * 1.1;
    let mut chart = category_axes(root, &s.title, &s.groups, &s.x_label, &s.y_label, top)?;
    let mut base = vec![0f64; s.groups.len()];
    for (k, (name, values)) in s.layers.iter().enumerate() {
        let color = palette(k);
        let rects: Vec<_> = values
            .iter()
            .enumerate()
            .map(|(g, v)| {
                let r = Rectangle::new(
                    [(g as f64 - 0.35, base[g]), (g as f64 + 0.35, base[g] + v)],
                    color.filled(),
                );
                base[g] += v;
                r
            })
            .collect();
        chart
            .draw_series(rects)
            .map_err(e)?
            .label(name.clone())
            .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 12, y + 6)], color.filled()));
    }
    legend(&mut chart)
}

/// Stacked bars, to `<stem>.png` and `<stem>.svg`.
pub fn stacked(stem: &Path, s: &Stacked) -> Result<Vec<PathBuf>, PlotError> {
    both(stem, &|r| draw_stacked(r, s), &|r| draw_stacked(r, s))
}

/// White (low) to dark blue (high).
fn shade(t: f64) -> RGBColor {
    let t = t.clamp(0.0, 1.0);
    let lerp = |a: f64, b: f64| (a + (b - a) * t).round() as u8;
    RGBColor(lerp(247.0, 8.0), lerp(251.0, 48.0), lerp(255.0, 107.0))
}

fn draw_heatmap<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    h: &Heatmap,
) -> Result<(), String> {
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
    root.fill(&WHITE).map_err(e)?;
    let (nr, nc) = (h.rows.len().max(1), h.columns.len().max(1));
    let all: Vec<f32> = h
        .values
        .iter()
        .flatten()
        .copied()
        .filter(|v| v.is_finite())
        .collect();
    let lo = all.iter().copied().fold(f32::INFINITY, f32::min) as f64;
    let hi = all.iter().copied().fold(f32::NEG_INFINITY, f32::max) as f64;
    let span = if hi > lo { hi - lo } else { 1.0 };
    let mut chart = ChartBuilder::on(root)
        .caption(&h.title, ("sans-serif", 22))
        .margin(16)
        .x_label_area_size(120)
        .y_label_area_size(140)
        .build_cartesian_2d(-0.5f64..(nc as f64 - 0.5), -0.5f64..(nr as f64 - 0.5))
        .map_err(e)?;
    // Row 0 at the top: y counts down from the last row.
    let rows_top: Vec<String> = h.rows.iter().rev().cloned().collect();
    chart
        .configure_mesh()
        .disable_mesh()
        .x_labels(nc)
        .y_labels(nr)
        .x_label_formatter(&|x| group_label(&h.columns, *x))
        .y_label_formatter(&|y| group_label(&rows_top, *y))
        .x_label_style(
            ("sans-serif", 13)
                .into_text_style(root)
                .transform(FontTransform::Rotate90),
        )
        .y_label_style(("sans-serif", 13))
        .x_desc(&h.x_label)
        .y_desc(&h.y_label)
        .draw()
        .map_err(e)?;
    chart
        .draw_series(h.values.iter().enumerate().flat_map(|(r, row)| {
            let y = (nr - 1 - r) as f64;
            row.iter().enumerate().map(move |(c, v)| {
                let t = (*v as f64 - lo) / span;
                Rectangle::new(
                    [(c as f64 - 0.5, y - 0.5), (c as f64 + 0.5, y + 0.5)],
                    shade(t).filled(),
                )
            })
        }))
        .map_err(e)?;
    // Values in the cells when they fit.
    if nc <= 12 {
        chart
            .draw_series(h.values.iter().enumerate().flat_map(|(r, row)| {
                let y = (nr - 1 - r) as f64;
                row.iter().enumerate().map(move |(c, v)| {
                    let t = (*v as f64 - lo) / span;
                    let color = if t > 0.55 { WHITE } else { BLACK };
                    Text::new(
                        format!("{v:.2}"),
                        (c as f64 - 0.3, y + 0.15),
                        ("sans-serif", 12).into_font().color(&color),
                    )
                })
            }))
            .map_err(e)?;
    }
    root.draw(&Text::new(
        format!("cosine from {lo:.2} (white) to {hi:.2} (dark blue)"),
        (20, SIZE.1 as i32 - 24),
        ("sans-serif", 14),
    ))
    .map_err(e)?;
    Ok(())
}

/// A heatmap, to `<stem>.png` and `<stem>.svg`.
pub fn heatmap(stem: &Path, h: &Heatmap) -> Result<Vec<PathBuf>, PlotError> {
    both(stem, &|r| draw_heatmap(r, h), &|r| draw_heatmap(r, h))
}

fn draw_histogram<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    h: &Histogram,
) -> Result<(), String> {
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
    root.fill(&WHITE).map_err(e)?;
    let bins = (h.x_max / h.bin).ceil().max(1.0) as usize;
    let counts: Vec<Vec<usize>> = h
        .series
        .iter()
        .map(|(_, vs)| {
            let mut c = vec![0usize; bins];
            for v in vs.iter().filter(|v| v.is_finite()) {
                c[((v / h.bin) as usize).min(bins - 1)] += 1;
            }
            c
        })
        .collect();
    let top = counts.iter().flatten().copied().max().unwrap_or(1).max(1) as f64 * 1.1;
    let mut chart = ChartBuilder::on(root)
        .caption(&h.title, ("sans-serif", 24))
        .margin(16)
        .x_label_area_size(50)
        .y_label_area_size(70)
        .build_cartesian_2d(0f64..h.x_max, 0f64..top)
        .map_err(e)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_desc(&h.x_label)
        .y_desc("episodes")
        .draw()
        .map_err(e)?;
    let runs = h.series.len().max(1) as f64;
    for (r, ((run, _), c)) in h.series.iter().zip(&counts).enumerate() {
        let color = palette(r);
        let w = h.bin / runs;
        chart
            .draw_series(c.iter().enumerate().map(|(b, &k)| {
                let x = b as f64 * h.bin + w * r as f64;
                Rectangle::new([(x, 0.0), (x + 0.9 * w, k as f64)], color.filled())
            }))
            .map_err(e)?
            .label(run.clone())
            .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 12, y + 6)], color.filled()));
    }
    legend(&mut chart)
}

/// Histograms, to `<stem>.png` and `<stem>.svg`.
pub fn histogram(stem: &Path, h: &Histogram) -> Result<Vec<PathBuf>, PlotError> {
    both(stem, &|r| draw_histogram(r, h), &|r| draw_histogram(r, h))
}

fn draw_lines<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, l: &Lines) -> Result<(), String> {
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
    root.fill(&WHITE).map_err(e)?;
    let points = || {
        l.series
            .iter()
            .flat_map(|(_, p)| p.iter())
            .filter(|p| p.1.is_finite())
    };
    let x_max = points().map(|p| p.0).fold(0f64, f64::max).max(1.0);
    let (lo, hi) = points().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
        (a.min(p.1), b.max(p.1))
    });
    let (lo, hi) = if lo.is_finite() { (lo, hi) } else { (0.0, 1.0) };
    let pad = ((hi - lo) * 0.05).max(1e-3);
    let mut chart = ChartBuilder::on(root)
        .caption(&l.title, ("sans-serif", 24))
        .margin(16)
        .x_label_area_size(50)
        .y_label_area_size(70)
        .build_cartesian_2d(0f64..x_max, (lo - pad)..(hi + pad))
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc(&l.x_label)
        .y_desc(&l.y_label)
        .x_label_formatter(&|x| format!("{x:.0}"))
        .draw()
        .map_err(e)?;
    for (r, (run, pts)) in l.series.iter().enumerate() {
        let color = palette(r);
        chart
            .draw_series(LineSeries::new(
                pts.iter().copied().filter(|p| p.1.is_finite()),
                color.stroke_width(2),
            ))
            .map_err(e)?
            .label(run.clone())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 14, y)], color.stroke_width(2))
            });
    }
    legend(&mut chart)
}

/// Line series, to `<stem>.png` and `<stem>.svg`.
pub fn lines(stem: &Path, l: &Lines) -> Result<Vec<PathBuf>, PlotError> {
    both(stem, &|r| draw_lines(r, l), &|r| draw_lines(r, l))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn est(m: f64) -> Option<Estimate> {
        Some(Estimate {
            mean: m,
            lo: m - 0.1,
            hi: m + 0.1,
            n: 5,
        })
    }

    /// Success by category of two runs: run a 0.5 for bed and nothing for chair, run b 0.2 and
    /// 0.7, each ±0.1.
    fn two_runs() -> Bars {
        Bars {
            title: "SR by category".into(),
            x_label: "goal category".into(),
            y_label: "success rate".into(),
            groups: vec!["bed".into(), "chair".into()],
            series: vec![
                ("run a".into(), vec![est(0.5), None]),
                ("run b".into(), vec![est(0.2), est(0.7)]),
            ],
            y_max: Some(1.0),
        }
    }

    /// A 2 × 2 text × image heatmap: 0.3 and 0.28 on the diagonal, 0.1 and 0.05 off it.
    fn two_by_two() -> Heatmap {
        Heatmap {
            title: "text × image".into(),
            rows: vec!["a".into(), "b".into()],
            columns: vec!["a".into(), "b".into()],
            values: vec![vec![0.3, 0.1], vec![0.05, 0.28]],
            y_label: "text".into(),
            x_label: "images".into(),
        }
    }

    /// The chart's values as `scripts/read_plot.py` reads them back out of the SVG (Python's
    /// XML parser and the axes' tick labels: nothing of this module).
    fn read_back(svg: &Path) -> serde_json::Value {
        let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../../scripts/read_plot.py");
        let o = std::process::Command::new("python3")
            .arg(script)
            .arg(svg)
            .output()
            .expect("python3 runs");
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        serde_json::from_slice(&o.stdout).unwrap()
    }

    /// (group, bottom, top) of the bars filled with `fill`, in drawing order.
    fn bars_of(v: &serde_json::Value, fill: &str) -> Vec<(String, f64, f64)> {
        v["bars"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|b| b["fill"] == fill)
            .map(|b| {
                (
                    b["group"].as_str().unwrap_or("").to_string(),
                    b["bottom"].as_f64().unwrap(),
                    b["top"].as_f64().unwrap(),
                )
            })
            .collect()
    }

    /// One pixel of a 600-pixel-high chart is under 0.005 of a unit axis.
    fn near(got: f64, want: f64, unit: f64) -> bool {
        (got - want).abs() <= 0.005 * unit
    }

    #[test]
    fn the_values_drawn_read_back_from_the_svg() {
        let dir = tempfile::tempdir().unwrap();
        // Bars: run a 0.5 for bed and nothing for chair; run b 0.2 and 0.7.
        let b = two_runs();
        bars(&dir.path().join("sr"), &b).unwrap();
        let v = read_back(&dir.path().join("sr.svg"));
        let a = bars_of(&v, "#1F77B4");
        assert_eq!(a.len(), 1, "{a:?}");
        assert!(
            a[0].0 == "bed" && near(a[0].1, 0.0, 1.0) && near(a[0].2, 0.5, 1.0),
            "{a:?}"
        );
        let r = bars_of(&v, "#FF7F0E");
        assert_eq!(r.len(), 2, "{r:?}");
        assert!(r[0].0 == "bed" && near(r[0].2, 0.2, 1.0), "{r:?}");
        assert!(r[1].0 == "chair" && near(r[1].2, 0.7, 1.0), "{r:?}");

        // Stacked: exploration 2 and 1, stuck 1 and 3 on top of it.
        stacked(
            &dir.path().join("modes"),
            &Stacked {
                title: "modes".into(),
                x_label: "category".into(),
                y_label: "failed episodes".into(),
                groups: vec!["bed".into(), "chair".into()],
                layers: vec![
                    ("exploration".into(), vec![2.0, 1.0]),
                    ("stuck".into(), vec![1.0, 3.0]),
                ],
            },
        )
        .unwrap();
        let v = read_back(&dir.path().join("modes.svg"));
        // The axis runs to 4 × 1.1.
        let unit = 4.4;
        let e = bars_of(&v, "#1F77B4");
        let s = bars_of(&v, "#FF7F0E");
        assert_eq!((e.len(), s.len()), (2, 2), "{e:?} {s:?}");
        for ((g, lo, hi), (wg, wlo, whi)) in e.iter().chain(&s).zip([
            ("bed", 0.0, 2.0),
            ("chair", 0.0, 1.0),
            ("bed", 2.0, 3.0),
            ("chair", 1.0, 4.0),
        ]) {
            assert!(
                g == wg && near(*lo, wlo, unit) && near(*hi, whi, unit),
                "{e:?} {s:?}"
            );
        }

        // A histogram of six lengths in 25-step bins: 1 in [0, 25), 2 in [25, 50), 3 in the last.
        histogram(
            &dir.path().join("len"),
            &Histogram {
                title: "episode length".into(),
                x_label: "steps".into(),
                bin: 25.0,
                x_max: 500.0,
                series: vec![("r".into(), vec![10.0, 30.0, 40.0, 499.0, 499.0, 499.0])],
            },
        )
        .unwrap();
        let v = read_back(&dir.path().join("len.svg"));
        let drawn: Vec<(f64, f64)> = v["bars"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|b| b["fill"] == "#1F77B4" && b["top"].as_f64().unwrap() > 0.05)
            .map(|b| (b["x0"].as_f64().unwrap(), b["top"].as_f64().unwrap()))
            .collect();
        assert_eq!(drawn.len(), 3, "{drawn:?}");
        // x within a pixel of 500 steps over ~850 pixels; counts on a 3.3-high axis.
        for ((x, n), (wx, wn)) in drawn.iter().zip([(0.0, 1.0), (25.0, 2.0), (475.0, 3.0)]) {
            assert!((x - wx).abs() < 1.5 && near(*n, wn, 3.3), "{drawn:?}");
        }

        // A heatmap: its cells say their values, the highest darkest.
        heatmap(&dir.path().join("heat"), &two_by_two()).unwrap();
        let v = read_back(&dir.path().join("heat.svg"));
        let texts: Vec<&str> = v["texts"]
            .as_array()
            .unwrap()
            .iter()
            .filter_map(|t| t.as_str())
            .collect();
        for t in [
            "0.30",
            "0.10",
            "0.05",
            "0.28",
            "cosine from 0.05 (white) to 0.30 (dark blue)",
        ] {
            assert!(texts.contains(&t), "{t} not in {texts:?}");
        }
        let fills: Vec<&str> = v["bars"]
            .as_array()
            .unwrap()
            .iter()
            .filter_map(|b| b["fill"].as_str())
            .collect();
        // Cells row by row from the top: 0.3 darkest (#08306B), 0.05 white (#F7FBFF).
        assert_eq!(fills.len(), 4, "{fills:?}");
        assert_eq!((fills[0], fills[2]), ("#08306B", "#F7FBFF"), "{fills:?}");

        // Lines: the points drawn, in axis units.
        lines(
            &dir.path().join("curve"),
            &Lines {
                title: "success while training".into(),
                x_label: "environment steps".into(),
                y_label: "success".into(),
                series: vec![(
                    "stage a".into(),
                    vec![(0.0, 0.1), (1024.0, 0.4), (2048.0, 0.3)],
                )],
            },
        )
        .unwrap();
        let v = read_back(&dir.path().join("curve.svg"));
        let pts = v["lines"][0]["points"].as_array().unwrap();
        assert_eq!(pts.len(), 3, "{v}");
        for (p, (x, y)) in pts.iter().zip([(0.0, 0.1), (1024.0, 0.4), (2048.0, 0.3)]) {
            let (gx, gy) = (p[0].as_f64().unwrap(), p[1].as_f64().unwrap());
            assert!((gx - x).abs() < 5.0 && (gy - y).abs() < 0.003, "{pts:?}");
        }
    }

    #[test]
    fn every_chart_writes_a_png_and_an_svg_with_its_labels() {
        let dir = tempfile::tempdir().unwrap();
        let b = two_runs();
        let files = bars(&dir.path().join("sr"), &b).unwrap();
        assert_eq!(files.len(), 2);
        let svg = std::fs::read_to_string(&files[1]).unwrap();
        for t in [
            "SR by category",
            "goal category",
            "success rate",
            "bed",
            "chair",
            "run b",
        ] {
            assert!(svg.contains(t), "the SVG lacks {t}");
        }
        let png = image::open(&files[0]).unwrap();
        assert_eq!((png.width(), png.height()), SIZE);
        stacked(
            &dir.path().join("modes"),
            &Stacked {
                title: "modes".into(),
                x_label: "category".into(),
                y_label: "failed episodes".into(),
                groups: vec!["bed".into()],
                layers: vec![
                    ("exploration".into(), vec![2.0]),
                    ("stuck".into(), vec![1.0]),
                ],
            },
        )
        .unwrap();
        heatmap(&dir.path().join("heat"), &two_by_two()).unwrap();
        histogram(
            &dir.path().join("len"),
            &Histogram {
                title: "episode length".into(),
                x_label: "steps".into(),
                bin: 25.0,
                x_max: 500.0,
                series: vec![("r".into(), vec![10.0, 30.0, 499.0])],
            },
        )
        .unwrap();
        lines(
            &dir.path().join("curve"),
            &Lines {
                title: "success while training".into(),
                x_label: "environment steps".into(),
                y_label: "success".into(),
                series: vec![
                    ("stage a".into(), vec![(0.0, 0.1), (1024.0, 0.4)]),
                    ("stage b".into(), vec![(0.0, 0.3), (2048.0, f64::NAN)]),
                ],
            },
        )
        .unwrap();
        let svg = std::fs::read_to_string(dir.path().join("curve.svg")).unwrap();
        assert!(svg.contains("stage b") && svg.contains("environment steps"));
        for f in ["modes.svg", "heat.png", "len.svg", "curve.png"] {
            assert!(dir.path().join(f).is_file(), "{f}");
        }
    }
}
