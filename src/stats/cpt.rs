//! Weighted conditional probability tables of the discrete factors of eq. (3), the cell lookup
//! with small-cell fallback shared with the fitted factors, and the long `cpt.parquet` rows.
//!
//! A factor's cells are the distinct values of its conditioning variables over the grid's cases;
//! its levels in a cell are the grid's levels there. Rows whose level is unknown are left out of
//! the denominator (reported as `unknown_share`); rows whose level is known but not in the grid
//! are left out too (`excluded_share`). A cell with fewer than `min_cell_rows` rows of known level
//! uses its parent margin (the cell without its last conditioning variable), and says so.

use std::borrow::Cow;
use std::collections::{BTreeMap, HashMap};

use super::input::Occ;
use super::settings::{Factor, Var};
use crate::domain::{AgeBand, Case, Label};

/// One row of `cpt.parquet`.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct CptRow {
    pub(crate) factor: Factor,
    /// The conditioning cell, "var=value,…" ("" for none).
    pub(crate) given: String,
    pub(crate) level: String,
    pub(crate) probability: f64,
    /// Rows of known level behind the probability (in the margin used).
    pub(crate) rows: usize,
    /// Σ RATWGT of this level in the margin used (for fitted factors: of all usable rows).
    pub(crate) weight: f64,
    /// Rows of known level in the cell itself.
    pub(crate) cell_rows: usize,
    pub(crate) unknown_share: f64,
    pub(crate) excluded_share: f64,
    /// The cell the probability comes from (differs from `given` after a fallback).
    pub(crate) margin: String,
    pub(crate) fallback: bool,
    /// "field" for a weighted share, otherwise the fitted family.
    pub(crate) model: String,
    pub(crate) bin_lo: Option<f64>,
    pub(crate) bin_hi: Option<f64>,
    /// The bin's representative value (subject delta-V, dummy stature).
    pub(crate) value: Option<f64>,
    pub(crate) delta_v_source: Option<String>,
    /// |quadrature − CDF difference| of the bin.
    pub(crate) quadrature_check: Option<f64>,
}

/// "var=value,…" of a cell.
pub(crate) fn given_string(vars: &[Var], values: &[&str]) -> String {
    // built in one buffer: the case keys format 4,320 cases × 8 factors of these
    let mut s = String::with_capacity(16 * vars.len());
    for (i, (v, x)) in vars.iter().zip(values).enumerate() {
        if i > 0 {
            s.push(',');
        }
        s.push_str(v.as_str());
        s.push('=');
        s.push_str(x);
    }
    s
}

pub(crate) fn case_values(vars: &[Var], c: &Case) -> Vec<&'static str> {
    vars.iter().map(|v| v.of_case(c)).collect()
}

/// Whether an occupant is in the cell (vars[..k] = values[..k]).
pub(crate) fn in_cell(o: &Occ, vars: &[Var], values: &[&str]) -> bool {
    vars.iter()
        .zip(values)
        .all(|(v, x)| v.of_occ(o).is_some_and(|s| same_label(s, x)))
}

/// String equality for short labels, tested for every row against every cell: the same static
/// label is one pointer, and otherwise a few bytes compared in place beat a library call.
fn same_label(a: &str, b: &str) -> bool {
    std::ptr::eq(a, b) || a.as_bytes().iter().eq(b.as_bytes())
}

/// The margin a cell resolves to: how many conditioning variables are kept, and its rows.
pub(crate) struct Resolved<'a> {
    pub(crate) kept: usize,
    pub(crate) rows: Vec<&'a Occ>,
    pub(crate) cell_rows: usize,
}

impl Resolved<'_> {
    pub(crate) fn fallback(&self, n_vars: usize) -> bool {
        self.kept < n_vars
    }
}

/// Drop trailing conditioning variables until the cell has `min_rows` usable rows (or none are
/// left to drop). `rows` of the result are every occupant of the margin (usable or not).
pub(crate) fn resolve<'a>(
    occ: &'a [Occ],
    vars: &[Var],
    values: &[&str],
    usable: impl Fn(&Occ) -> bool,
    min_rows: usize,
) -> Resolved<'a> {
    let mut cell_rows = None;
    for kept in (0..=vars.len()).rev() {
        let rows: Vec<&Occ> = occ
            .iter()
            .filter(|o| in_cell(o, &vars[..kept], &values[..kept]))
            .collect();
        let n = rows.iter().filter(|o| usable(o)).count();
        let cell = *cell_rows.get_or_insert(n);
        if n >= min_rows || kept == 0 {
            return Resolved {
                kept,
                rows,
                cell_rows: cell,
            };
        }
    }
    unreachable!("the loop returns at kept = 0")
}

/// A factor's probabilities, looked up by (given, level) from a case.
#[derive(Debug, Clone)]
pub(crate) struct FactorTable {
    pub(crate) factor: Factor,
    /// The variables forming the lookup key from a case.
    pub(crate) key_vars: Vec<Var>,
    pub(crate) rows: Vec<CptRow>,
}

impl FactorTable {
    pub(crate) fn new(factor: Factor, key_vars: Vec<Var>, rows: Vec<CptRow>) -> FactorTable {
        FactorTable {
            factor,
            key_vars,
            rows,
        }
    }

    /// A case's lookup key (given, level) in this table.
    pub(crate) fn key_of(&self, c: &Case) -> (String, String) {
        (
            given_string(&self.key_vars, &case_values(&self.key_vars, c)),
            self.factor.level_of_case(c),
        )
    }

    /// Each row's (given, level), in row order.
    pub(crate) fn row_keys(&self) -> impl Iterator<Item = (&str, &str)> {
        self.rows
            .iter()
            .map(|r| (r.given.as_str(), r.level.as_str()))
    }

    /// The row of each (given, level); a key given twice names its last row.
    pub(crate) fn row_index(&self) -> HashMap<(&str, &str), usize> {
        self.row_keys().enumerate().map(|(i, k)| (k, i)).collect()
    }
}

/// An occupant's level of a discrete factor (`None` = unknown).
/// Borrowed where the level is a label, so that testing every row against a cell allocates
/// only for the one composite level.
fn level_of_occ(f: Factor, o: &Occ) -> Option<Cow<'static, str>> {
    match f {
        Factor::Mode => Some(o.mode.as_str().into()),
        Factor::VehiclePartner => Some(format!("{},{}", o.vehicle, o.partner).into()),
        Factor::Seat => Some(o.seat.as_str().into()),
        Factor::Belt => o.belt.map(|b| b.as_str().into()),
        Factor::Airbag => o.airbag.map(|b| b.as_str().into()),
        Factor::Age => o.age.map(|a| AgeBand::of_years(a).as_str().into()),
        Factor::Speed | Factor::Size => None,
    }
}

/// Cells of a factor over the grid: conditioning values → the grid's levels there (grid order).
pub(crate) fn grid_cells(
    f: Factor,
    vars: &[Var],
    cases: &[Case],
) -> BTreeMap<Vec<&'static str>, Vec<String>> {
    let mut cells: BTreeMap<Vec<&'static str>, Vec<String>> = BTreeMap::new();
    for c in cases {
        let levels = cells.entry(case_values(vars, c)).or_default();
        let l = f.level_of_case(c);
        if !levels.contains(&l) {
            levels.push(l);
        }
    }
    cells
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("factor `{factor}`, cell `{given}`: no field rows with a known level in the whole table")]
pub struct EmptyFactor {
    pub(crate) factor: &'static str,
    pub(crate) given: String,
}

/// The weighted CPT of a discrete factor.
pub(crate) fn discrete(
    f: Factor,
    vars: &[Var],
    occ: &[Occ],
    cases: &[Case],
    min_rows: usize,
) -> Result<FactorTable, EmptyFactor> {
    let mut out = Vec::new();
    for (values, levels) in grid_cells(f, vars, cases) {
        let known = |o: &Occ| level_of_occ(f, o).is_some_and(|l| levels.iter().any(|x| *x == l));
        let r = resolve(occ, vars, &values, known, min_rows);
        let given = given_string(vars, &values);
        let mut w_level = vec![0.0; levels.len()];
        let mut n_level = vec![0usize; levels.len()];
        let (mut w_unknown, mut w_outside) = (0.0, 0.0);
        for o in &r.rows {
            match level_of_occ(f, o) {
                None => w_unknown += o.weight,
                Some(l) => match levels.iter().position(|x| *x == l) {
                    Some(i) => {
                        w_level[i] += o.weight;
                        n_level[i] += 1;
                    }
                    None => w_outside += o.weight,
                },
            }
        }
        let w_known: f64 = w_level.iter().sum();
        let n_known: usize = n_level.iter().sum();
        if n_known == 0 {
            return Err(EmptyFactor {
                factor: f.as_str(),
                given,
            });
        }
        let w_all = w_known + w_unknown + w_outside;
        let margin = given_string(&vars[..r.kept], &values[..r.kept]);
        for (i, l) in levels.iter().enumerate() {
            out.push(CptRow {
                factor: f,
                given: given.clone(),
                level: l.clone(),
                probability: w_level[i] / w_known,
                rows: n_known,
                weight: w_level[i],
                cell_rows: r.cell_rows,
                unknown_share: w_unknown / w_all,
                excluded_share: w_outside / w_all,
                margin: margin.clone(),
                fallback: r.fallback(vars.len()),
                model: "field".into(),
                bin_lo: None,
                bin_hi: None,
                value: None,
                delta_v_source: None,
                quadrature_check: None,
            });
        }
    }
    Ok(FactorTable::new(f, vars.to_vec(), out))
}

#[cfg(test)]
mod tests {
    use super::super::input::testdata::{frame, row};
    use super::super::input::Occupants;
    use super::*;
    use crate::domain::GridLevels;

    #[test]
    fn belt_by_seat_is_the_weighted_share_with_unknowns_out_of_the_denominator() {
        let mut rows = Vec::new();
        for i in 0..40 {
            let mut r = row();
            r.w = 1.0 + i as f64;
            r.belt = match i % 4 {
                0 => None,
                1 => Some("unbelted"),
                _ => Some("belted"),
            };
            rows.push(r);
        }
        let occ = Occupants::from_frame(&frame(&rows)).unwrap().rows;
        let cases = GridLevels::default().cases();
        let t = discrete(Factor::Belt, &[Var::Seat], &occ, &cases, 5).unwrap();
        let w = |k: usize| -> f64 { (0..40).filter(|i| i % 4 == k).map(|i| 1.0 + i as f64).sum() };
        let (unk, unb, bel) = (w(0), w(1), w(2) + w(3));
        let driver: Vec<&CptRow> = t.rows.iter().filter(|r| r.given == "seat=driver").collect();
        let b = driver.iter().find(|r| r.level == "belted").unwrap();
        assert!((b.probability - bel / (bel + unb)).abs() < 1e-15);
        assert!((b.unknown_share - unk / (unk + unb + bel)).abs() < 1e-15);
        assert_eq!(b.rows, 30);
        assert!(!b.fallback);
        // No right-front rows at all: falls back to the table margin, and says so.
        let rf = t
            .rows
            .iter()
            .find(|r| r.given == "seat=right_front" && r.level == "belted")
            .unwrap();
        assert!(rf.fallback && rf.margin.is_empty() && rf.cell_rows == 0);
        assert!((rf.probability - b.probability).abs() < 1e-15);
    }

    #[test]
    fn empty_factor_is_an_error() {
        let mut r = row();
        r.airbag = None;
        let occ = Occupants::from_frame(&frame(&[r])).unwrap().rows;
        let cases = GridLevels::default().cases();
        assert!(discrete(Factor::Airbag, &[Var::Seat], &occ, &cases, 1).is_err());
    }
}
