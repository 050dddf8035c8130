//! Writes randomly initialised DCC weights (PyTorch default schemes, seeded) for any odd field
//! of view as a safetensors file with the reference's state_dict names.
//!
//! `cargo run -p panofleet-dcc --example init_weights -- --fov 5 --seed 0 --out fov5.safetensors`

use std::path::PathBuf;
use std::process::ExitCode;

use panofleet_dcc::DccWeights;
use panofleet_engine::fov::Fov;

fn main() -> ExitCode {
    match run(std::env::args().skip(1).collect()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run(args: Vec<String>) -> Result<(), String> {
    let usage = "usage: init_weights --fov L --out FILE [--seed N]";
    let (mut fov, mut seed, mut out) = (None, 0u64, None);
    let mut it = args.into_iter();
    while let Some(flag) = it.next() {
        let mut value = || it.next().ok_or(format!("{flag} needs a value; {usage}"));
        match flag.as_str() {
            "--fov" => {
                fov = Some(
                    value()?
                        .parse::<u32>()
                        .map_err(|e| format!("--fov: {e}; {usage}"))
                        .and_then(|l| {
                            Fov::new(l).map_err(|e| format!("--fov: {e}; {}", e.fix()))
                        })?,
                )
            }
            "--seed" => {
                seed = value()?
                    .parse()
                    .map_err(|e| format!("--seed: {e}; {usage}"))?
            }
            "--out" => out = Some(PathBuf::from(value()?)),
            _ => return Err(format!("unknown argument `{flag}`; {usage}")),
        }
    }
    let fov = fov.ok_or(format!("--fov is required; {usage}"))?;
    let out = out.ok_or(format!("--out is required; {usage}"))?;
    let weights = DccWeights::random(fov, seed);
    weights.save(&out).map_err(|e| e.to_string())?;
    let params: usize = weights.tensors().values().map(Vec::len).sum();
    println!(
        "{}: random DCC weights for fov {fov} (seed {seed}, {params} parameters)",
        out.display()
    );
    Ok(())
}
