//! The harm stage's own work with and without the fleet-mix sweep, on a finished run's tables:
//! the difference over the sweep's steps is the cost of one step (issue 15: ≤ 20 ms).
//! Data: the first run folder `common::run_dir` finds (`$FSM_BENCH_RUN`, else the real-data
//! run of `.ci/run`, else the README's first command's); without one the bench says so and skips.
//!
//!     cargo bench --bench fleet_mix

mod common;

use criterion::{criterion_group, criterion_main, Criterion};
use fsm::field_fit::FieldCalibration;
use fsm::harm::{self, HarmInputs};
use fsm::pipeline::Pipeline;
use fsm::table::read_parquet;
use std::hint::black_box;
use std::path::PathBuf;

fn bench(c: &mut Criterion) {
    let Some(dir) =
        common::run_dir_or_skip(&["harm_vectors.parquet", "case_bands.parquet"], "fleet-mix")
    else {
        return;
    };
    let read = |name: &str| read_parquet(dir.join(name)).unwrap();
    let (cw, hv) = (read("case_weights.parquet"), read("harm_vectors.parquet"));
    let (mais, dose, bands) = (
        read("field_mais.parquet"),
        read("field_dose.parquet"),
        read("case_bands.parquet"),
    );
    let calibration = FieldCalibration::embedded();
    let inputs = HarmInputs {
        case_weights: &cw,
        harm_vectors: &hv,
        field_mais: &mais,
        field_dose: &dose,
        case_bands: &bands,
        calibration: &calibration,
    };
    let base = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("pipelines/baseline.toml");
    let sweep = Pipeline::load(&base).unwrap().harm;
    let mut none = sweep.clone();
    none.fleet_mix.ltv_shares.clear();
    let steps = sweep.fleet_mix.ltv_shares.len() + 1;
    eprintln!(
        "fleet-mix bench on {}: {steps} steps (the shares and the baseline); one step = \
         (with − without) / {steps}",
        dir.display()
    );
    let mut g = c.benchmark_group("harm_stage");
    g.sample_size(20);
    g.bench_function("without_fleet_mix", |b| {
        b.iter(|| harm::run(black_box(&none), &inputs).unwrap())
    });
    g.bench_function("with_fleet_mix", |b| {
        b.iter(|| harm::run(black_box(&sweep), &inputs).unwrap())
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
