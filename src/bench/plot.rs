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

/// Width of the plot area; the legend beside it is as wide as its longest label needs.
const PLOT_WIDTH: u32 = 710;
const MIN_HEIGHT: u32 = 540;
const MIN_LEGEND_WIDTH: u32 = 250;
/// Legend rows: the first at this y, one every `LEGEND_ROW` pixels.
const LEGEND_TOP: u32 = 60;
const LEGEND_ROW: u32 = 24;
/// Where a legend label starts, and an upper bound on the advance of one character of the
/// 14-px sans-serif legend font.
const LEGEND_TEXT_X: u32 = 44;
const LEGEND_CHAR_WIDTH: u32 = 8;
/// The embedded font's family name (also used by the studies' charts, src/study/plot.rs).
pub(crate) const FONT: &str = "sans-serif";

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
pub(crate) fn series_color(i: usize) -> RGBAColor {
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

/// Registers the embedded DejaVu Sans once per process.
pub(crate) fn ensure_font() -> Result<(), String> {
    static REGISTERED: OnceLock<Result<(), String>> = OnceLock::new();
    REGISTERED
        .get_or_init(|| {
            plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular())
                .map_err(|_| "the embedded DejaVu Sans font could not be loaded".to_string())
        })
        .clone()
}

/// The picture's size: the legend wide enough for the longest series name and the picture
/// tall enough for every legend row (a sweep with many policies has many lines).
struct Canvas {
    width: u32,
    height: u32,
}

impl Canvas {
    fn of(c: &Chart) -> Canvas {
        let longest = c
            .series
            .iter()
            .map(|(name, _)| name.chars().count() as u32)
            .max()
            .unwrap_or(0);
        let legend = MIN_LEGEND_WIDTH.max(LEGEND_TEXT_X + LEGEND_CHAR_WIDTH * longest + 12);
        let rows = LEGEND_TOP + LEGEND_ROW * c.series.len() as u32 + 12;
        Canvas {
            width: PLOT_WIDTH + legend,
            height: MIN_HEIGHT.max(rows),
        }
    }
}

fn draw<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, c: &Chart) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(e)?;
    let (plot, legend) = root.split_horizontally(PLOT_WIDTH);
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
        let y = (LEGEND_TOP + LEGEND_ROW * i as u32) as i32;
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
            .draw(&Text::new(
                name.clone(),
                (LEGEND_TEXT_X as i32, y - 8),
                (FONT, 14),
            ))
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
    let Canvas { width, height } = Canvas::of(c);
    let mut buffer = vec![0u8; (width * height * 3) as usize];
    draw(
        BitMapBackend::with_buffer(&mut buffer, (width, height)).into_drawing_area(),
        c,
    )
    .map_err(|m| plot_error(&png_path, m))?;
    let image = image::RgbImage::from_raw(width, height, buffer).expect("buffer size matches");
    let mut png = Vec::new();
    image
        .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .map_err(|err| plot_error(&png_path, err.to_string()))?;
    let mut svg = String::new();
    draw(
        SVGBackend::with_string(&mut svg, (width, height)).into_drawing_area(),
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

#[cfg(test)]
mod tests {
    use super::*;

    fn chart(names: &[&str]) -> Chart {
        Chart {
            title: "t".into(),
            x_axis: "x",
            y_axis: "y",
            categories: vec!["3×3".into()],
            series: names
                .iter()
                .map(|n| (n.to_string(), vec![(0, 0.5)]))
                .collect(),
            unit_interval: true,
        }
    }

    #[test]
    fn the_legend_is_as_wide_and_tall_as_its_labels_need() {
        let small = Canvas::of(&chart(&["Dcc(), 4 agents"]));
        assert_eq!(
            (small.width, small.height),
            (PLOT_WIDTH + MIN_LEGEND_WIDTH, MIN_HEIGHT)
        );
        let long = "Dcc(communication: Broadcast), 16 agents";
        let names: Vec<&str> = std::iter::repeat_n(long, 24).collect();
        let big = Canvas::of(&chart(&names));
        let label_end = LEGEND_TEXT_X + LEGEND_CHAR_WIDTH * long.chars().count() as u32;
        assert!(big.width >= PLOT_WIDTH + label_end, "{}", big.width);
        assert!(
            big.height >= LEGEND_TOP + LEGEND_ROW * 23 + 12,
            "{}",
            big.height
        );
    }
}
