//! The stage's input contracts: `case_weights` and `harm_vectors` are checked (columns, levels,
//! probabilities) and normalised to canonical types before anything is summed, and their join
//! must cover the same cases on both sides with the same case keys.

use polars::prelude::*;
use std::path::Path;

use super::HarmError;
use crate::domain::{AgeBand, Airbag, Belt, Mode, Partner, Seat, Size, VehicleClass};
use crate::layout;
use crate::table::Columns;

/// The case-key columns shared by `case_weights` and `harm_vectors`.
pub use crate::domain::CASE_KEY_COLUMNS as CASE_KEYS;

/// Harm-vector columns s0..s6.
pub(crate) fn s_columns() -> Vec<String> {
    super::AIS_LEVELS.map(|k| format!("s{k}")).collect()
}

/// Tolerance of Σ p = 1 and of Σ_k s_k = 1 (both are sums of at most a few thousand terms).
const SUM_TOL: f64 = 1e-9;

fn cast_columns(df: &DataFrame, ints: &[&str], floats: &[&str]) -> PolarsResult<DataFrame> {
    let mut exprs = Vec::new();
    for c in ints {
        exprs.push(col(*c).cast(DataType::Int64));
    }
    for c in floats {
        exprs.push(col(*c).cast(DataType::Float64));
    }
    df.clone().lazy().with_columns(exprs).collect()
}

fn check_labels(cols: &Columns) -> Result<(), HarmError> {
    cols.label::<Mode>("mode")?;
    cols.label::<VehicleClass>("vehicle")?;
    cols.label::<Partner>("partner")?;
    cols.label::<Seat>("seat")?;
    cols.label::<Size>("size")?;
    cols.label::<Belt>("belt")?;
    cols.label::<Airbag>("airbag")?;
    cols.label::<AgeBand>("age")?;
    Ok(())
}

fn unique_ids(table: &str, ids: &[Option<i64>]) -> Result<Vec<i64>, HarmError> {
    let mut seen = std::collections::HashSet::new();
    let mut out = Vec::with_capacity(ids.len());
    for (row, id) in ids.iter().enumerate() {
        let id = id.ok_or_else(|| HarmError::Column {
            table: table.into(),
            column: "case_id".into(),
            problem: format!("is null in row {}", row + 1),
        })?;
        if !seen.insert(id) {
            return Err(HarmError::Column {
                table: table.into(),
                column: "case_id".into(),
                problem: format!("row {}: case {id} appears twice", row + 1),
            });
        }
        out.push(id);
    }
    Ok(out)
}

/// Check `case_weights` (every p finite and ≥ 0, Σ p = 1, annual_occupants = p·N, valid levels,
/// unique case ids) and return it with integer ids and float weights.
pub fn check_case_weights(df: &DataFrame) -> Result<DataFrame, HarmError> {
    let t = layout::CASE_WEIGHTS;
    let path = Path::new(t);
    let cols = Columns::new(df, path);
    unique_ids(t, &cols.i64("case_id")?)?;
    check_labels(&cols)?;
    cols.i64("speed_index")?;
    let p = cols.f64_required("p")?;
    let n = cols.f64_required("annual_occupants")?;
    for (row, (&pi, &ni)) in p.iter().zip(&n).enumerate() {
        if !(pi.is_finite() && pi >= 0.0) {
            return Err(HarmError::Column {
                table: t.into(),
                column: "p".into(),
                problem: format!("row {}: {pi} is not a probability", row + 1),
            });
        }
        if !(ni.is_finite() && ni >= 0.0) {
            return Err(HarmError::Column {
                table: t.into(),
                column: "annual_occupants".into(),
                problem: format!("row {}: {ni} is not a count", row + 1),
            });
        }
    }
    let sum_p: f64 = p.iter().sum();
    if (sum_p - 1.0).abs() > SUM_TOL {
        return Err(HarmError::input(
            t,
            format!("Σ p = {sum_p:.12}, expected 1 (±{SUM_TOL:e})"),
        ));
    }
    let total: f64 = n.iter().sum();
    for (row, (&pi, &ni)) in p.iter().zip(&n).enumerate() {
        if (ni - pi * total).abs() > SUM_TOL * total.max(1.0) {
            return Err(HarmError::Column {
                table: t.into(),
                column: "annual_occupants".into(),
                problem: format!(
                    "row {}: {ni} ≠ p · N = {pi} · {total} (annual_occupants must be p times the environment's total)",
                    row + 1
                ),
            });
        }
    }
    Ok(cast_columns(
        df,
        &["case_id", "speed_index"],
        &["p", "annual_occupants"],
    )?)
}

/// Check `harm_vectors` (unique case ids, s0..s6 in [0, 1] summing to 1) and return case_id,
/// s0..s6 and whichever case-key columns it carries.
pub(crate) fn check_harm_vectors(df: &DataFrame) -> Result<DataFrame, HarmError> {
    let t = layout::HARM_VECTORS;
    let cols = Columns::new(df, Path::new(t));
    unique_ids(t, &cols.i64("case_id")?)?;
    let s: Vec<Vec<f64>> = s_columns()
        .iter()
        .map(|c| cols.f64_required(c))
        .collect::<Result<_, _>>()?;
    for row in 0..df.height() {
        let mut sum = 0.0;
        for (k, sk) in s.iter().enumerate() {
            let v = sk[row];
            if !(v.is_finite() && (-SUM_TOL..=1.0 + SUM_TOL).contains(&v)) {
                return Err(HarmError::Column {
                    table: t.into(),
                    column: format!("s{k}"),
                    problem: format!("row {}: {v} is not a probability", row + 1),
                });
            }
            sum += v;
        }
        if (sum - 1.0).abs() > 1e-6 {
            return Err(HarmError::input(
                t,
                format!("row {}: s0..s6 sum to {sum}, expected 1", row + 1),
            ));
        }
    }
    let keys: Vec<&str> = CASE_KEYS
        .iter()
        .copied()
        .filter(|k| df.column(k).is_ok())
        .collect();
    let mut select: Vec<Expr> = vec![col("case_id").cast(DataType::Int64)];
    for k in &keys {
        select.push(if *k == "speed_index" {
            col(*k).cast(DataType::Int64)
        } else {
            col(*k)
        });
    }
    for c in s_columns() {
        select.push(col(c.as_str()).cast(DataType::Float64));
    }
    // With the unsimulated regions' term combined in, the simulated regions' own vector rides
    // along: the dose-response cells apply each band's term to it (harm::dose).
    if df.column("simulated_p0").is_ok() {
        for k in super::AIS_LEVELS {
            select.push(col(format!("simulated_p{k}").as_str()).cast(DataType::Float64));
        }
    }
    Ok(df.clone().lazy().select(select).collect()?)
}

/// Inner join of checked case weights and harm vectors on case_id, requiring both to hold the
/// same cases with the same keys: a case missing on either side is an error, never a silent drop.
pub(crate) fn join_cases(cw: &DataFrame, hv: &DataFrame) -> Result<DataFrame, HarmError> {
    let missing = |left: &DataFrame, right: &DataFrame| -> PolarsResult<Vec<i64>> {
        let anti = left
            .clone()
            .lazy()
            .join(
                right.clone().lazy(),
                [col("case_id")],
                [col("case_id")],
                JoinArgs::new(JoinType::Anti),
            )
            .select([col("case_id")])
            .collect()?;
        Ok(anti.column("case_id")?.i64()?.iter().flatten().collect())
    };
    let no_vector = missing(cw, hv)?;
    if !no_vector.is_empty() {
        return Err(HarmError::input(
            layout::HARM_VECTORS,
            format!(
                "no harm vector for {} case(s) of {}: case_id {}",
                no_vector.len(),
                layout::CASE_WEIGHTS,
                preview(&no_vector)
            ),
        ));
    }
    let no_weight = missing(hv, cw)?;
    if !no_weight.is_empty() {
        return Err(HarmError::input(
            layout::CASE_WEIGHTS,
            format!(
                "no case weight for {} case(s) of {}: case_id {} (were the two built from the same grid?)",
                no_weight.len(),
                layout::HARM_VECTORS,
                preview(&no_weight)
            ),
        ));
    }
    let hv_keys: Vec<&str> = CASE_KEYS
        .iter()
        .copied()
        .filter(|k| hv.column(k).is_ok())
        .collect();
    let rename_from: Vec<String> = hv_keys.iter().map(|k| k.to_string()).collect();
    let rename_to: Vec<String> = hv_keys.iter().map(|k| format!("{k}__hv")).collect();
    let joined = cw
        .clone()
        .lazy()
        .join(
            hv.clone().lazy().rename(rename_from, rename_to, true),
            [col("case_id")],
            [col("case_id")],
            JoinArgs::new(JoinType::Inner),
        )
        .sort(["case_id"], Default::default())
        .collect()?;
    for k in &hv_keys {
        let a = joined.column(k)?.cast(&DataType::String)?;
        let b = joined
            .column(&format!("{k}__hv"))?
            .cast(&DataType::String)?;
        let (a, b) = (a.str()?, b.str()?);
        let ids = joined.column("case_id")?.i64()?;
        for ((x, y), id) in a.iter().zip(b.iter()).zip(ids.iter()) {
            if x != y {
                return Err(HarmError::input(
                    layout::HARM_VECTORS,
                    format!(
                        "case_id {}: `{k}` is {:?} here but {:?} in {}",
                        id.unwrap_or_default(),
                        y.unwrap_or_default(),
                        x.unwrap_or_default(),
                        layout::CASE_WEIGHTS
                    ),
                ));
            }
        }
    }
    let drop: Vec<String> = hv_keys.iter().map(|k| format!("{k}__hv")).collect();
    Ok(joined.drop_many(drop))
}

fn preview(ids: &[i64]) -> String {
    let head: Vec<String> = ids.iter().take(8).map(i64::to_string).collect();
    if ids.len() > 8 {
        format!("{}, …", head.join(", "))
    } else {
        head.join(", ")
    }
}
