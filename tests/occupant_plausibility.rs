//! The calibrated surrogate against the published dummy responses, on the vehicle stage's car
//! barrier pulses: prints the surrogate-vs-target table and asserts the checks.

use fsm::dummy::DummyTable;
use fsm::occupant::calibrate::{checks, Check};
use fsm::occupant::stage::calibration_pulses;
use fsm::occupant::SurrogateParams;
use fsm::vehicle::VehicleSettings;
use std::path::Path;

fn table() -> Vec<Check> {
    let pulses = calibration_pulses(
        &VehicleSettings::default(),
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("pipelines"),
    )
    .unwrap();
    let c = checks(
        &SurrogateParams::embedded(),
        &DummyTable::embedded(),
        &pulses,
    )
    .unwrap();
    println!("| check | condition | surrogate | target | pass |\n|---|---|---|---|---|");
    for r in &c {
        println!(
            "| {} | {} | {:.3} | {}–{} | {} |",
            r.check, r.condition, r.surrogate, r.target_low, r.target_high, r.pass
        );
    }
    c
}

#[test]
fn restraints_lower_injury_and_severity_raises_it() {
    let c = table();
    for r in &c {
        if r.check.contains("lowers") || r.check.contains("rise") {
            assert!(r.pass, "{} ({}): {}", r.check, r.condition, r.surrogate);
        }
    }
    let unbelted = c
        .iter()
        .find(|r| r.condition.contains("48 km/h, m50 driver, unbelted"))
        .unwrap();
    let band = &fsm::occupant::calibrate::CalibrationTable::embedded().targets["unbelted_48_hic36"];
    assert_eq!(unbelted.target_low, band.low);
    assert!(
        unbelted.pass && unbelted.surrogate > band.low,
        "{} against {}",
        unbelted.surrogate,
        band.low
    );
    let defl = c.iter().find(|r| r.check == "chest_d_mm").unwrap();
    assert!(defl.pass, "{}", defl.surrogate);
    // every band of the calibration table is checked, once
    let points = c
        .iter()
        .filter(|r| !r.check.contains("lowers") && !r.check.contains("rise"))
        .count();
    assert_eq!(
        points,
        fsm::occupant::calibrate::CalibrationTable::embedded()
            .targets
            .len()
    );
}

/// Every band of the calibration table (NCAP, the 5th female's ratio, FMVSS 208 unbelted) and
/// every ordering check is met by the shipped table, except the bands the calibration table
/// marks `known_miss`: those must really miss (the mark goes once a miss is fixed), and there
/// are no more than the three the physical belt damping left open.
#[test]
fn every_ncap_band_is_met_but_the_declared_misses() {
    let t = table();
    let failing: Vec<String> = t
        .iter()
        .filter(|r| !r.pass && r.known_miss.is_none())
        .map(|r| format!("{} ({}) = {:.3}", r.check, r.condition, r.surrogate))
        .collect();
    assert!(failing.is_empty(), "{failing:#?}");
    let declared: Vec<&fsm::occupant::calibrate::Check> =
        t.iter().filter(|r| r.known_miss.is_some()).collect();
    for r in &declared {
        assert!(
            !r.pass,
            "{} ({}) = {:.3} now meets its band: remove its known_miss",
            r.check, r.condition, r.surrogate
        );
    }
    assert!(declared.len() <= 3, "{} declared misses", declared.len());
    // the orderings and the FMVSS 208 limits are never declared away
    assert!(t
        .iter()
        .filter(|r| r.check.contains("lowers")
            || r.check.contains("rise")
            || r.condition.contains("unbelted"))
        .all(|r| r.pass));
}

/// The integration step of the shipped table is converged: halving it moves every point check
/// (HIC, chest g, deflection) by less than 0.5 %.
#[test]
fn halving_the_step_changes_no_check() {
    let pulses = calibration_pulses(
        &VehicleSettings::default(),
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("pipelines"),
    )
    .unwrap();
    let p = SurrogateParams::embedded();
    let mut fine = p.clone();
    fine.integration.step_s /= 2.0;
    let d = DummyTable::embedded();
    let a = checks(&p, &d, &pulses).unwrap();
    let b = checks(&fine, &d, &pulses).unwrap();
    for (x, y) in a.iter().zip(&b) {
        let rel = (x.surrogate - y.surrogate).abs() / y.surrogate.abs().max(1e-9);
        assert!(
            rel < 5e-3,
            "{} ({}): {} at step {} vs {} at half",
            x.check,
            x.condition,
            x.surrogate,
            p.integration.step_s,
            y.surrogate
        );
    }
}
