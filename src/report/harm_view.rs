//! Reading `harm.parquet`-shaped tables (harm, fleet mix steps, scenario harm) for the report.

use polars::prelude::DataFrame;

use super::frame::{f64s, strs, Res};

#[derive(Debug, Clone)]
pub struct HarmRow {
    pub(crate) mode: String,
    pub(crate) vehicle: String,
    pub(crate) partner: String,
    pub(crate) mais: i32,
    pub(crate) occupants: f64,
    pub(crate) group_occupants: f64,
}

pub(crate) fn read(df: &DataFrame) -> Res<Vec<HarmRow>> {
    let (m, v, w) = (
        strs(df, "mode")?,
        strs(df, "vehicle")?,
        strs(df, "partner")?,
    );
    let mais = f64s(df, "mais")?;
    let occ = f64s(df, "expected_occupants")?;
    let g = f64s(df, "group_occupants")?;
    Ok((0..df.height())
        .map(|i| HarmRow {
            mode: m[i].clone(),
            vehicle: v[i].clone(),
            partner: w[i].clone(),
            mais: mais[i].unwrap_or(-1.0) as i32,
            occupants: occ[i].unwrap_or(f64::NAN),
            group_occupants: g[i].unwrap_or(f64::NAN),
        })
        .collect())
}

/// The row of a group and level.
pub(crate) fn find<'a>(
    rows: &'a [HarmRow],
    m: &str,
    v: &str,
    w: &str,
    k: i32,
) -> Option<&'a HarmRow> {
    rows.iter()
        .find(|r| r.mode == m && r.vehicle == v && r.partner == w && r.mais == k)
}

/// Expected occupants of a group over AIS levels lo..=hi.
pub(crate) fn sum_levels(
    rows: &[HarmRow],
    m: &str,
    v: &str,
    w: &str,
    lo: i32,
    hi: i32,
) -> Option<f64> {
    (lo..=hi)
        .map(|k| find(rows, m, v, w, k).map(|r| r.occupants))
        .sum()
}
