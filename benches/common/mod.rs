//! What the benches that time a stage on a finished run share: finding that run, and saying
//! so when there is none.

use std::path::PathBuf;

/// The run folder a bench reads: `$FSM_BENCH_RUN`, else `derived/cds-2005-2011` (the real-data
/// run of `.ci/run`), else `derived/baseline` (the README's first command) — the first that
/// holds every file of `needs`.
pub fn run_dir(needs: &[&str]) -> Option<PathBuf> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let candidates = std::env::var_os("FSM_BENCH_RUN")
        .map(|d| vec![PathBuf::from(d)])
        .unwrap_or_else(|| {
            vec![
                root.join("derived/cds-2005-2011"),
                root.join("derived/baseline"),
            ]
        });
    candidates
        .into_iter()
        .find(|d| needs.iter().all(|f| d.join(f).is_file()))
}

/// [`run_dir`], or `None` after telling the reader that bench `bench` skips for want of a run.
pub fn run_dir_or_skip(needs: &[&str], bench: &str) -> Option<PathBuf> {
    let dir = run_dir(needs);
    if dir.is_none() {
        eprintln!(
            "no finished run folder (set FSM_BENCH_RUN, or run the README's first command); \
             skipping the {bench} bench"
        );
    }
    dir
}
