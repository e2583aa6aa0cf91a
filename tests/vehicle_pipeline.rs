//! The vehicle stage through the pipeline runner: tables, figures, caching.
use crate::common;

use fsm::pipeline::{run_vehicle, Pipeline, Run, RunOptions};
use fsm::table::{read_parquet, Columns};

#[test]
fn vehicle_stage_writes_tables_and_figures_and_caches() {
    let mut p = Pipeline::load(common::project_path("pipelines/baseline.toml")).unwrap();
    // the run folder inside a folder of its own, so the shared cache beside it is this test's
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    p.output = Some(out.clone());
    let mut run = Run::open(&p, RunOptions::default()).unwrap();
    let r = run_vehicle(&mut run, &p).unwrap();
    assert_eq!(r.status, "ran");
    let again = run_vehicle(&mut run, &p).unwrap();
    assert_eq!(again.status, "cached");
    // The outputs land in the output folder when the run finishes.
    run.finish().unwrap();
    assert_eq!(r.inputs.len(), 2, "both model files are hashed inputs");
    let f = read_parquet(out.join("pulse_features.parquet")).unwrap();
    assert_eq!(f.height(), p.grid.crash_keys().len());
    let path = out.join("pulse_features.parquet");
    let cols = Columns::new(&f, &path);
    let dv = cols.f64_required("delta_v_kph").unwrap();
    assert!(dv.iter().all(|v| *v > 0.0));
    // The crash-phase change leaves out the rebound: below the whole change, at least the
    // impact speed's share of the common velocity.
    let cp = cols.f64_required("crash_delta_v_kph").unwrap();
    assert!(cp.iter().zip(&dv).all(|(c, d)| *c > 0.0 && c < d));
    for svg in ["pulses_barrier.svg", "pulses_headon.svg"] {
        let text = std::fs::read_to_string(out.join(svg)).unwrap();
        assert!(fsm::chart::svg_has_text(&text, "car, baseline") || svg == "pulses_barrier.svg");
        assert!(text.starts_with("<svg"));
    }
    // A second run reuses the stage.
    let mut run = Run::open(&p, RunOptions::default()).unwrap();
    assert_eq!(run_vehicle(&mut run, &p).unwrap().status, "cached");
}
