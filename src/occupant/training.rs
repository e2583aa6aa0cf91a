//! Real test results as the training source (`fsm fit-occupant --training tests.csv`, or
//! `[occupant] training = "tests.csv"`): one row per test or simulation with the occupant
//! configuration, the five pulse features and the measured responses.
//!
//! Columns (header row, any order, extra columns ignored): `vehicle` (car|ltv), `size`
//! (f05|m50|m95), `seat` (driver|right_front), `belt` (belted|unbelted), `airbag`
//! (available|unavailable), `delta_v_kph`, `peak_g`, `t_peak_ms`, `peak_disp_m`,
//! `t_peak_disp_ms`, `hic15`, `hic36`, `chest_g` (3 ms clip, g), `chest_d_mm`, and optionally
//! `femur_kn` (peak axial femur load of one leg, kN); without it no femur function is fitted and
//! the knee–thigh–hip region carries only its curves' zero-load risk.

use std::path::Path;

use super::approx::{Observation, FEATURES};
use super::surrogate::OccupantConfig;
use super::OccupantError;
use crate::delimited::read_frame;
use crate::domain::{Airbag, Belt, Seat, Size, VehicleClass};
use crate::table::{Columns, TableError};

/// Read a training CSV; every bad cell is an error naming the file, row and column.
pub(crate) fn read_training_csv(path: &Path) -> Result<Vec<Observation>, OccupantError> {
    let df = read_frame(path, &[]).map_err(|e| TableError::polars(path, e))?;
    let c = Columns::new(&df, path);
    let vehicle: Vec<VehicleClass> = c.label("vehicle")?;
    let size: Vec<Size> = c.label("size")?;
    let seat: Vec<Seat> = c.label("seat")?;
    let belt: Vec<Belt> = c.label("belt")?;
    let airbag: Vec<Airbag> = c.label("airbag")?;
    let mut x = Vec::new();
    for name in FEATURES {
        x.push(finite(&c, name, path)?);
    }
    let hic15 = finite(&c, "hic15", path)?;
    let hic36 = finite(&c, "hic36", path)?;
    let chest_g = finite(&c, "chest_g", path)?;
    let chest_d = finite(&c, "chest_d_mm", path)?;
    let femur = if df.column("femur_kn").is_ok() {
        Some(finite(&c, "femur_kn", path)?)
    } else {
        None
    };
    Ok((0..df.height())
        .map(|r| Observation {
            cfg: OccupantConfig {
                vehicle: vehicle[r],
                size: size[r],
                seat: seat[r],
                belt: belt[r],
                airbag: airbag[r],
            },
            x: [x[0][r], x[1][r], x[2][r], x[3][r], x[4][r]],
            hic15: hic15[r],
            hic36: hic36[r],
            chest_g: chest_g[r],
            chest_d_mm: chest_d[r],
            femur_kn: femur.as_ref().map(|f| f[r]),
        })
        .collect())
}

/// A numeric column with no nulls, NaNs or negative values.
fn finite(c: &Columns, name: &str, path: &Path) -> Result<Vec<f64>, OccupantError> {
    let v = c.f64_required(name)?;
    if let Some(i) = v.iter().position(|x| !(x.is_finite() && *x >= 0.0)) {
        return Err(TableError::Column {
            path: path.to_path_buf(),
            column: name.to_string(),
            problem: format!("row {}: {} is not a finite number ≥ 0", i + 1, v[i]),
        }
        .into());
    }
    Ok(v)
}
