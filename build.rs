//! Build identity: a hash of the library sources and every embedded data table, exported as
//! `FSM_BUILD_ID`. Stage fingerprints include it, so a rebuilt tool with different physics or
//! a recalibrated table never reuses outputs cached by an older build of the same version.
//!
//! Built from a git checkout, it also exports the commit (`FSM_GIT_COMMIT`) and whether the
//! files the build reads differ from it (`FSM_GIT_DIRTY`), for the run manifest only.

use std::hash::{DefaultHasher, Hasher};
use std::path::{Path, PathBuf};
use std::process::Command;

/// Files whose change the build id and the dirty flag see.
const WATCHED: [&str; 7] = [
    "src",
    "pipelines/tables",
    "pipelines/vehicles",
    "pipelines/baseline.toml",
    "build.rs",
    "Cargo.toml",
    "Cargo.lock",
];

fn git(args: &[&str]) -> Option<String> {
    let out = Command::new("git").args(args).output().ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

/// The commit of the checkout, rebuilding when HEAD moves.
fn git_identity() {
    let Some(commit) = git(&["rev-parse", "HEAD"]) else {
        return;
    };
    if let Some(dir) = git(&["rev-parse", "--absolute-git-dir"]) {
        println!("cargo:rerun-if-changed={dir}/HEAD");
    }
    if let (Some(common), Some(head)) = (
        git(&["rev-parse", "--path-format=absolute", "--git-common-dir"]),
        git(&["symbolic-ref", "-q", "HEAD"]),
    ) {
        println!("cargo:rerun-if-changed={common}/{head}");
        println!("cargo:rerun-if-changed={common}/packed-refs");
    }
    let mut status = vec!["status", "--porcelain", "--untracked-files=no", "--"];
    status.extend(WATCHED);
    let dirty = git(&status).is_none_or(|s| !s.is_empty());
    println!("cargo:rustc-env=FSM_GIT_COMMIT={commit}");
    println!("cargo:rustc-env=FSM_GIT_DIRTY={}", u8::from(dirty));
}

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
    for f in ["build.rs", "Cargo.toml", "Cargo.lock"] {
        println!("cargo:rerun-if-changed={f}");
    }
    git_identity();
}
