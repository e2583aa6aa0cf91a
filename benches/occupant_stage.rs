//! The occupant stage cold, as a run without a cache entry trains it: the designed pulses of
//! the embedded default design, every surrogate run on them, the fits with their leave-one-out
//! errors, the plausibility checks and every case's prediction, on the default grid.
use criterion::{criterion_group, criterion_main, Criterion};
use fsm::domain::GridLevels;
use fsm::occupant::OccupantSettings;
use fsm::vehicle::{run_sweep, VehicleSettings};
use indicatif::ProgressBar;
use std::hint::black_box;
use std::path::PathBuf;

fn benches(c: &mut Criterion) {
    let base = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("pipelines");
    let vs = VehicleSettings::default();
    let grid = GridLevels::default();
    let bar = ProgressBar::hidden();
    let sweep = run_sweep(&vs, &grid, &base, &bar).unwrap();
    let settings = OccupantSettings::default();
    c.bench_function("occupant_stage_cold_default_design", |b| {
        b.iter(|| {
            fsm::occupant::run(
                black_box(&settings),
                &vs,
                &grid,
                &sweep.pulse_features,
                &base,
                &bar,
            )
            .unwrap()
        })
    });
}

criterion_group! {
    name = occupant;
    config = Criterion::default().sample_size(10);
    targets = benches
}
criterion_main!(occupant);
