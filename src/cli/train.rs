//! `panofleet train <config>`: trains the DCC policy (plugins/dcc-train: LaCAM imitation, then
//! DQN) from a RON config, with a progress bar, resuming from the run folder's checkpoint;
//! afterwards plots loss, evaluation pass rate and curriculum stage against learner steps.

use std::io::Write;
use std::path::{Path, PathBuf};

use clap::Args;

use super::CliError;

/// Arguments of `panofleet train`.
#[derive(Args, Debug)]
pub struct TrainArgs {
    /// Training config (RON), e.g. plugins/dcc/configs/cpu-fov9.ron.
    #[arg(value_name = "CONFIG")]
    config: PathBuf,
    /// Run folder (default: the config's `out`, relative to the config file).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Stop once this many learner steps are done (at the end of an imitation round) and
    /// write the weights and record as they stand; rerun without it to go on.
    #[arg(long, value_name = "STEPS")]
    until_step: Option<u64>,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

pub fn run(args: TrainArgs, w: &mut dyn Write) -> Result<(), CliError> {
    let config = panofleet_dcc_train::TrainConfig::load(&args.config)
        .map_err(|e| CliError::Usage(e.to_string()))?;
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| config.resolve(&args.config, &config.out));
    let init = config
        .init_weights
        .as_ref()
        .map(|w| config.resolve(&args.config, w));
    train(
        config,
        &out,
        init.as_deref(),
        args.until_step,
        args.quiet,
        w,
    )
}

#[cfg(feature = "train")]
fn train(
    config: panofleet_dcc_train::TrainConfig,
    out: &Path,
    init: Option<&Path>,
    until_step: Option<u64>,
    quiet: bool,
    w: &mut dyn Write,
) -> Result<(), CliError> {
    use panofleet_dcc_train::train::{Progress, Trainer};

    struct Bar(indicatif::ProgressBar);
    impl Progress for Bar {
        fn step(&self, step: u64, total: u64, message: &str) {
            self.0.set_length(total);
            self.0.set_position(step);
            self.0.set_message(message.to_string());
        }
    }
    let fail = |e: panofleet_dcc_train::train::TrainError| CliError::Usage(e.to_string());
    let mut trainer = Trainer::new(config, out, init).map_err(fail)?;
    let bar = if quiet {
        indicatif::ProgressBar::hidden()
    } else {
        let b = indicatif::ProgressBar::new(trainer.total_steps());
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{elapsed_precise} [{bar:30}] {pos}/{len} steps (eta {eta}) {msg}",
            )
            .expect("template parses"),
        );
        b
    };
    if trainer.state().step > 0 {
        // A closed standard error is no reason to stop training.
        let _ = writeln!(
            std::io::stderr(),
            "resuming {} at learner step {}",
            out.display(),
            trainer.state().step
        );
    }
    let limit = until_step.unwrap_or(trainer.total_steps());
    trainer.run_to(limit, &Bar(bar.clone())).map_err(fail)?;
    bar.finish();
    let s = trainer.state();
    outln!(
        w,
        "trained {} learner steps ({} samples, {} episodes) in {:.0} s; weights: {}",
        s.step,
        s.samples,
        s.episodes,
        s.wall_s,
        out.join("weights.safetensors").display()
    );
    let plots = plot_log(&out.join("log.csv"), &out.join("plots"))?;
    outln!(
        w,
        "wrote {} plots under {}",
        plots.len(),
        out.join("plots").display()
    );
    Ok(())
}

#[cfg(not(feature = "train"))]
fn train(
    _config: panofleet_dcc_train::TrainConfig,
    _out: &Path,
    _init: Option<&Path>,
    _until_step: Option<u64>,
    _quiet: bool,
    _w: &mut dyn Write,
) -> Result<(), CliError> {
    Err(CliError::Usage(
        "this panofleet was built without the learner (burn); rebuild with \
         `cargo build --release --features train` and run `target/release/panofleet train <config>` again"
            .into(),
    ))
}

#[cfg(feature = "train")]
/// Plots columns of the training log against learner steps: loss, evaluation pass rate /
/// imitation agreement, curriculum stage. Returns the files written.
pub fn plot_log(log: &Path, dir: &Path) -> Result<Vec<PathBuf>, CliError> {
    use plotters::prelude::*;

    let text = std::fs::read_to_string(log).map_err(|source| CliError::Write {
        path: log.to_path_buf(),
        source,
    })?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    let rows: Vec<Vec<f64>> = lines
        .map(|l| {
            l.split(',')
                .map(|v| v.parse().unwrap_or(f64::NAN))
                .collect()
        })
        .filter(|r: &Vec<f64>| r.len() == header.len())
        .collect();
    let col = |name: &str| header.iter().position(|h| *h == name);
    static FONT: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    FONT.get_or_init(|| {
        plotters::style::register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular())
            .is_ok()
    });
    let charts: [(&str, &str, &[&str]); 3] = [
        ("loss", "Loss", &["loss", "td_loss", "margin_loss"]),
        (
            "pass_rate",
            "Greedy solved rate and imitation agreement",
            &["eval_solved", "pass_rate", "agreement"],
        ),
        (
            "curriculum",
            "Curriculum stage (settings passed)",
            &["curriculum_stage"],
        ),
    ];
    let Some(step_col) = col("step") else {
        return Ok(Vec::new());
    };
    let mut written = Vec::new();
    for (file, title, names) in charts {
        let series: Vec<(&str, Vec<(f64, f64)>)> = names
            .iter()
            .filter_map(|n| {
                let c = col(n)?;
                Some((
                    *n,
                    rows.iter()
                        .map(|r| (r[step_col], r[c]))
                        .filter(|(x, y)| x.is_finite() && y.is_finite())
                        .collect(),
                ))
            })
            .collect();
        let xmax = rows.iter().map(|r| r[step_col]).fold(1.0, f64::max);
        let ymax = series
            .iter()
            .flat_map(|(_, p)| p.iter().map(|(_, y)| *y))
            .fold(1e-6, f64::max)
            * 1.1;
        let (w, h) = (900u32, 500u32);
        let mut buffer = vec![0u8; (w * h * 3) as usize];
        {
            let root = BitMapBackend::with_buffer(&mut buffer, (w, h)).into_drawing_area();
            let draw = || -> Result<(), Box<dyn std::error::Error + '_>> {
                root.fill(&WHITE)?;
                let mut chart = ChartBuilder::on(&root)
                    .caption(title, ("sans-serif", 22))
                    .margin(14)
                    .x_label_area_size(44)
                    .y_label_area_size(64)
                    .build_cartesian_2d(0.0..xmax, 0.0..ymax)?;
                chart
                    .configure_mesh()
                    .x_desc("learner steps")
                    .label_style(("sans-serif", 14))
                    .draw()?;
                for (i, (name, points)) in series.iter().enumerate() {
                    let color = Palette99::pick(i).to_rgba();
                    chart
                        .draw_series(LineSeries::new(points.clone(), color.stroke_width(2)))?
                        .label(*name)
                        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color));
                }
                chart
                    .configure_series_labels()
                    .background_style(WHITE.mix(0.8))
                    .label_font(("sans-serif", 14))
                    .draw()?;
                root.present()?;
                Ok(())
            };
            draw().map_err(|e| CliError::Usage(format!("plotting {file}: {e}")))?;
        }
        let path = dir.join(format!("{file}.png"));
        let image = image::RgbImage::from_raw(w, h, buffer).expect("buffer size matches");
        let mut png = Vec::new();
        image
            .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
            .map_err(|e| CliError::Usage(format!("{}: {e}", path.display())))?;
        panofleet_engine::io::write_bytes_atomic(&path, &png).map_err(|source| {
            CliError::Write {
                path: path.clone(),
                source,
            }
        })?;
        written.push(path);
    }
    Ok(written)
}
