//! `field_mais.parquet`: the weighted field distribution of MAIS 0..6 for every group the
//! validation compares against (all; by mode; by vehicle; by mode × vehicle; head-on by
//! vehicle × partner), with design-based standard errors and t intervals (see [`super::survey`]).
//!
//! MAIS 7 (injured, severity unknown) and missing MAIS are left out of each share's denominator
//! and reported as `unknown_share`. `annual_occupants` is share × the group's weighted occupants
//! per year (unknowns included, i.e. assuming they are distributed like the known rows).
//! `at_least_*` give the share of MAIS ≥ the row's level (AIS 3+ at level 3) estimated as its
//! own indicator, so its interval is exact rather than a bound built from the levels' SEs.

use polars::prelude::*;

use super::dose::Sample;
use super::input::Occupants;
use crate::domain::{GridLevels, Label, Mode, Partner, VehicleClass};

/// A field group; `None` = "all".
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Group {
    pub(crate) mode: Option<Mode>,
    pub(crate) vehicle: Option<VehicleClass>,
    pub(crate) partner: Option<Partner>,
}

/// The groups, in table order.
pub(crate) fn groups(grid: &GridLevels) -> Vec<Group> {
    let g = |mode, vehicle, partner| Group {
        mode,
        vehicle,
        partner,
    };
    let mut out = vec![g(None, None, None)];
    out.extend(grid.modes.iter().map(|&m| g(Some(m), None, None)));
    out.extend(grid.vehicles.iter().map(|&v| g(None, Some(v), None)));
    for &m in &grid.modes {
        out.extend(grid.vehicles.iter().map(|&v| g(Some(m), Some(v), None)));
    }
    if grid.modes.contains(&Mode::HeadOn) {
        for &v in &grid.vehicles {
            out.extend(
                grid.vehicles
                    .iter()
                    .map(|&p| g(Some(Mode::HeadOn), Some(v), Some(Partner::from(p)))),
            );
        }
    }
    out
}

/// One row of `field_mais.parquet`.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct FieldRow {
    /// The sample (`all`, `fit`, `check`) and its accident years.
    pub(crate) sample: &'static str,
    pub(crate) years: String,
    pub(crate) group: Group,
    pub(crate) mais: u8,
    pub(crate) share: Option<f64>,
    pub(crate) share_se: Option<f64>,
    pub(crate) ci_lo: Option<f64>,
    pub(crate) ci_hi: Option<f64>,
    pub(crate) annual_occupants: Option<f64>,
    pub(crate) rows: usize,
    pub(crate) unknown_share: f64,
    /// Share of MAIS ≥ this level, with its own design-based SE and interval (not a sum of the
    /// levels' SEs: the indicator of "at least" is estimated directly).
    pub(crate) at_least: Option<f64>,
    pub(crate) at_least_se: Option<f64>,
    pub(crate) at_least_ci_lo: Option<f64>,
    pub(crate) at_least_ci_hi: Option<f64>,
}

/// Every group × MAIS 0..6 of one sample (its occupants, `occ`, and years).
pub(crate) fn field_rows(
    sample: &Sample,
    occ: &Occupants,
    grid: &GridLevels,
    confidence: f64,
) -> Vec<FieldRow> {
    let n_years = sample.years.len();
    let all_rows = occ.design_rows();
    let design = all_rows.design();
    let mut out = Vec::new();
    for g in groups(grid) {
        // The group's rows alone (`RowSubset`): the same estimates and SEs as the sample's.
        let members: Vec<usize> = (0..occ.rows.len())
            .filter(|&i| {
                let o = &occ.rows[i];
                g.mode.is_none_or(|m| o.mode == m)
                    && g.vehicle.is_none_or(|v| o.vehicle == v)
                    && g.partner.is_none_or(|p| o.partner == p)
            })
            .collect();
        let subset = design.subset(&members);
        let design = subset.design();
        let rows_of = || members.iter().map(|&i| &occ.rows[i]);
        let known: Vec<f64> = rows_of()
            .map(|o| f64::from(u8::from(o.mais.is_some_and(|k| k <= 6))))
            .collect();
        let (mut w_group, mut w_known) = (0.0, 0.0);
        for (o, &k) in rows_of().zip(&known) {
            w_group += o.weight;
            w_known += o.weight * k;
        }
        let unknown_share = if w_group > 0.0 {
            1.0 - w_known / w_group
        } else {
            0.0
        };
        for level in 0..=6u8 {
            let y: Vec<f64> = rows_of()
                .zip(&known)
                .map(|(o, &k)| k * f64::from(u8::from(o.mais == Some(level))))
                .collect();
            let rows = y.iter().filter(|v| **v > 0.0).count();
            let r = design.ratio(&y, &known);
            let share = (w_known > 0.0).then_some(r.estimate);
            let ci = r.interval(confidence);
            let y_ge: Vec<f64> = rows_of()
                .zip(&known)
                .map(|(o, &k)| k * f64::from(u8::from(o.mais.is_some_and(|m| m >= level))))
                .collect();
            let r_ge = design.ratio(&y_ge, &known);
            let at_least = share.and(Some(r_ge.estimate));
            let ci_ge = r_ge.interval(confidence);
            out.push(FieldRow {
                sample: sample.name,
                years: sample.years.to_string(),
                group: g,
                mais: level,
                share,
                share_se: share.and(r.se),
                ci_lo: share.and(ci.map(|c| c.0)),
                ci_hi: share.and(ci.map(|c| c.1)),
                annual_occupants: share.map(|s| s * w_group / n_years as f64),
                rows,
                unknown_share: unknown_share.max(0.0),
                at_least,
                at_least_se: at_least.and(r_ge.se),
                at_least_ci_lo: at_least.and(ci_ge.map(|c| c.0)),
                at_least_ci_hi: at_least.and(ci_ge.map(|c| c.1)),
            });
        }
    }
    out
}

pub(crate) fn to_frame(rows: &[FieldRow]) -> PolarsResult<DataFrame> {
    let all = |v: Option<&'static str>| v.unwrap_or("all");
    df!(
        "sample" => rows.iter().map(|r| r.sample).collect::<Vec<_>>(),
        "years" => rows.iter().map(|r| r.years.as_str()).collect::<Vec<_>>(),
        "mode" => rows.iter().map(|r| all(r.group.mode.map(Label::as_str))).collect::<Vec<_>>(),
        "vehicle" => rows.iter().map(|r| all(r.group.vehicle.map(Label::as_str))).collect::<Vec<_>>(),
        "partner" => rows.iter().map(|r| all(r.group.partner.map(Label::as_str))).collect::<Vec<_>>(),
        "mais" => rows.iter().map(|r| i32::from(r.mais)).collect::<Vec<_>>(),
        "share" => rows.iter().map(|r| r.share).collect::<Vec<_>>(),
        "share_se" => rows.iter().map(|r| r.share_se).collect::<Vec<_>>(),
        "ci_lo" => rows.iter().map(|r| r.ci_lo).collect::<Vec<_>>(),
        "ci_hi" => rows.iter().map(|r| r.ci_hi).collect::<Vec<_>>(),
        "annual_occupants" => rows.iter().map(|r| r.annual_occupants).collect::<Vec<_>>(),
        "rows" => rows.iter().map(|r| r.rows as i64).collect::<Vec<_>>(),
        "unknown_share" => rows.iter().map(|r| r.unknown_share).collect::<Vec<_>>(),
        "at_least_share" => rows.iter().map(|r| r.at_least).collect::<Vec<_>>(),
        "at_least_se" => rows.iter().map(|r| r.at_least_se).collect::<Vec<_>>(),
        "at_least_ci_lo" => rows.iter().map(|r| r.at_least_ci_lo).collect::<Vec<_>>(),
        "at_least_ci_hi" => rows.iter().map(|r| r.at_least_ci_hi).collect::<Vec<_>>(),
    )
}

#[cfg(test)]
mod tests {
    use super::super::input::testdata::{frame, row};
    use super::*;

    #[test]
    fn default_grid_has_the_validation_groups() {
        let g = groups(&GridLevels::default());
        // all + 2 modes + 2 vehicles + 4 mode×vehicle + 4 head-on vehicle×partner.
        assert_eq!(g.len(), 13);
        assert!(g
            .iter()
            .all(|g| g.partner.is_none() || g.mode == Some(Mode::HeadOn)));
    }

    #[test]
    fn shares_sum_to_one_and_unknowns_are_reported() {
        let mut rows = Vec::new();
        for i in 0..60 {
            let mut r = row();
            r.psu = i % 6;
            r.w = 1.0 + (i % 7) as f64;
            r.mais = match i % 10 {
                0 => None,
                1 => Some(7),
                k => Some(k % 4),
            };
            if i % 3 == 0 {
                r.mode = "headon";
                r.partner = "ltv";
            }
            rows.push(r);
        }
        let occ = Occupants::from_frame(&frame(&rows)).unwrap();
        let sample = Sample {
            name: "all",
            years: crate::years::Years::new(vec![2005, 2006]).unwrap(),
        };
        let t = field_rows(&sample, &occ, &GridLevels::default(), 0.95);
        assert_eq!(t.len(), 13 * 7);
        let all: Vec<&FieldRow> = t
            .iter()
            .filter(|r| r.group.mode.is_none() && r.group.vehicle.is_none())
            .collect();
        let s: f64 = all.iter().filter_map(|r| r.share).sum();
        assert!((s - 1.0).abs() < 1e-12);
        // Unknown share: weights of rows with MAIS null or 7.
        let w = |f: &dyn Fn(usize) -> bool| -> f64 {
            (0..60)
                .filter(|&i| f(i))
                .map(|i| 1.0 + (i % 7) as f64)
                .sum()
        };
        let unk = w(&|i| i % 10 <= 1) / w(&|_| true);
        assert!((all[0].unknown_share - unk).abs() < 1e-12);
        // Annual occupants add up to the group's weight per year.
        let ann: f64 = all.iter().filter_map(|r| r.annual_occupants).sum();
        assert!((ann - w(&|_| true) / 2.0).abs() < 1e-9);
        // LTV groups are empty: nulls, not 0/0.
        let ltv = t
            .iter()
            .find(|r| r.group.vehicle == Some(VehicleClass::Ltv) && r.group.mode.is_none())
            .unwrap();
        assert!(ltv.share.is_none() && ltv.rows == 0);
        // "At least" shares: 1 at level 0, the sum of the shares above, and an SE of its own
        // that is no larger than the sum of the levels' SEs (the bound the report once used).
        for (k, r) in all.iter().enumerate() {
            let above: f64 = all[k..].iter().filter_map(|q| q.share).sum();
            assert!((r.at_least.unwrap() - above).abs() < 1e-12);
            let se_sum: f64 = all[k..].iter().filter_map(|q| q.share_se).sum();
            assert!(r.at_least_se.unwrap() <= se_sum + 1e-15);
            let (lo, hi) = (r.at_least_ci_lo.unwrap(), r.at_least_ci_hi.unwrap());
            assert!(lo <= r.at_least.unwrap() && r.at_least.unwrap() <= hi);
        }
        assert!((all[0].at_least.unwrap() - 1.0).abs() < 1e-12);
        assert!(all[0].at_least_se.unwrap() < 1e-12);
        assert!(ltv.at_least.is_none());
        let df = to_frame(&t).unwrap();
        assert_eq!(df.width(), 17);
    }
}
