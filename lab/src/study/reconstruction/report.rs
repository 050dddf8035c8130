//! The reconstruction study's document: the template (`template.md`, the prose) filled with
//! the curves, tables and plots of the fused subsets.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::path::Path;

use panofleet_capture::spec::ScanSpec;
use panofleet_engine::io::write_atomic;

use super::{Captured, Depth, Fusion, Images, StudyError, StudyOptions, file_error, thesis};
use crate::plot::line_chart::{LineChart, Series, write_line_chart};
use crate::study::template::fill;

/// The study's document (docs/reconstruction-study.md is one).
const TEMPLATE: &str = include_str!("template.md");

pub(super) fn curve(
    results: &[Fusion],
    images: Images,
    depth: Depth,
    value: fn(&Fusion) -> f64,
) -> Vec<(f64, f64, f64, f64)> {
    let mut by_n: BTreeMap<usize, Vec<f64>> = BTreeMap::new();
    for r in results
        .iter()
        .filter(|r| r.images == images && r.depth == depth)
    {
        by_n.entry(r.frames).or_default().push(value(r));
    }
    by_n.into_iter()
        .map(|(n, v)| {
            let mean = v.iter().sum::<f64>() / v.len() as f64;
            let (lo, hi) = v
                .iter()
                .fold((f64::MAX, f64::MIN), |(a, b), x| (a.min(*x), b.max(*x)));
            (n as f64, mean, lo, hi)
        })
        .collect()
}

/// The fewest raw frames whose mean F-score is within 5 % of the best mean.
pub(super) fn frames_needed(points: &[(f64, f64, f64, f64)]) -> Option<(usize, f64)> {
    let best = points.iter().map(|p| p.1).fold(f64::MIN, f64::max);
    if best < USABLE_FSCORE {
        // No subset gives a mesh worth the name: "within 5 % of the best" means nothing.
        return None;
    }
    points
        .iter()
        .find(|p| p.1 >= 0.95 * best)
        .map(|p| (p.0 as usize, best))
}

/// The best F-score below which a camera is said to give no usable mesh, and has no frames
/// needed.
pub(super) const USABLE_FSCORE: f64 = 0.1;

/// `[5, 20]` as `5,20`, as the command line takes it.
pub(super) fn list(sizes: &[usize]) -> String {
    sizes
        .iter()
        .map(|n| n.to_string())
        .collect::<Vec<_>>()
        .join(",")
}

/// The page's `--images` argument: none when every way of fusing ran.
pub(super) fn images_arg(images: &[Images]) -> String {
    if Images::ALL.iter().all(|i| images.contains(i)) {
        return String::new();
    }
    let mut groups: Vec<&str> = Vec::new();
    for i in images {
        if !groups.contains(&i.group()) {
            groups.push(i.group());
        }
    }
    format!(" --images {}", groups.join(","))
}

/// What the page says when only some ways of fusing ran: the others' rows come from earlier
/// runs into the same folder (with the settings they were run with).
fn images_note(images: &[Images]) -> String {
    let missing: Vec<&str> = Images::ALL
        .iter()
        .filter(|i| !images.contains(i))
        .map(|i| i.label())
        .collect();
    if missing.is_empty() {
        String::new()
    } else {
        format!(
            " This run fused only the ways named by `--images`; rows of the others ({}) are those earlier runs left in the folder, and a way with no rows for a depth source has none on this page.",
            missing.join("; ")
        )
    }
}

/// What the report reads of the capture: the raw frame counts and the operator's view.
pub(super) struct CaptureCounts {
    pub(super) erp_frames: usize,
    pub(super) phone_frames: usize,
    pub(super) operator_face: usize,
    /// The phone's sweep, from the scene (`None`: it points level).
    pub(super) phone_scan: Option<ScanSpec>,
}

pub(super) fn write_report(
    options: &StudyOptions,
    results: &[Fusion],
    captured: &Captured,
    phone_scan: Option<ScanSpec>,
    visible: f64,
) -> Result<(), StudyError> {
    let counts = CaptureCounts {
        erp_frames: captured.erp.len(),
        phone_frames: captured.phone.len(),
        operator_face: captured.operator_face,
        phone_scan,
    };
    let doc = report(options, results, &counts, visible)?;
    write_atomic(&options.doc, |out| {
        out.write_all(crate::study::template::marked_page(&doc).as_bytes())
    })
    .map_err(|e| file_error(&options.doc)(e.to_string()))
}

/// A table of mean F-scores against raw frames, one column per way of fusing.
pub(super) fn fscore_table(
    results: &[Fusion],
    columns: &[Images],
    depth: Depth,
    sizes: BTreeSet<usize>,
    with_range: bool,
) -> String {
    let f = |r: &Fusion| r.fscore;
    let mut w = String::new();
    let labels: Vec<&str> = columns.iter().map(|i| i.label()).collect();
    let _ = writeln!(w, "| raw frames | {} |", labels.join(" | "));
    let _ = writeln!(w, "|---|{}", "---|".repeat(columns.len()));
    for n in sizes {
        let cells: Vec<String> = columns
            .iter()
            .map(|&i| {
                curve(results, i, depth, f)
                    .iter()
                    .find(|p| p.0 as usize == n)
                    .map_or("–".into(), |p| {
                        if with_range && p.3 > p.2 {
                            format!("{:.3} ({:.3}–{:.3})", p.1, p.2, p.3)
                        } else {
                            format!("{:.3}", p.1)
                        }
                    })
            })
            .collect();
        let _ = writeln!(w, "| {n} | {} |", cells.join(" | "));
    }
    w
}

/// The study's document: the template filled with the plots (written beside it) and tables.
pub(super) fn report(
    options: &StudyOptions,
    results: &[Fusion],
    counts: &CaptureCounts,
    visible: f64,
) -> Result<String, StudyError> {
    let plots = &options.plots;
    let rel = |p: &Path| -> String {
        let base = options.doc.parent().unwrap_or(Path::new(""));
        p.strip_prefix(base).unwrap_or(p).display().to_string()
    };
    let f = |r: &Fusion| r.fscore;
    // The sources with rows, in the page's order.
    let depths: Vec<Depth> = Depth::ALL
        .into_iter()
        .filter(|d| results.iter().any(|r| r.depth == *d))
        .collect();
    let cameras = [Images::FourViews, Images::ErpDirect, Images::Phone];
    let operator = [
        Images::OperatorUnfiltered,
        Images::OperatorFaceDropped,
        Images::OperatorMasked,
    ];
    // 360° against perspective.
    let mut figure = String::new();
    for &depth in &depths {
        let stem = plots.join(format!("fscore-vs-frames-{}", depth.slug()));
        let chart = LineChart {
            title: format!("F-score at 5 cm against raw frames ({})", depth.label()),
            x_axis: "raw frames (ERP captures or phone frames)".into(),
            y_axis: "F-score".into(),
            log_x: true,
            y_range: (0.0, 1.0),
            series: cameras
                .iter()
                .chain([Images::SixFaces].iter())
                .map(|&i| Series {
                    name: i.label().into(),
                    points: curve(results, i, depth, f),
                    dashed: i == Images::SixFaces,
                })
                .collect(),
        };
        write_line_chart(&chart, &stem).map_err(|m| file_error(&stem)(m))?;
        let mut sizes: BTreeSet<usize> = BTreeSet::new();
        for i in cameras {
            sizes.extend(curve(results, i, depth, f).iter().map(|p| p.0 as usize));
        }
        let _ = write!(
            figure,
            "![{}]({})\n\n{}\n({}: mean F-score of the draws, their range in brackets.)\n\n",
            chart.title,
            rel(&stem.with_extension("png")),
            fscore_table(results, &cameras, depth, sizes, true),
            depth.label()
        );
    }
    // Data needed.
    let mut needed = String::new();
    for &depth in &depths {
        for i in cameras.iter().chain([Images::SixFaces].iter()) {
            let points = curve(results, *i, depth, f);
            if let Some((n, best)) = frames_needed(&points) {
                let _ = writeln!(
                    needed,
                    "| {} | {} | {best:.3} | {n} | {:.2} |",
                    i.label(),
                    depth.label(),
                    n as f64 / thesis::ROOM_AREA
                );
            } else if let Some(best) = points.iter().map(|p| p.1).reduce(f64::max) {
                let _ = writeln!(
                    needed,
                    "| {} | {} | {best:.3} | no usable mesh (best F-score below {USABLE_FSCORE}) | – |",
                    i.label(),
                    depth.label(),
                );
            }
        }
    }
    // Operator.
    let mut removal = String::new();
    for &depth in &depths {
        let stem = plots.join(format!("operator-{}", depth.slug()));
        let chart = LineChart {
            title: format!("Camera-operator removal ({})", depth.label()),
            x_axis: "raw ERP frames".into(),
            y_axis: "F-score".into(),
            log_x: true,
            y_range: (0.0, 1.0),
            series: operator
                .iter()
                .map(|&i| Series {
                    name: i.label().into(),
                    points: curve(results, i, depth, f),
                    dashed: false,
                })
                .collect(),
        };
        write_line_chart(&chart, &stem).map_err(|m| file_error(&stem)(m))?;
        let sizes: BTreeSet<usize> = curve(results, Images::OperatorUnfiltered, depth, f)
            .iter()
            .map(|p| p.0 as usize)
            .collect();
        let _ = write!(
            removal,
            "![{}]({})\n\n{}\n",
            chart.title,
            rel(&stem.with_extension("png")),
            fscore_table(results, &operator, depth, sizes, false)
        );
    }
    // ERP vs views vs faces.
    let mut kinds = String::new();
    for &depth in &depths {
        for i in [Images::ErpDirect, Images::FourViews, Images::SixFaces] {
            let all: Vec<&Fusion> = results
                .iter()
                .filter(|r| r.images == i && r.depth == depth)
                .collect();
            let Some(full) = all.iter().max_by_key(|r| r.frames) else {
                continue;
            };
            let twenty = curve(results, i, depth, f)
                .iter()
                .find(|p| p.0 as usize == 20)
                .map_or("–".into(), |p| format!("{:.3}", p.1));
            // Over the rows that kept the time (older rows lack the depth source's).
            let per_frame = |seconds: fn(&Fusion) -> Option<f64>| {
                let kept: Vec<(f64, usize)> = all
                    .iter()
                    .filter_map(|r| seconds(r).map(|s| (s, r.frames)))
                    .collect();
                let frames: usize = kept.iter().map(|k| k.1).sum();
                (frames > 0).then(|| {
                    format!(
                        "{:.1} ms",
                        kept.iter().map(|k| k.0).sum::<f64>() / frames as f64 * 1e3
                    )
                })
            };
            let ms = per_frame(|r| Some(r.integrate_seconds)).unwrap_or_else(|| "–".into());
            let depth_ms = per_frame(|r| r.depth_seconds).unwrap_or_else(|| "–".into());
            let _ = writeln!(
                kinds,
                "| {} | {} | {:.3} | {twenty} | {:.3} | {:.3} | {depth_ms} | {ms} | {:.1} MB |",
                i.label(),
                depth.label(),
                full.fscore,
                full.precision,
                full.recall,
                full.megabytes
            );
        }
    }
    Ok(fill(
        TEMPLATE,
        &[
            ("scene", options.scene.display().to_string()),
            ("images_arg", images_arg(&options.images)),
            ("images_note", images_note(&options.images)),
            ("draws", options.draws.to_string()),
            ("stereo_draws", options.stereo_draws.to_string()),
            ("erp_frames", list(&options.erp_frames)),
            ("phone_frames", list(&options.phone_frames)),
            ("voxel", options.voxel.to_string()),
            ("voxel_cm", format!("{:.0}", options.voxel * 100.0)),
            (
                "stereo_min_weight",
                super::STEREO_MIN_WEIGHT_PER_SPHERE.to_string(),
            ),
            ("out", options.out.display().to_string()),
            ("doc", options.doc.display().to_string()),
            ("room_area", format!("{:.2}", thesis::ROOM_AREA)),
            ("erp_count", counts.erp_frames.to_string()),
            ("phone_count", counts.phone_frames.to_string()),
            ("phone_scan", phone_scan(counts.phone_scan)),
            ("phone_coverage", phone_coverage(results)),
            ("phone_sweep", phone_sweep(counts.phone_scan)),
            ("visible", format!("{:.1}", visible * 100.0)),
            ("figure_3_6", figure),
            ("thesis_erp_frames", thesis::ERP_FRAMES_NEEDED.to_string()),
            (
                "thesis_perspective_frames",
                thesis::PERSPECTIVE_FRAMES_NEEDED.to_string(),
            ),
            (
                "thesis_erp_per_m2",
                format!("{:.2}", thesis::ERP_PER_SQUARE_METRE),
            ),
            ("frames_needed", needed),
            ("thesis_peak", format!("{:.3}", thesis::PEAK_FSCORE)),
            (
                "operator_face",
                ["front", "right", "back", "left"][counts.operator_face.min(3)].to_string(),
            ),
            ("operator", removal),
            ("erp_views_faces", kinds),
        ],
    ))
}

/// How the phone points, for the setup: its sweep as the scene gives it.
fn phone_scan(scan: Option<ScanSpec>) -> String {
    let Some(s) = scan else {
        return "it points level in the outward direction, so it sees the walls and little of the floor, the table top or the ceiling".into();
    };
    let sees = if s.pitch_min_deg <= -30.0 && s.pitch_max_deg >= 30.0 {
        ", so it sees the floor, the table top and the ceiling as well as the walls"
    } else {
        ""
    };
    format!(
        "its heading swings {}° either way of the outward direction (every {} s) and its pitch between {}° and {}° (every {} s){sees}",
        s.yaw_deg,
        s.yaw_period_s,
        signed(s.pitch_min_deg),
        signed(s.pitch_max_deg),
        s.pitch_period_s
    )
}

/// The phone's sweep in a few words, for the caveat about its stereo.
fn phone_sweep(scan: Option<ScanSpec>) -> String {
    match scan {
        None => "a phone pointing level".into(),
        Some(s) => format!(
            "a phone swinging ±{}° in heading every {} s and {}°…{}° in pitch every {} s",
            s.yaw_deg,
            s.yaw_period_s,
            signed(s.pitch_min_deg),
            signed(s.pitch_max_deg),
            s.pitch_period_s
        ),
    }
}

/// Degrees with a typographic sign (−50, +50, 0).
fn signed(v: f32) -> String {
    if v > 0.0 {
        format!("+{v}")
    } else if v < 0.0 {
        format!("−{}", -v)
    } else {
        "0".into()
    }
}

/// The phone's whole-loop recall with the rendered depth against the ERP's, as a sentence:
/// how much of what the 360° camera sees the phone's sweep covers.
fn phone_coverage(results: &[Fusion]) -> String {
    let whole = |i: Images| {
        results
            .iter()
            .filter(|r| r.images == i && r.depth == Depth::GroundTruth)
            .max_by_key(|r| r.frames)
    };
    match (whole(Images::Phone), whole(Images::ErpDirect)) {
        (Some(phone), Some(erp)) if erp.recall > 0.0 => format!(
            "over the whole loop with the rendered depth its recall is {:.3} against the ERP's {:.3} ({:.1} % of it: {} phone frames, {} ERP frames)",
            phone.recall,
            erp.recall,
            100.0 * phone.recall / erp.recall,
            phone.frames,
            erp.frames
        ),
        _ => "this run has no whole-loop rows with the rendered depth of both the phone and the ERP to compare their coverage".into(),
    }
}
