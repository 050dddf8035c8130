//! `panofleet merge`: joins bench folders (the shards of a job array) into one, one record
//! per episode, with the summaries and plots regenerated.

use std::path::PathBuf;

use clap::Args;

use super::CliError;

/// Arguments of `panofleet merge`.
#[derive(Args, Debug)]
pub struct MergeArgs {
    /// The merged folder (its own records, if any, are kept).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Bench folders to join, e.g. out/shard-*.
    #[arg(required = true, value_name = "DIR")]
    inputs: Vec<PathBuf>,
    /// Do not draw plots.
    #[arg(long)]
    no_plots: bool,
}

pub fn run(args: MergeArgs) -> Result<(), CliError> {
    let report = crate::bench::merge(&args.out, &args.inputs, !args.no_plots)?;
    println!(
        "merged {} folders into {}: {} records ({} duplicates dropped{})",
        args.inputs.len(),
        args.out.display(),
        report.records,
        report.duplicates,
        if report.conflicts > 0 {
            format!(
                ", {} of them with a different outcome than the record kept: were the shards run with the same code?",
                report.conflicts
            )
        } else {
            String::new()
        }
    );
    if report.torn_lines > 0 {
        println!(
            "skipped an interrupted last line in {} folders; rerun those shards to complete them",
            report.torn_lines
        );
    }
    println!(
        "wrote summary.csv, summary.md and {} plot files",
        report.plots.len()
    );
    Ok(())
}
