//! Depth from colour on a captured ERP sequence, measured against the renderer's depth:
//! each frame goes through multi-view stereo ([`panofleet_reconstruction::stereo`]) in order,
//! reading only its colour and pose; the depth the capture stored is used to score it.
//!
//! ```sh
//! panofleet capture scenes/capture-room.ron --out out/capture-room
//! cargo run --release -p panofleet-reconstruction --example stereo_depth -- out/capture-room/theta/erp [--threads 2] [--downsample 2] [--hypotheses 64] [--window 3] [--neighbours 2] [--small-percent 5] [--large-percent 60] [--uniqueness-percent 5] [--consistent 1] [--baseline-cm 25] [--stride 1]
//! ```
//!
//! Prints per frame the share of pixels given a depth, AbsRel and δ < 1.25 on those pixels
//! (against the stored range, where it is positive) and the time of the sweep, then the
//! totals over the sequence.

use std::path::PathBuf;
use std::time::Instant;

use panofleet_engine::resources::Parallelism;
use panofleet_reconstruction::capture::{ReadOptions, Sequence};
use panofleet_reconstruction::stereo::{StereoDepth, StereoSettings};
use panofleet_reconstruction::{DepthEstimator, FrameKey, PosedImage};

fn main() {
    let mut args = std::env::args().skip(1);
    let mut folder = None;
    let mut threads = 2;
    let mut stride = 1;
    let mut counted = 0usize;
    let mut settings = StereoSettings::default();
    while let Some(a) = args.next() {
        let mut value = |name: &str| {
            args.next()
                .and_then(|v| v.parse::<u32>().ok())
                .unwrap_or_else(|| panic!("{name} takes a number"))
        };
        match a.as_str() {
            "--threads" => threads = value("--threads") as usize,
            "--downsample" => settings.downsample = value("--downsample"),
            "--hypotheses" => settings.hypotheses = value("--hypotheses"),
            "--window" => settings.window = value("--window"),
            "--neighbours" => settings.neighbours = value("--neighbours"),
            "--small-percent" => {
                settings.smoothness_small = value("--small-percent") as f32 / 100.0
            }
            "--large-percent" => {
                settings.smoothness_large = value("--large-percent") as f32 / 100.0
            }
            "--uniqueness-percent" => {
                settings.uniqueness = value("--uniqueness-percent") as f32 / 100.0
            }
            "--consistent" => settings.consistent_partners = value("--consistent"),
            "--baseline-cm" => settings.baseline = value("--baseline-cm") as f32 / 100.0,
            "--stride" => stride = value("--stride") as usize,
            other => folder = Some(PathBuf::from(other)),
        }
    }
    let folder = folder.expect("give an ERP sequence folder (a capture's theta/erp)");
    let seq = Sequence::open(&folder, ReadOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    let mut sweep = StereoDepth::new(settings).unwrap_or_else(|e| panic!("{e}"));
    let par = Parallelism::with_threads(threads);
    println!("| frame | kept | AbsRel | δ<1.25 | sweep (s) |");
    println!("|---:|---:|---:|---:|---:|");
    let (mut kept_all, mut valid_all, mut rel_sum, mut good, mut seconds) =
        (0usize, 0usize, 0f64, 0usize, 0f64);
    for i in (0..seq.len()).step_by(stride) {
        let frame = seq.read_frame(i).unwrap_or_else(|e| panic!("{e}"));
        let image = PosedImage::of_frame(&frame);
        let t0 = Instant::now();
        let depth = sweep
            .estimate(
                &image,
                FrameKey {
                    stream: 0,
                    image: i as u64,
                },
                &par,
            )
            .unwrap_or_else(|e| panic!("{e}"))
            .expect("the sweep gives a depth image")
            .depth;
        let dt = t0.elapsed().as_secs_f64();
        let (mut kept, mut valid, mut rel, mut within) = (0usize, 0usize, 0f64, 0usize);
        for (d, t) in depth.iter().zip(&frame.depth) {
            if *t > 0.0 {
                valid += 1;
                if *d > 0.0 {
                    kept += 1;
                    let e = ((d - t).abs() / t) as f64;
                    rel += e;
                    within += usize::from((d / t).max(t / d) < 1.25);
                }
            }
        }
        if i > 0 {
            counted += 1;
            (kept_all, valid_all, rel_sum, good, seconds) = (
                kept_all + kept,
                valid_all + valid,
                rel_sum + rel,
                good + within,
                seconds + dt,
            );
        }
        println!(
            "| {i} | {:.1}% | {:.4} | {:.1}% | {dt:.2} |",
            100.0 * kept as f64 / valid.max(1) as f64,
            rel / kept.max(1) as f64,
            100.0 * within as f64 / kept.max(1) as f64
        );
    }
    println!(
        "\n{} frames after the first: kept {:.1}% of the pixels with a true depth, AbsRel {:.4}, δ<1.25 {:.1}%, {:.2} s a frame ({} threads)",
        counted,
        100.0 * kept_all as f64 / valid_all.max(1) as f64,
        rel_sum / kept_all.max(1) as f64,
        100.0 * good as f64 / kept_all.max(1) as f64,
        seconds / counted.max(1) as f64,
        threads
    );
}
