//! The stage's figures (the paper's figures 12–13): car and LTV barrier pulses, and the car–LTV
//! head-on pulses with the baseline and the reduced-stiffness LTV.

use std::path::Path;

use super::features::FEATURE_CFC;
use super::filter::cfc_filter;
use super::settings::VehicleSettings;
use super::simulate::{simulate_barrier, simulate_headon, CrashRun};
use super::sweep::load_model;
use super::VehicleError;
use crate::chart::{LineChart, Series, SeriesKind};
use crate::domain::VehicleClass;

/// File name of the barrier-pulse figure.
pub(crate) const BARRIER_SVG: &str = "pulses_barrier.svg";
/// File name of the head-on figure.
pub(crate) const HEADON_SVG: &str = "pulses_headon.svg";

/// (time ms, CFC 60 g) points of vehicle `which` of a run.
fn points(run: &CrashRun, which: usize) -> Vec<(f64, f64)> {
    let dt = run.t_s[1] - run.t_s[0];
    let a = cfc_filter(&run.vehicles[which].accel_g, dt, FEATURE_CFC);
    run.t_s.iter().map(|t| t * 1000.0).zip(a).collect()
}

fn chart(title: String, series: Vec<Series>) -> LineChart {
    LineChart {
        title,
        x_label: "time after contact (ms)".into(),
        y_label: "compartment deceleration, CFC 60 (g)".into(),
        series,
        // from contact; the axis ends where the pulses have died out (report::chart::Style)
        x_range: None,
        ..Default::default()
    }
}

/// The two figures as (file name, SVG).
pub(crate) fn pulse_figures(
    settings: &VehicleSettings,
    base_dir: &Path,
) -> Result<Vec<(String, String)>, VehicleError> {
    let opts = settings.sim_options();
    let car = load_model(settings, VehicleClass::Car, base_dir)?;
    let ltv = load_model(settings, VehicleClass::Ltv, base_dir)?;
    let vb = settings.figure_barrier_kph;
    let rc = simulate_barrier(&car, vb, &opts)?;
    let rl = simulate_barrier(&ltv, vb, &opts)?;
    let barrier = chart(
        format!("Rigid barrier at {vb} km/h"),
        vec![
            Series::new("car", SeriesKind::Line, points(&rc, 0), 0),
            Series::new("LTV", SeriesKind::Line, points(&rl, 0), 1),
        ],
    );
    let vh = settings.figure_headon_kph;
    let k = settings.figure_ltv_stiffness;
    let soft = ltv.scaled(k)?;
    let base = simulate_headon(&car, &ltv, vh, vh, &opts)?;
    let modified = simulate_headon(&car, &soft, vh, vh, &opts)?;
    let headon = chart(
        format!("Car–LTV head-on, {vh} + {vh} km/h: baseline and LTV stiffness ×{k}"),
        vec![
            Series::new("car, baseline", SeriesKind::Line, points(&base, 0), 0),
            Series::new("LTV, baseline", SeriesKind::Line, points(&base, 1), 1),
            Series::new(
                format!("car, LTV ×{k}"),
                SeriesKind::Dashed,
                points(&modified, 0),
                0,
            ),
            Series::new(
                format!("LTV ×{k}"),
                SeriesKind::Dashed,
                points(&modified, 1),
                1,
            ),
        ],
    );
    let trimmed = crate::chart::Style {
        trim_quiet_tail: true,
        ..Default::default()
    };
    Ok(vec![
        (
            BARRIER_SVG.to_string(),
            barrier.to_svg_styled(800, 480, &trimmed)?,
        ),
        (
            HEADON_SVG.to_string(),
            headon.to_svg_styled(800, 480, &trimmed)?,
        ),
    ])
}
