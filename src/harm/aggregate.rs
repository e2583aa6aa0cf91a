//! Harm by group: expected annual occupants at each AIS level, Σ_i N p_i s_ik over the cases of a
//! group, for the total environment, by mode, by vehicle, by mode × vehicle and, for head-on
//! crashes, by subject vehicle × partner. Marginalised columns hold `all` (the field tables'
//! convention, so single-vehicle groups have partner `all`).

use polars::prelude::*;

use super::inputs::s_columns;
use super::{HarmError, AIS_LEVELS, ALL};

/// One grouping of the harm table: the columns kept, and an optional row filter.
struct Grouping {
    keys: &'static [&'static str],
    headon_only: bool,
}

const GROUPINGS: [Grouping; 5] = [
    Grouping {
        keys: &[],
        headon_only: false,
    },
    Grouping {
        keys: &["mode"],
        headon_only: false,
    },
    Grouping {
        keys: &["vehicle"],
        headon_only: false,
    },
    Grouping {
        keys: &["mode", "vehicle"],
        headon_only: false,
    },
    Grouping {
        keys: &["mode", "vehicle", "partner"],
        headon_only: true,
    },
];

const GROUP_COLUMNS: [&str; 3] = ["mode", "vehicle", "partner"];

/// Columns of `harm.parquet`, in order.
pub(crate) const HARM_COLUMNS: [&str; 8] = [
    "mode",
    "vehicle",
    "partner",
    "mais",
    "expected_occupants",
    "share",
    "group_occupants",
    "expected_deaths",
];

/// The harm table of joined cases (case keys, `annual_occupants`, s0..s6, and optionally
/// d0..d6 = P(death | MAIS k) of each case), long format: one row per group and AIS level with
/// `expected_occupants`, `share` (of the group's occupants; null for a group with none),
/// `group_occupants` and `expected_deaths` (deaths among the occupants at that level; null
/// without d columns).
///
/// The sums run in Rust over the cases in `case_id` order with compensated summation
/// ([`crate::table::stable_sum`]), so identical inputs give identical bits whatever the thread
/// count (a Polars group-by sum may add in a different order from run to run).
pub(crate) fn harm_table(cases: &DataFrame) -> Result<DataFrame, HarmError> {
    let cases = cases.sort(["case_id"], Default::default())?;
    let n = cases.height();
    let annual: Vec<f64> = f64_values(&cases, "annual_occupants")?;
    let s_cols = s_columns();
    let mut value_names: Vec<String> = Vec::with_capacity(s_cols.len() + 1);
    let mut frame = cases.select(GROUP_COLUMNS)?;
    for (k, c) in s_cols.iter().enumerate() {
        let s = f64_values(&cases, c)?;
        let contribution: Vec<f64> = (0..n).map(|i| annual[i] * s[i]).collect();
        let name = format!("c{k}");
        frame.with_column(Column::new(name.as_str().into(), contribution))?;
        value_names.push(name);
    }
    let has_death = cases.column("d0").is_ok();
    if has_death {
        for (k, c) in s_cols.iter().enumerate() {
            let s = f64_values(&cases, c)?;
            let d = f64_values(&cases, &format!("d{k}"))?;
            let deaths: Vec<f64> = (0..n).map(|i| annual[i] * s[i] * d[i]).collect();
            let name = format!("e{k}");
            frame.with_column(Column::new(name.as_str().into(), deaths))?;
            value_names.push(name);
        }
    }
    frame.with_column(Column::new("group_occupants".into(), annual))?;
    value_names.push("group_occupants".into());
    let values: Vec<&str> = value_names.iter().map(String::as_str).collect();
    let headon = crate::domain::Mode::HeadOn.to_string();
    let headon_rows = frame
        .column("mode")?
        .str()?
        .iter()
        .map(|m| m == Some(headon.as_str()))
        .collect::<BooleanChunked>();
    let headon_frame = frame.filter(&headon_rows)?;

    let (mut mode, mut vehicle, mut partner) = (Vec::new(), Vec::new(), Vec::new());
    let (mut mais, mut expected, mut share, mut group_occ, mut deaths) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let n_levels = s_cols.len();
    for g in GROUPINGS.iter() {
        let source = if g.headon_only { &headon_frame } else { &frame };
        // groups in sorted label order, as the table's documented order
        let sums = crate::table::GroupSums::new(source, g.keys, &values)?;
        for (key, total) in sums.keys.iter().zip(&sums.sums) {
            let label = |c: &str| -> String {
                match g.keys.iter().position(|k| *k == c) {
                    Some(i) => key[i].clone().unwrap_or_default(),
                    None => ALL.to_string(),
                }
            };
            let group = total[total.len() - 1];
            for k in AIS_LEVELS {
                let c = total[k as usize];
                mode.push(label("mode"));
                vehicle.push(label("vehicle"));
                partner.push(label("partner"));
                mais.push(k);
                expected.push(c);
                share.push((group > 0.0).then(|| c / group));
                group_occ.push(group);
                deaths.push(has_death.then(|| total[n_levels + k as usize]));
            }
        }
    }
    Ok(DataFrame::new_infer_height(vec![
        Column::new(HARM_COLUMNS[0].into(), mode),
        Column::new(HARM_COLUMNS[1].into(), vehicle),
        Column::new(HARM_COLUMNS[2].into(), partner),
        Column::new(HARM_COLUMNS[3].into(), mais),
        Column::new(HARM_COLUMNS[4].into(), expected),
        Column::new(HARM_COLUMNS[5].into(), share),
        Column::new(HARM_COLUMNS[6].into(), group_occ),
        Column::new(HARM_COLUMNS[7].into(), deaths),
    ])?)
}

/// A float column's values (nulls are not expected: the inputs were checked).
fn f64_values(df: &DataFrame, name: &str) -> Result<Vec<f64>, HarmError> {
    Ok(df
        .column(name)?
        .cast(&DataType::Float64)?
        .f64()?
        .iter()
        .map(|v| v.unwrap_or(0.0))
        .collect())
}
