//! `panofleet recon-study <scene.ron>`: runs (or resumes) the reconstruction study of the
//! thesis's §3.4 and writes its document with plots (docs/reconstruction-study.md).

use std::io::Write;
use std::path::PathBuf;

use clap::Args;

use super::CliError;
use panofleet_engine::io::{Input, check_output_file, check_output_folder};
use panofleet_lab::study::reconstruction::{Depth, Images, StudyOptions, run_study};
use panofleet_reconstruction::TsdfConfig;

/// Arguments of `panofleet recon-study`.
#[derive(Args, Debug)]
pub struct ReconStudyArgs {
    /// The study scene (scenes/recon-study-room.ron).
    scene: PathBuf,
    /// The study folder: captured frames and results.jsonl (several GB; a rerun resumes).
    #[arg(long, value_name = "DIR", default_value = "out/recon-study")]
    out: PathBuf,
    /// The document to write; its plots go into the folder of the same name (default:
    /// reconstruction-study.md in the study folder; the shipped page is
    /// docs/reconstruction-study.md).
    #[arg(long, value_name = "FILE")]
    doc: Option<PathBuf>,
    /// Random draws per subset size.
    #[arg(long, default_value_t = 3)]
    draws: usize,
    /// Random draws per subset size of the stereo rows (default: `--draws`); stereo takes
    /// about a second an ERP frame.
    #[arg(long)]
    stereo_draws: Option<usize>,
    /// Subset sizes of the 360° camera (raw frames; the whole loop is always added).
    #[arg(long, value_delimiter = ',', default_value = "2,5,10,20,50,100,200")]
    erp_frames: Vec<usize>,
    /// Subset sizes of the phone (raw frames; the whole loop is always added).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "2,5,10,20,50,100,200,400"
    )]
    phone_frames: Vec<usize>,
    /// Voxel side, metres.
    #[arg(long, default_value_t = 0.04)]
    voxel: f32,
    /// The depth sources fused, each a set of rows: `ground-truth` (the renderer's),
    /// `kinect-v1` (its noise), `stereo` (depth from colour alone; the slow one).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "ground-truth,kinect-v1,stereo"
    )]
    depths: Vec<String>,
    /// The ways of fusing the loop that are run: `erp`, `four-views`, `phone`, `operator`
    /// (its three ways), `six-faces`; rows of the others already in the study folder are
    /// still reported.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "erp,four-views,phone,operator,six-faces"
    )]
    images: Vec<String>,
    /// Threads (results do not depend on it).
    #[arg(long, default_value_t = 2)]
    threads: usize,
    /// Replace an existing output file that panofleet did not write.
    #[arg(long)]
    force: bool,
    /// Print nothing while running.
    #[arg(long)]
    quiet: bool,
}

/// Runs `panofleet recon-study`.
pub fn run(args: ReconStudyArgs, out: &mut dyn Write) -> Result<(), CliError> {
    panofleet_engine::limits::check_threads("--threads", args.threads).map_err(CliError::Usage)?;
    let stereo_draws = args.stereo_draws.unwrap_or(args.draws);
    for (flag, draws) in [("--draws", args.draws), ("--stereo-draws", stereo_draws)] {
        if draws == 0 || draws > 100 {
            return Err(CliError::Usage(format!("{flag} {draws}: use 1 to 100")));
        }
    }
    TsdfConfig::with_voxel_size(args.voxel)
        .validate()
        .map_err(|e| CliError::Usage(format!("--voxel {}: {e}", args.voxel)))?;
    if args.erp_frames.contains(&0) || args.phone_frames.contains(&0) {
        return Err(CliError::Usage(
            "subset sizes must be at least 1 frame".into(),
        ));
    }
    let depths = choose("--depths", "depth source", &args.depths, &Depth::ALL, |d| {
        d.slug()
    })?;
    let images = choose(
        "--images",
        "way of fusing",
        &args.images,
        &Images::ALL,
        |i| i.group(),
    )?;
    let doc = args
        .doc
        .clone()
        .unwrap_or_else(|| args.out.join("reconstruction-study.md"));
    let inputs = [Input::new("scene", &args.scene)];
    check_output_folder(&args.out, &inputs)?;
    check_output_file(&doc, &inputs, args.force)?;
    let mut options = StudyOptions::new(&args.scene, &args.out, &doc);
    options.draws = args.draws;
    options.stereo_draws = stereo_draws;
    options.erp_frames = args.erp_frames;
    options.phone_frames = args.phone_frames;
    options.voxel = args.voxel;
    options.depths = depths;
    options.images = images;
    options.threads = args.threads;
    let quiet = args.quiet;
    run_study(&options, &mut |line| {
        if !quiet {
            eprintln!("{line}");
        }
    })
    .map_err(|e| CliError::Usage(e.to_string()))?;
    if !quiet {
        outln!(out, "wrote {}", doc.display());
    }
    Ok(())
}

/// The values a list flag names, each once and in the order of `all` within a name: a name
/// picks every value whose `name` it is (`operator` picks three ways of fusing).
fn choose<T: Copy + PartialEq>(
    flag: &str,
    what: &str,
    names: &[String],
    all: &[T],
    name: impl Fn(T) -> &'static str,
) -> Result<Vec<T>, CliError> {
    let mut chosen = Vec::new();
    for wanted in names {
        let group: Vec<T> = all.iter().copied().filter(|&v| name(v) == wanted).collect();
        if group.is_empty() {
            let mut known: Vec<&str> = all.iter().map(|&v| name(v)).collect();
            known.dedup();
            return Err(CliError::Usage(format!(
                "{flag} {wanted}: unknown {what}; use one of {}",
                known.join(", ")
            )));
        }
        for v in group {
            if !chosen.contains(&v) {
                chosen.push(v);
            }
        }
    }
    Ok(chosen)
}
