//! The occupant and injury stages end to end on the vehicle sweep, with a reduced design: every
//! case gets a response, the stored coefficients reproduce it, and every harm vector is a
//! probability vector; the belt and the air bag each lower the mean P(AIS 3+).

use fsm::domain::{Airbag, Belt, GridLevels, VehicleClass};
use fsm::occupant::{run, ApproxFunctions, DesignSettings, OccupantSettings};
use fsm::table::Columns;
use fsm::vehicle::{run_sweep, VehicleSettings};
use indicatif::ProgressBar;
use std::path::Path;

#[test]
fn occupant_and_injury_stages_cover_every_case() {
    let base = Path::new(env!("CARGO_MANIFEST_DIR")).join("pipelines");
    let grid = GridLevels::default();
    let vs = VehicleSettings::default();
    let bar = ProgressBar::hidden();
    let sweep = run_sweep(&vs, &grid, &base, &bar).unwrap();
    let settings = OccupantSettings {
        design: DesignSettings {
            stiffness_factors: vec![0.85, 1.0, 1.2],
            barrier_speeds_kph: vec![16.0, 32.0, 48.0, 64.0, 80.0],
            headon_speeds_kph: vec![20.0, 40.0, 60.0, 80.0],
        },
        ..Default::default()
    };
    let t = run(&settings, &vs, &grid, &sweep.pulse_features, &base, &bar).unwrap();
    assert_eq!(t.approx_fits.height(), 48 * 5);
    assert_eq!(t.occupant_response.height(), grid.cases().len());
    assert!(t.plausibility.height() > 10);

    let p = Path::new("approx_fits.parquet");
    let fits = Columns::new(&t.approx_fits, p);
    let r2 = fits.f64_required("r2").unwrap();
    let loo = fits.f64_required("loo_rmse").unwrap();
    let rmse = fits.f64_required("rmse").unwrap();
    // R² is NaN only for a response without variance, which any fit then reproduces exactly
    assert!(r2
        .iter()
        .zip(&rmse)
        .all(|(v, e)| (v.is_finite() && *v <= 1.0 + 1e-12) || (v.is_nan() && *e < 1e-6)));
    println!(
        "constant responses: {}",
        r2.iter().filter(|v| v.is_nan()).count()
    );
    // leave-one-out error is never below the in-sample error
    assert!(loo.iter().zip(&rmse).all(|(l, r)| l + 1e-12 >= *r));
    let n = fits.i64("n").unwrap();
    // per vehicle class: 3 factors × (5 barrier + 2 partners × 4 head-on) designed pulses
    assert!(n.iter().all(|v| *v == Some(3 * (5 + 2 * 4))));

    // Re-predicting from the stored coefficient table gives the stage's responses.
    let fns = ApproxFunctions::from_table(&t.approx_fits, p).unwrap();
    let again = fsm::occupant::predict_cases(&fns, &grid, &sweep.pulse_features).unwrap();
    assert!(again.equals(&t.occupant_response));

    let r = Path::new("occupant_response.parquet");
    let resp = Columns::new(&t.occupant_response, r);
    let hic = resp.f64_required("hic36").unwrap();
    assert!(hic.iter().all(|h| h.is_finite() && *h > 0.0));

    let hv = fsm::injury::run(&Default::default(), &t.occupant_response).unwrap();
    assert_eq!(hv.height(), grid.cases().len());
    let c = Columns::new(&hv, Path::new("harm_vectors.parquet"));
    let s: Vec<Vec<f64>> = (0..7)
        .map(|k| c.f64_required(&format!("s{k}")).unwrap())
        .collect();
    for i in 0..hv.height() {
        let sum: f64 = s.iter().map(|col| col[i]).sum();
        assert!((sum - 1.0).abs() < 1e-12 && s.iter().all(|col| col[i] >= 0.0));
    }
    // Over the whole grid, each restraint lowers the mean P(AIS 3+) of the harm vectors, in
    // each vehicle class: the air bag for belted and unbelted occupants, the belt with and
    // without an air bag.
    let belt: Vec<Belt> = c.label("belt").unwrap();
    let bag: Vec<Airbag> = c.label("airbag").unwrap();
    let vehicle: Vec<VehicleClass> = c.label("vehicle").unwrap();
    let mean_p3 = |v: VehicleClass, b: Belt, a: Airbag| {
        let rows: Vec<usize> = (0..hv.height())
            .filter(|&i| vehicle[i] == v && belt[i] == b && bag[i] == a)
            .collect();
        rows.iter()
            .map(|&i| s[3..].iter().map(|col| col[i]).sum::<f64>())
            .sum::<f64>()
            / rows.len() as f64
    };
    for v in [VehicleClass::Car, VehicleClass::Ltv] {
        let p = |b, a| mean_p3(v, b, a);
        let (bb, bn) = (
            p(Belt::Belted, Airbag::Available),
            p(Belt::Belted, Airbag::Unavailable),
        );
        let (ub, un) = (
            p(Belt::Unbelted, Airbag::Available),
            p(Belt::Unbelted, Airbag::Unavailable),
        );
        println!(
            "{v}: mean P(AIS 3+) belted {bb:.3} / {bn:.3}, unbelted {ub:.3} / {un:.3} (bag / none)"
        );
        assert!(bb < bn && ub < un, "{v}: the air bag must lower P(AIS 3+)");
        assert!(bb < ub && bn < un, "{v}: the belt must lower P(AIS 3+)");
    }
    println!(
        "{}",
        fsm::occupant::approx::quality_markdown(&t.approx_fits).unwrap()
    );
}
