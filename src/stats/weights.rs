//! The case weights p_i of eq. (3): the product of the seven factors for every case of the grid,
//! checked to be non-negative and to sum to 1 within 1e-12, and `case_weights.parquet`.

use polars::prelude::*;
use std::collections::HashMap;

use super::binned::Fitted;
use super::cpt::FactorTable;
use super::dose::{DoseBands, Sample};
use super::settings::{Factor, Var};
use super::speed::SubjectDv;
use super::StatsError;
use crate::domain::{Case, CrashKey, Label};

/// The largest |Σ p − 1| accepted.
pub(crate) const SUM_TOLERANCE: f64 = 1e-12;

/// One case's weight.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct CaseWeight {
    pub(crate) case: Case,
    pub(crate) impact_speed_kph: f64,
    pub(crate) delta_v_kph: f64,
    pub(crate) p: f64,
}

/// Every case's row in each factor table. The rows follow from the grid and the tables'
/// conditioning alone — every sample's tables have the same (given, level) rows in the same
/// order — so a run builds the lookup once ([`super::Prepared`] keeps it) rather than formatting
/// and hashing 4,320 cases × 8 factor keys anew for every sample and replicate.
#[derive(Debug)]
pub(crate) struct CaseKeys {
    /// The tables the keys were built for: factor and key variables, in order.
    tables: Vec<(Factor, Vec<Var>)>,
    /// Each table's rows' (given, level), in order: a table with other rows gets fresh keys.
    rows: Vec<Vec<(String, String)>>,
    n_cases: usize,
    /// `row[t][i]`: case i's row in table t, `None` where the table has no row for its key.
    row: Vec<Vec<Option<usize>>>,
}

impl CaseKeys {
    pub(crate) fn new(cases: &[Case], tables: &[&FactorTable]) -> CaseKeys {
        CaseKeys {
            tables: Self::shape(tables),
            rows: tables
                .iter()
                .map(|t| {
                    t.row_keys()
                        .map(|(g, l)| (g.to_string(), l.to_string()))
                        .collect()
                })
                .collect(),
            n_cases: cases.len(),
            row: tables
                .iter()
                .map(|t| {
                    let index = t.row_index();
                    cases
                        .iter()
                        .map(|c| {
                            let (given, level) = t.key_of(c);
                            index.get(&(given.as_str(), level.as_str())).copied()
                        })
                        .collect()
                })
                .collect(),
        }
    }

    fn shape(tables: &[&FactorTable]) -> Vec<(Factor, Vec<Var>)> {
        tables
            .iter()
            .map(|t| (t.factor, t.key_vars.clone()))
            .collect()
    }

    /// Whether these keys belong to `tables` (factors, key variables and rows) over `n_cases`
    /// cases.
    fn fits(&self, tables: &[&FactorTable], n_cases: usize) -> bool {
        self.n_cases == n_cases
            && self.tables.len() == tables.len()
            && self
                .tables
                .iter()
                .zip(tables)
                .all(|((f, v), t)| *f == t.factor && *v == t.key_vars)
            && self.rows.iter().zip(tables).all(|(rows, t)| {
                rows.len() == t.rows.len()
                    && rows
                        .iter()
                        .zip(t.row_keys())
                        .all(|((g, l), (tg, tl))| g == tg && l == tl)
            })
    }
}

/// p_i for every case, looking the factors up by `keys` (built anew if they are another
/// table set's); an error names the case and factor when a probability is missing.
pub(crate) fn case_weights(
    cases: &[Case],
    tables: &[&FactorTable],
    dvs: &[SubjectDv],
    keys: &CaseKeys,
) -> Result<Vec<CaseWeight>, StatsError> {
    let fresh;
    let keys = if keys.fits(tables, cases.len()) {
        keys
    } else {
        fresh = CaseKeys::new(cases, tables);
        &fresh
    };
    let dv: HashMap<CrashKey, &SubjectDv> = dvs.iter().map(|d| (d.key, d)).collect();
    let mut out = Vec::with_capacity(cases.len());
    for (i, c) in cases.iter().enumerate() {
        let mut p = 1.0;
        for (t, row) in tables.iter().zip(&keys.row) {
            p *= row[i].map(|r| t.rows[r].probability).ok_or_else(|| {
                StatsError::Weights(format!(
                    "case {}: factor `{}` has no probability for level `{}`",
                    c.case_id,
                    t.factor.as_str(),
                    t.factor.level_of_case(c)
                ))
            })?;
        }
        let d = dv.get(&c.crash).ok_or_else(|| {
            StatsError::Weights(format!("case {}: no subject delta-V", c.case_id))
        })?;
        if !(p.is_finite() && p >= 0.0) {
            return Err(StatsError::Weights(format!(
                "case {}: p = {p} is not a probability",
                c.case_id
            )));
        }
        out.push(CaseWeight {
            case: *c,
            impact_speed_kph: d.impact_speed_kph,
            delta_v_kph: d.delta_v_kph,
            p,
        });
    }
    // Neumaier-compensated sum, so the check measures the weights, not the summation.
    let (mut sum, mut comp) = (0.0f64, 0.0f64);
    for w in &out {
        let t = sum + w.p;
        comp += if sum.abs() >= w.p.abs() {
            (sum - t) + w.p
        } else {
            (w.p - t) + sum
        };
        sum = t;
    }
    let total = sum + comp;
    if (total - 1.0).abs() > SUM_TOLERANCE {
        return Err(StatsError::Weights(format!(
            "case weights sum to {total}, not 1 within {SUM_TOLERANCE:e}"
        )));
    }
    Ok(out)
}

/// The severity interval (bin) of every crash key: the speed factor's rows, in the order its
/// band fractions were computed.
fn bins_by_key(speed: &Fitted) -> HashMap<CrashKey, (f64, f64)> {
    speed
        .band_fractions
        .iter()
        .zip(&speed.table.rows)
        .map(|((k, _), r)| {
            (
                *k,
                (
                    r.bin_lo.unwrap_or(f64::NAN),
                    r.bin_hi.unwrap_or(f64::INFINITY),
                ),
            )
        })
        .collect()
}

/// `case_weights.parquet`; `annual` = N, the weighted occupants per year. `speed` is the speed
/// factor the weights were built with (its bins are the cases' severity intervals).
pub(crate) fn to_frame(w: &[CaseWeight], speed: &Fitted, annual: f64) -> PolarsResult<DataFrame> {
    let bins = bins_by_key(speed);
    let bin = |w: &CaseWeight| bins.get(&w.case.crash).copied();
    df!(
        "case_id" => w.iter().map(|w| w.case.case_id as i32).collect::<Vec<_>>(),
        "mode" => w.iter().map(|w| w.case.crash.mode.as_str()).collect::<Vec<_>>(),
        "vehicle" => w.iter().map(|w| w.case.crash.vehicle.as_str()).collect::<Vec<_>>(),
        "partner" => w.iter().map(|w| w.case.crash.partner.as_str()).collect::<Vec<_>>(),
        "speed_index" => w.iter().map(|w| w.case.crash.speed_index as i32).collect::<Vec<_>>(),
        "impact_speed_kph" => w.iter().map(|w| w.impact_speed_kph).collect::<Vec<_>>(),
        "delta_v_kph" => w.iter().map(|w| w.delta_v_kph).collect::<Vec<_>>(),
        "severity_lo_kph" => w.iter().map(|w| bin(w).map(|b| b.0)).collect::<Vec<_>>(),
        "severity_hi_kph" => w.iter().map(|w| bin(w).map(|b| b.1).filter(|h| h.is_finite())).collect::<Vec<_>>(),
        "seat" => w.iter().map(|w| w.case.seat.as_str()).collect::<Vec<_>>(),
        "size" => w.iter().map(|w| w.case.size.as_str()).collect::<Vec<_>>(),
        "belt" => w.iter().map(|w| w.case.belt.as_str()).collect::<Vec<_>>(),
        "airbag" => w.iter().map(|w| w.case.airbag.as_str()).collect::<Vec<_>>(),
        "age" => w.iter().map(|w| w.case.age.as_str()).collect::<Vec<_>>(),
        "p" => w.iter().map(|w| w.p).collect::<Vec<_>>(),
        "annual_occupants" => w.iter().map(|w| w.p * annual).collect::<Vec<_>>(),
    )
}

/// One sample's case weights and band fractions.
pub(crate) struct SampleWeights<'a> {
    pub(crate) sample: &'a Sample,
    pub(crate) weights: &'a [CaseWeight],
    pub(crate) fractions: &'a [(CrashKey, Vec<f64>)],
    /// N: the sample's weighted occupants per year.
    pub(crate) annual: f64,
}

/// `case_bands.parquet`: for every sample, case and dose-response band, the case's weight p,
/// the share `fraction` of it whose severity falls in the band (Σ over bands = 1), and
/// `p_band` = p · fraction.
pub(crate) fn case_bands_frame<'a>(
    samples: impl Iterator<Item = SampleWeights<'a>>,
    bands: &DoseBands,
) -> PolarsResult<DataFrame> {
    let (mut sample, mut years, mut id, mut band) = (vec![], vec![], vec![], vec![]);
    let (mut p, mut n, mut frac, mut pb) = (vec![], vec![], vec![], vec![]);
    let labels: Vec<String> = (0..bands.len()).map(|b| bands.label(b)).collect();
    for s in samples {
        let f: HashMap<CrashKey, &Vec<f64>> = s.fractions.iter().map(|(k, v)| (*k, v)).collect();
        let start = id.len();
        for w in s.weights {
            let fr = f.get(&w.case.crash).ok_or_else(
                || polars_err!(ComputeError: "case {} has no band fractions", w.case.case_id),
            )?;
            for (b, &x) in fr.iter().enumerate() {
                id.push(w.case.case_id as i32);
                band.push(labels.get(b).map_or("", String::as_str));
                p.push(w.p);
                n.push(s.annual);
                frac.push(x);
                pb.push(w.p * x);
            }
        }
        // one run of the sample's name and years over its rows
        sample.push((s.sample.name, id.len() - start));
        years.push((s.sample.years.to_string(), id.len() - start));
    }
    let sample = crate::table::text_runs("sample", sample.iter().copied())?;
    let years = crate::table::text_runs("years", years.iter().map(|(y, n)| (y.as_str(), *n)))?;
    DataFrame::new_infer_height(vec![
        sample,
        years,
        Column::new("case_id".into(), id),
        Column::new("band".into(), band),
        Column::new("p".into(), p),
        Column::new("environment_occupants".into(), n),
        Column::new("fraction".into(), frac),
        Column::new("p_band".into(), pb),
    ])
}
