//! Build identity: a hash of the library sources and every embedded data table, exported as
//! `FSM_BUILD_ID`. Stage fingerprints include it, so a rebuilt tool with different physics or
//! a recalibrated table never reuses outputs cached by an older build of the same version.

use std::hash::{DefaultHasher, Hasher};
use std::path::{Path, PathBuf};

fn files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            files(&p, out);
        } else {
            out.push(p);
        }
    }
}

fn main() {
    let mut paths = Vec::new();
    // the embedded files: sources, data tables, vehicle models and the default pipeline
    for dir in ["src", "pipelines/tables", "pipelines/vehicles"] {
        println!("cargo:rerun-if-changed={dir}");
        files(Path::new(dir), &mut paths);
    }
    println!("cargo:rerun-if-changed=pipelines/baseline.toml");
    paths.push(PathBuf::from("pipelines/baseline.toml"));
    paths.sort();
    let mut h = DefaultHasher::new();
    for p in &paths {
        h.write(p.to_string_lossy().as_bytes());
        h.write(&std::fs::read(p).unwrap_or_default());
    }
    println!("cargo:rustc-env=FSM_BUILD_ID={:016x}", h.finish());
}
