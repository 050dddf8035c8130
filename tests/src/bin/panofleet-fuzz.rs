//! `panofleet-fuzz [--seconds N] [--seed S] [--crashes DIR] [TARGET…]`: runs the mutation
//! fuzzer of `panofleet_tests::fuzz` on the targets named (all by default: scene,
//! movingai-map, movingai-scen, safetensors, thetaimu, episodes), splitting N seconds (60 by
//! default) between them. An input that panics, or runs for more than 30 s, is a crash: it
//! is saved under DIR (`target/fuzz-crashes`); copy it into `tests/fuzz/regressions/<target>/`
//! to make it a regression test. Exit code 1 when anything panicked, 3 on a hang.

use std::path::PathBuf;
use std::time::Duration;

use panofleet_tests::fuzz::{Target, fuzz, watch_for_hangs};

fn main() -> std::process::ExitCode {
    let mut seconds = 60.0f64;
    let mut seed = 0u64;
    let mut crashes = PathBuf::from("target/fuzz-crashes");
    let mut targets = Vec::new();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut value = |name: &str| {
            args.next().unwrap_or_else(|| {
                eprintln!("{name} needs a value");
                std::process::exit(2)
            })
        };
        match a.as_str() {
            "--seconds" => seconds = value("--seconds").parse().unwrap_or(60.0),
            "--seed" => seed = value("--seed").parse().unwrap_or(0),
            "--crashes" => crashes = PathBuf::from(value("--crashes")),
            name => match Target::from_name(name) {
                Some(t) => targets.push(t),
                None => {
                    let names: Vec<&str> = Target::ALL.iter().map(|t| t.name()).collect();
                    eprintln!("unknown target {name:?}; use {}", names.join(", "));
                    return std::process::ExitCode::from(2);
                }
            },
        }
    }
    if targets.is_empty() {
        targets = Target::ALL.to_vec();
    }
    let each = Duration::from_secs_f64(seconds.max(0.0) / targets.len() as f64);
    watch_for_hangs(Duration::from_secs(30), crashes.clone());
    let mut crashed = 0;
    for t in targets {
        let r = fuzz(t, seed, each, u64::MAX);
        println!(
            "fuzz {:<14} {:>8} inputs in {:.0} s, {:>4} outcome kinds, corpus {:>4}, slowest input {:.2} s, {} crashes",
            t.name(),
            r.executions,
            each.as_secs_f64(),
            r.classes,
            r.corpus,
            r.slowest_s,
            r.crashes.len()
        );
        for c in &r.crashes {
            crashed += 1;
            let _ = std::fs::create_dir_all(&crashes);
            let file = crashes.join(format!(
                "{}-{:016x}",
                t.name(),
                panofleet::engine::io::fingerprint(&[&c.input])
            ));
            let _ = std::fs::write(&file, &c.input);
            println!(
                "  crash: {}\n    input saved as {}",
                c.message,
                file.display()
            );
        }
    }
    if crashed > 0 {
        std::process::ExitCode::from(1)
    } else {
        std::process::ExitCode::SUCCESS
    }
}
