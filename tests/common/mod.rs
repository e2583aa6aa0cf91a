//! Shared helpers of the integration tests.
#![allow(dead_code)]

use std::path::PathBuf;

/// The real NASS CDS folder beside the project (`../shared/data/nass-cds`, or `$FSM_CDS_DIR`).
///
/// Where it is absent (a user's fresh clone) real-data tests skip with a printed notice; with
/// `FSM_REQUIRE_REAL_DATA=1` (set by `.ci/run`) they fail instead.
pub fn real_data_dir() -> Option<PathBuf> {
    let dir = std::env::var_os("FSM_CDS_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data/nass-cds")
        });
    if dir.join("oa2005.csv").is_file() {
        return Some(dir);
    }
    if std::env::var("FSM_REQUIRE_REAL_DATA").as_deref() == Ok("1") {
        panic!(
            "FSM_REQUIRE_REAL_DATA=1 but the real NASS CDS data is not at {}",
            dir.display()
        );
    }
    eprintln!(
        "notice: real NASS CDS data not found at {}; skipping this real-data test",
        dir.display()
    );
    None
}

/// Path of a file in the project.
pub fn project_path(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(rel)
}

/// The statistics stage on an occupants table with its default settings, the default grid and
/// the vehicle stage's default speeds (momentum stand-in severities), one sample.
pub fn stats_default(
    occupants: &polars::prelude::DataFrame,
    years: &[u16],
) -> fsm::stats::StatsTables {
    let v = fsm::vehicle::VehicleSettings::default();
    let speeds = fsm::stats::speed::Speeds {
        single: v.barrier_speeds_kph.clone(),
        headon: v.headon_speeds_kph.clone(),
    };
    let years = fsm::years::Years::new(years.to_vec()).expect("years");
    let validation = fsm::stats::ValidationSettings::default();
    let inputs = fsm::stats::StatsInputs {
        occupants,
        pulse_features: None,
        years: &years,
        validation: &validation,
        impact_speeds: &speeds,
    };
    fsm::stats::run(
        &fsm::stats::StatsSettings::default(),
        &fsm::domain::GridLevels::default(),
        &inputs,
        &indicatif::ProgressBar::hidden(),
    )
    .expect("statistics stage")
}
