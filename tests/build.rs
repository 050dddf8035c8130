//! Decides, once per build, whether the full reference data is in reach: `$PANOFLEET_SHARED`,
//! else `../shared` beside the checkout. When it is, the `shared_data` cfg is set and the
//! full-set tests run; when not, they are compiled as ignored with the reason, so a missing set
//! shows as ignored, never as passed. (Data that appears later is seen after a rebuild of this
//! crate: set `PANOFLEET_SHARED`, or touch tests/build.rs.)

use std::path::PathBuf;

fn main() {
    println!("cargo::rustc-check-cfg=cfg(shared_data)");
    println!("cargo::rerun-if-env-changed=PANOFLEET_SHARED");
    println!("cargo::rerun-if-changed=build.rs");
    let dir = match std::env::var_os("PANOFLEET_SHARED") {
        Some(d) if !d.is_empty() => PathBuf::from(d),
        _ => PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").expect("cargo sets it"))
            .join("../../shared"),
    };
    let readme = dir.join("README.md");
    if readme.exists() {
        println!("cargo::rerun-if-changed={}", readme.display());
        println!("cargo::rustc-cfg=shared_data");
    }
}
