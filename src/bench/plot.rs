//! Plots of a bench summary, as PNG and SVG (plotters): success rate, average steps,
//! communications, policy step time, normalised success rate r' and SoC / lower bound,
//! against FOV and against agent count, one set per map — the thesis's Figures 2.2–2.6.
//!
//! Text is drawn with DejaVu Sans embedded in the binary (the `dejavu` crate, through
//! plotters' pure-Rust `ab_glyph` renderer), so plotting needs no system fonts or
//! fontconfig; SVG files name the `sans-serif` family and the viewer draws their text.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use panofleet_engine::io::write_atomic;
use panofleet_systems::metrics::GroupSummary;
use plotters::coord::Shift;
use plotters::prelude::*;

use super::BenchError;

const WIDTH: u32 = 960;
const HEIGHT: u32 = 540;
const LEGEND_WIDTH: u32 = 250;
const FONT: &str = "sans-serif";

/// One plotted quantity.
struct Metric {
    file: &'static str,
    title: &'static str,
    axis: &'static str,
    value: fn(&GroupSummary) -> Option<f64>,
    unit_interval: bool,
}

const METRICS: &[Metric] = &[
    Metric {
        file: "success_rate",
        title: "Success rate",
        axis: "fraction of agents on their goals",
        value: |r| Some(r.success_rate),
        unit_interval: true,
    },
    Metric {
        file: "average_steps",
        title: "Average steps",
        axis: "steps per episode",
        value: |r| Some(r.mean_steps),
        unit_interval: false,
    },
    Metric {
        file: "communications",
        title: "Number of communications",
        axis: "request-reply pairs per episode",
        value: |r| Some(r.mean_comm_pairs),
        unit_interval: false,
    },
    Metric {
        file: "step_time",
        title: "Policy step time",
        axis: "µs per tick",
        value: |r| Some(r.mean_step_time_us),
        unit_interval: false,
    },
    Metric {
        file: "normalized_success_rate",
        title: "Normalised success rate r' = r / t̄",
        axis: "r'",
        value: |r| Some(r.normalized_success_rate),
        unit_interval: true,
    },
    Metric {
        file: "soc_ratio",
        title: "Sum of costs / lower bound (solved episodes)",
        axis: "SoC / LB",
        value: |r| r.soc_ratio,
        unit_interval: false,
    },
];

/// A chart: categories along x, one line per series.
struct Chart {
    title: String,
    x_axis: &'static str,
    y_axis: &'static str,
    categories: Vec<String>,
    series: Vec<(String, Vec<(usize, f64)>)>,
    unit_interval: bool,
}

/// Line colours: ten well-separated hues (the common "category 10" set), then plotters'
/// 99-colour palette.
fn series_color(i: usize) -> RGBAColor {
    const CATEGORY10: [(u8, u8, u8); 10] = [
        (0x1f, 0x77, 0xb4),
        (0xff, 0x7f, 0x0e),
        (0x2c, 0xa0, 0x2c),
        (0xd6, 0x27, 0x28),
        (0x94, 0x67, 0xbd),
        (0x8c, 0x56, 0x4b),
        (0xe3, 0x77, 0xc2),
        (0x7f, 0x7f, 0x7f),
        (0xbc, 0xbd, 0x22),
        (0x17, 0xbe, 0xcf),
    ];
    match CATEGORY10.get(i) {
        Some(&(r, g, b)) => RGBColor(r, g, b).to_rgba(),
        None => Palette99::pick(i).to_rgba(),
    }
}

fn ensure_font() -> Result<(), String> {
    static REGISTERED: OnceLock<Result<(), String>> = OnceLock::new();
    REGISTERED
        .get_or_init(|| {
            plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular())
                .map_err(|_| "the embedded DejaVu Sans font could not be loaded".to_string())
        })
        .clone()
}

fn draw<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, c: &Chart) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(e)?;
    let (plot, legend) = root.split_horizontally(WIDTH - LEGEND_WIDTH);
    let max = c
        .series
        .iter()
        .flat_map(|(_, p)| p.iter().map(|(_, v)| *v))
        .fold(0.0f64, f64::max);
    let y_max = if c.unit_interval {
        1.05f64.max(max * 1.05)
    } else if max > 0.0 {
        max * 1.1
    } else {
        1.0
    };
    let k = c.categories.len() as i32;
    let mut chart = ChartBuilder::on(&plot)
        .caption(&c.title, (FONT, 22))
        .margin(14)
        .x_label_area_size(50)
        .y_label_area_size(76)
        .build_cartesian_2d(-0.5..k as f64 - 0.5, 0.0..y_max)
        .map_err(e)?;
    let label = |x: &f64| {
        let i = x.round();
        if (x - i).abs() < 1e-6 && i >= 0.0 {
            c.categories.get(i as usize).cloned().unwrap_or_default()
        } else {
            String::new()
        }
    };
    chart
        .configure_mesh()
        .disable_x_mesh()
        .light_line_style(WHITE)
        .x_labels(c.categories.len())
        .x_label_formatter(&label)
        .x_desc(c.x_axis)
        .y_desc(c.y_axis)
        .label_style((FONT, 15))
        .axis_desc_style((FONT, 16))
        .draw()
        .map_err(e)?;
    for (i, (name, points)) in c.series.iter().enumerate() {
        let color = series_color(i);
        let data: Vec<(f64, f64)> = points.iter().map(|(x, y)| (*x as f64, *y)).collect();
        chart
            .draw_series(LineSeries::new(data.clone(), color.stroke_width(2)))
            .map_err(e)?;
        chart
            .draw_series(data.iter().map(|p| Circle::new(*p, 4, color.filled())))
            .map_err(e)?;
        let y = 60 + 24 * i as i32;
        legend
            .draw(&PathElement::new(
                vec![(8, y), (36, y)],
                color.stroke_width(2),
            ))
            .map_err(e)?;
        legend
            .draw(&Circle::new((22, y), 4, color.filled()))
            .map_err(e)?;
        legend
            .draw(&Text::new(name.clone(), (44, y - 8), (FONT, 14)))
            .map_err(e)?;
    }
    root.present().map_err(e)?;
    Ok(())
}

fn render(c: &Chart, stem: &Path) -> Result<Vec<PathBuf>, BenchError> {
    let png_path = stem.with_extension("png");
    let svg_path = stem.with_extension("svg");
    let plot_error = |path: &Path, message: String| BenchError::Plot {
        path: path.to_path_buf(),
        message,
    };
    let mut buffer = vec![0u8; (WIDTH * HEIGHT * 3) as usize];
    draw(
        BitMapBackend::with_buffer(&mut buffer, (WIDTH, HEIGHT)).into_drawing_area(),
        c,
    )
    .map_err(|m| plot_error(&png_path, m))?;
    let image = image::RgbImage::from_raw(WIDTH, HEIGHT, buffer).expect("buffer size matches");
    let mut png = Vec::new();
    image
        .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .map_err(|err| plot_error(&png_path, err.to_string()))?;
    let mut svg = String::new();
    draw(
        SVGBackend::with_string(&mut svg, (WIDTH, HEIGHT)).into_drawing_area(),
        c,
    )
    .map_err(|m| plot_error(&svg_path, m))?;
    for (path, bytes) in [(&png_path, png.as_slice()), (&svg_path, svg.as_bytes())] {
        write_atomic(path, |w| w.write_all(bytes)).map_err(|source| BenchError::Write {
            path: path.clone(),
            source,
        })?;
    }
    Ok(vec![png_path, svg_path])
}

/// A file-name-safe form of a map label.
fn file_safe(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '.' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// What a chart puts along x; the other of FOV and agent count tells the lines apart.
#[derive(Clone, Copy, PartialEq)]
enum Axis {
    Fov,
    Agents,
}

impl Axis {
    fn of(self, r: &GroupSummary) -> u64 {
        match self {
            Axis::Fov => r.fov as u64,
            Axis::Agents => r.agents as u64,
        }
    }

    fn other(self) -> Axis {
        match self {
            Axis::Fov => Axis::Agents,
            Axis::Agents => Axis::Fov,
        }
    }

    fn label(self, v: u64) -> String {
        match self {
            Axis::Fov => format!("{v}×{v}"),
            Axis::Agents => v.to_string(),
        }
    }

    fn series_name(self, v: u64) -> String {
        match self {
            Axis::Fov => format!("FOV {v}×{v}"),
            Axis::Agents => format!("{v} agents"),
        }
    }
}

/// The chart of metric `m` against `axis` for the rows of one map; `None` when the rows hold
/// fewer than two values along the axis or no value of the metric.
fn chart(m: &Metric, map: &str, rows: &[&GroupSummary], axis: Axis) -> Option<Chart> {
    let values = |a: Axis| -> Vec<u64> {
        rows.iter()
            .map(|r| a.of(r))
            .collect::<BTreeSet<_>>()
            .into_iter()
            .collect()
    };
    let (xs, lines) = (values(axis), values(axis.other()));
    if xs.len() < 2 {
        return None;
    }
    let policies: BTreeSet<&str> = rows.iter().map(|r| r.policy.as_str()).collect();
    let mut series = Vec::new();
    for p in &policies {
        for &line in &lines {
            let points: Vec<(usize, f64)> = xs
                .iter()
                .enumerate()
                .filter_map(|(i, &x)| {
                    rows.iter()
                        .find(|r| r.policy == *p && axis.of(r) == x && axis.other().of(r) == line)
                        .and_then(|r| (m.value)(r))
                        .map(|v| (i, v))
                })
                .collect();
            if points.is_empty() {
                continue;
            }
            let name = match (policies.len() > 1, lines.len() > 1) {
                (true, true) => format!("{p}, {}", axis.other().series_name(line)),
                (true, false) => p.to_string(),
                (false, _) => axis.other().series_name(line),
            };
            series.push((name, points));
        }
    }
    (!series.is_empty()).then(|| Chart {
        title: match axis {
            Axis::Fov => format!("{} vs FOV, {map}", m.title),
            Axis::Agents => format!("{} vs agents, {map}", m.title),
        },
        x_axis: match axis {
            Axis::Fov => "field of view",
            Axis::Agents => "number of agents",
        },
        y_axis: m.axis,
        categories: xs.iter().map(|&x| axis.label(x)).collect(),
        series,
        unit_interval: m.unit_interval,
    })
}

/// Draws every plot of `rows` under `dir/<map>/`: `<metric>_vs_fov` when the rows hold two
/// or more FOVs, `<metric>_vs_agents` when they hold two or more agent counts. Returns the
/// files written.
pub fn write_plots(rows: &[GroupSummary], dir: &Path) -> Result<Vec<PathBuf>, BenchError> {
    ensure_font().map_err(|message| BenchError::Plot {
        path: dir.to_path_buf(),
        message,
    })?;
    let mut written = Vec::new();
    let maps: BTreeSet<&str> = rows.iter().map(|r| r.map.as_str()).collect();
    for map in maps {
        let rows: Vec<&GroupSummary> = rows.iter().filter(|r| r.map == map).collect();
        for m in METRICS {
            for (axis, suffix) in [(Axis::Fov, "vs_fov"), (Axis::Agents, "vs_agents")] {
                if let Some(c) = chart(m, map, &rows, axis) {
                    let stem = dir
                        .join(file_safe(map))
                        .join(format!("{}_{suffix}", m.file));
                    written.extend(render(&c, &stem)?);
                }
            }
        }
    }
    Ok(written)
}
