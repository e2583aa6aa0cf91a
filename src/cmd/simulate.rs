//! `fsm simulate <vehicle.toml> [--partner <vehicle.toml>] --speed <kph> [--out file]`: one
//! barrier or head-on crash; prints each vehicle's pulse features as JSON and optionally writes
//! the compartment pulses (CSV, or Parquet for a `.parquet` name).

use anyhow::Context;
use polars::prelude::*;
use std::path::PathBuf;

use crate::vehicle::features::FEATURE_CFC;
use crate::vehicle::simulate::check_speed_kph;
use crate::vehicle::{
    cfc_filter, pulse_features_with_speed, simulate_barrier, simulate_headon, CrashRun, SimOptions,
    VehicleModel,
};

#[derive(Debug, clap::Args)]
pub(crate) struct SimulateArgs {
    /// The subject vehicle's model file (TOML).
    pub(crate) vehicle: PathBuf,
    /// A second vehicle for a head-on crash (otherwise: rigid barrier).
    #[arg(long, value_name = "TOML")]
    pub(crate) partner: Option<PathBuf>,
    /// Impact speed of the subject, km/h (0–200: the model's range).
    #[arg(long, allow_negative_numbers = true)]
    pub(crate) speed: f64,
    /// Impact speed of the partner, km/h, 0–200 (default: the subject's).
    #[arg(long, value_name = "KPH", allow_negative_numbers = true)]
    pub(crate) partner_speed: Option<f64>,
    /// Factor on every spring force of the subject model.
    #[arg(long, default_value_t = 1.0)]
    pub(crate) stiffness: f64,
    /// Factor on every spring force of the partner model.
    #[arg(long, default_value_t = 1.0)]
    pub(crate) partner_stiffness: f64,
    /// Integrator step, s.
    #[arg(long, default_value_t = SimOptions::default().step_s)]
    pub(crate) step: f64,
    /// Record length, s.
    #[arg(long, default_value_t = SimOptions::default().end_time_s)]
    pub(crate) end_time: f64,
    /// Write the pulses here (`.csv` or `.parquet`).
    #[arg(long, value_name = "FILE")]
    pub(crate) out: Option<PathBuf>,
}

pub fn run(args: SimulateArgs) -> anyhow::Result<()> {
    // Speeds in the unit the user gave them, before any model is read.
    check_speed_kph("--speed", args.speed)?;
    if let Some(v) = args.partner_speed {
        check_speed_kph("--partner-speed", v)?;
    }
    let subject = VehicleModel::load(&args.vehicle)?.scaled(args.stiffness)?;
    let opts = SimOptions {
        step_s: args.step,
        end_time_s: args.end_time,
        ..SimOptions::default()
    };
    let run = match &args.partner {
        None => simulate_barrier(&subject, args.speed, &opts)?,
        Some(p) => {
            let partner = VehicleModel::load(p)?.scaled(args.partner_stiffness)?;
            let vb = args.partner_speed.unwrap_or(args.speed);
            simulate_headon(&subject, &partner, args.speed, vb, &opts)?
        }
    };
    let mut json = serde_json::Map::new();
    for (i, role) in ["subject", "partner"]
        .iter()
        .enumerate()
        .take(run.vehicles.len())
    {
        let v = &run.vehicles[i];
        let f = pulse_features_with_speed(&run.t_s, &v.accel_g, v.impact_speed_mps)?;
        json.insert(
            role.to_string(),
            serde_json::json!({
                "model": v.model,
                "mass_kg": v.mass_kg,
                "impact_speed_kph": v.impact_speed_mps * 3.6,
                "delta_v_kph": f.delta_v_kph,
                "peak_g": f.peak_g,
                "t_peak_ms": f.t_peak_ms,
                "peak_disp_m": f.peak_disp_m,
                "t_peak_disp_ms": f.t_peak_disp_ms,
                "peak_g_raw": f.peak_g_raw,
            }),
        );
    }
    json.insert(
        "separated_at_ms".into(),
        serde_json::json!(run.separated_at_s.map(|t| t * 1000.0)),
    );
    json.insert(
        "energy_balance_error".into(),
        serde_json::json!(run.energy.max_relative_error()),
    );
    outln!("{}", serde_json::to_string_pretty(&json)?)?;
    if let Some(out) = &args.out {
        write_pulses(&run, out).with_context(|| format!("writing {}", out.display()))?;
        eprintln!("pulses written to {}", out.display());
    }
    Ok(())
}

/// Wide table: time, then per vehicle accel (raw and CFC 60), velocity, displacement.
fn pulse_frame(run: &CrashRun) -> anyhow::Result<DataFrame> {
    let dt = run.t_s[1] - run.t_s[0];
    let mut cols = vec![Column::new("t_s".into(), &run.t_s)];
    for (i, role) in ["subject", "partner"]
        .iter()
        .enumerate()
        .take(run.vehicles.len())
    {
        let v = &run.vehicles[i];
        cols.push(Column::new(format!("{role}_accel_g").into(), &v.accel_g));
        cols.push(Column::new(
            format!("{role}_accel_g_cfc60").into(),
            cfc_filter(&v.accel_g, dt, FEATURE_CFC),
        ));
        cols.push(Column::new(
            format!("{role}_velocity_mps").into(),
            &v.velocity_mps,
        ));
        cols.push(Column::new(format!("{role}_disp_m").into(), &v.disp_m));
    }
    cols.push(Column::new(
        "contact_force_kn".into(),
        &run.contact_force_kn,
    ));
    Ok(DataFrame::new_infer_height(cols)?)
}

fn write_pulses(run: &CrashRun, out: &std::path::Path) -> anyhow::Result<()> {
    let mut df = pulse_frame(run)?;
    if out.extension().is_some_and(|e| e == "parquet") {
        crate::table::write_parquet(out, &mut df)?;
    } else {
        let mut buf = Vec::new();
        CsvWriter::new(&mut buf).finish(&mut df)?;
        crate::table::write_text(out, &String::from_utf8(buf)?)?;
    }
    Ok(())
}
