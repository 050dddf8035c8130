//! Summary tables of a bench folder: one row per (policy, FOV, map, agents) as CSV and as
//! Markdown, and the thesis's Table 2.2 (step time ratio by FOV) when FOVs were compared.

use std::fmt::Write as _;
use std::path::Path;

use panofleet_engine::io::write_atomic;
use panofleet_systems::metrics::{GroupSummary, step_time_ratios_by_fov};

use super::BenchError;

const CSV_COLUMNS: &[&str] = &[
    "policy",
    "fov",
    "map",
    "agents",
    "episodes",
    "solved",
    "solved_rate",
    "success_rate",
    "mean_steps",
    "mean_sum_of_costs",
    "soc_ratio",
    "mean_makespan",
    "mean_comm_pairs",
    "mean_collisions",
    "mean_grid_collisions",
    "mean_physical_collisions",
    "mean_step_time_us",
    "step_time_ratio",
    "normalized_success_rate",
    "validated",
    "validation_failures",
];

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

fn opt(v: Option<f64>) -> String {
    v.map_or(String::new(), |x| x.to_string())
}

/// The summary as CSV (a header line, then one line per row; empty cells where a mean has
/// no episodes, e.g. the SoC ratio of a group that solved none).
pub fn summary_csv(rows: &[GroupSummary]) -> String {
    let mut out = CSV_COLUMNS.join(",");
    out.push('\n');
    for r in rows {
        let cells = [
            csv_field(&r.policy),
            r.fov.to_string(),
            csv_field(&r.map),
            r.agents.to_string(),
            r.episodes.to_string(),
            r.solved.to_string(),
            r.solved_rate.to_string(),
            r.success_rate.to_string(),
            r.mean_steps.to_string(),
            r.mean_sum_of_costs.to_string(),
            opt(r.soc_ratio),
            opt(r.mean_makespan),
            r.mean_comm_pairs.to_string(),
            r.mean_collisions.to_string(),
            r.mean_grid_collisions.to_string(),
            r.mean_physical_collisions.to_string(),
            r.mean_step_time_us.to_string(),
            r.step_time_ratio.to_string(),
            r.normalized_success_rate.to_string(),
            r.validated.to_string(),
            r.validation_failures.to_string(),
        ];
        out.push_str(&cells.join(","));
        out.push('\n');
    }
    out
}

fn md_escape(s: &str) -> String {
    s.replace('|', "\\|")
}

/// The summary as Markdown: a table per map, then the step time ratio by FOV.
pub fn summary_markdown(rows: &[GroupSummary], heading: &str) -> String {
    let mut out = format!("# {heading}\n\n");
    let episodes: usize = rows.iter().map(|r| r.episodes).sum();
    let validated: usize = rows.iter().map(|r| r.validated).sum();
    let failures: usize = rows.iter().map(|r| r.validation_failures).sum();
    let _ = writeln!(
        out,
        "{episodes} episodes; {validated} checked by the independent validator, {failures} rejected.\n"
    );
    out.push_str(
        "success = mean fraction of agents on their goals (the thesis's success rate r); \
         solved = episodes with every agent on its goal; steps = mean episode length (the \
         limit when unsolved); SoC/LB and makespan over solved episodes; comms = request-reply \
         pairs per episode; step time = policy time per tick; t̄ = step time / fastest step \
         time of the same policy at the same map and agent count (across FOVs, as in the \
         thesis's FOV study); r' = r / t̄ (thesis eq. 2.6).\n\n",
    );
    let mut maps: Vec<&str> = rows.iter().map(|r| r.map.as_str()).collect();
    maps.dedup();
    for map in maps {
        let _ = writeln!(out, "## {}\n", md_escape(map));
        out.push_str("| policy | FOV | agents | episodes | solved | success | steps | SoC/LB | makespan | comms | collisions | step time (µs) | t̄ | r' | rejected |\n");
        out.push_str(
            "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n",
        );
        for r in rows.iter().filter(|r| r.map == map) {
            let _ = writeln!(
                out,
                "| {} | {} | {} | {} | {:.1}% | {:.1}% | {:.1} | {} | {} | {:.1} | {:.2} | {:.1} | {:.2} | {:.3} | {} |",
                md_escape(&r.policy),
                r.fov,
                r.agents,
                r.episodes,
                r.solved_rate * 100.0,
                r.success_rate * 100.0,
                r.mean_steps,
                r.soc_ratio.map_or("–".into(), |v| format!("{v:.3}")),
                r.mean_makespan.map_or("–".into(), |v| format!("{v:.1}")),
                r.mean_comm_pairs,
                r.mean_collisions,
                r.mean_step_time_us,
                r.step_time_ratio,
                r.normalized_success_rate,
                if r.validated == 0 {
                    "–".to_string()
                } else {
                    format!("{}/{}", r.validation_failures, r.validated)
                },
            );
        }
        out.push('\n');
    }
    let ratios = step_time_ratios_by_fov(rows);
    let compared = ratios.iter().any(|a| {
        ratios
            .iter()
            .any(|b| a.map == b.map && a.policy == b.policy && a.fov != b.fov)
    });
    if compared {
        out.push_str("## Step time ratio by FOV (thesis Table 2.2)\n\n");
        out.push_str("t̄ averaged over the agent counts.\n\n");
        out.push_str("| map | policy | FOV | t̄ | agent counts |\n|---|---|---:|---:|---:|\n");
        for t in &ratios {
            let _ = writeln!(
                out,
                "| {} | {} | {}×{} | {:.2} | {} |",
                md_escape(&t.map),
                md_escape(&t.policy),
                t.fov,
                t.fov,
                t.mean_ratio,
                t.agent_counts
            );
        }
        out.push('\n');
    }
    out
}

/// Writes `summary.csv` and `summary.md` into `dir`, atomically.
pub fn write_summaries(dir: &Path, rows: &[GroupSummary], heading: &str) -> Result<(), BenchError> {
    for (name, text) in [
        (super::store::SUMMARY_CSV_FILE, summary_csv(rows)),
        (
            super::store::SUMMARY_MD_FILE,
            summary_markdown(rows, heading),
        ),
    ] {
        let path = dir.join(name);
        write_atomic(&path, |w| w.write_all(text.as_bytes())).map_err(|source| {
            BenchError::Write {
                path: path.clone(),
                source,
            }
        })?;
    }
    Ok(())
}
