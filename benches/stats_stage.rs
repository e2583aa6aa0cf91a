//! The statistics stage's own work (issue 15: ≤ 50 ms) on a finished run's inputs: its three
//! samples' factor tables, PDF fits, case weights and field tables with their design-based
//! intervals, and the fit charts — everything but reading the inputs and writing the tables.
//! Data: the first run folder `common::run_dir` finds; without one the bench says so and skips.
//! The pipeline is `pipelines/baseline.toml`, so the folder should be a run of its years and
//! samples (2005–2011, fit years 2005–2009).
//!
//!     cargo bench --bench stats_stage

mod common;

use criterion::{criterion_group, criterion_main, Criterion};
use fsm::pipeline::{Pipeline, StatsStageInputs};
use std::hint::black_box;
use std::path::PathBuf;

fn bench(c: &mut Criterion) {
    let Some(dir) =
        common::run_dir_or_skip(&["occupants.parquet", "manifest.json"], "statistics-stage")
    else {
        return;
    };
    let base = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("pipelines/baseline.toml");
    let p = Pipeline::load(&base).unwrap();
    eprintln!("statistics-stage bench on {}", dir.display());
    let inputs = StatsStageInputs::read(&dir, &p).unwrap();
    let mut g = c.benchmark_group("stats_stage");
    g.sample_size(20);
    g.bench_function("all_fit_check_samples", |b| {
        b.iter(|| black_box(&inputs).tables(&p).unwrap())
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
