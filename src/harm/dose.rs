//! Model against field by crash severity and restraint: `dose_response.parquet`.
//!
//! For every sample (all years; fit and check years apart), delta-V band × belt × air bag ×
//! vehicle cell (with `all` margins) and outcome (MAIS ≥ k, death), the model's share is
//! Σ_i p_iB P_i(outcome) / Σ_i p_iB over the cases i of the cell, with p_iB = p_i · f_iB the
//! part of case i's weight whose severity lies in band B — the band integrated over the case's
//! severity interval (the stats stage's `case_bands`), not assigned by the case's label. A
//! case's probability of death is Σ_k s_ik · P(death | MAIS k, band B) from the field
//! calibration table. Beside it: the field's design-based share and interval
//! (`field_dose.parquet`) and whether the model lies inside.

use polars::prelude::*;
use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use super::inputs::s_columns;
use super::{HarmError, ALL};
use crate::field_fit::{regions, DeathTable, FieldCalibration};
use crate::layout;
use crate::stats::dose::DoseBands;
use crate::table::Columns;

use super::validation::INTERVAL_TOLERANCE;

/// One sample's case weights and band fractions, by case id.
#[derive(Debug, Clone)]
pub(crate) struct SampleCases {
    pub(crate) sample: String,
    pub(crate) years: String,
    /// N: the sample's weighted occupants a year.
    pub(crate) environment_occupants: f64,
    /// case_id → (p, fraction in each band).
    pub(crate) cases: BTreeMap<i64, (f64, Vec<f64>)>,
    /// Band labels, in order.
    pub(crate) bands: Vec<String>,
}

/// Read `case_bands.parquet` into one [`SampleCases`] per sample, in table order.
pub(crate) fn read_case_bands(df: &DataFrame) -> Result<Vec<SampleCases>, HarmError> {
    let path = Path::new(layout::CASE_BANDS);
    let c = Columns::new(df, path);
    let sample = c.strs("sample")?;
    let years = c.strs("years")?;
    let id = c.i64("case_id")?;
    let band = c.strs("band")?;
    let p = c.f64_required("p")?;
    let n = c.f64_required("environment_occupants")?;
    let frac = c.f64_required("fraction")?;
    let mut out: Vec<SampleCases> = Vec::new();
    for r in 0..df.height() {
        let bad = |col: &str, what: &str| HarmError::Column {
            table: layout::CASE_BANDS.into(),
            column: col.into(),
            problem: format!("row {}: {what}", r + 1),
        };
        let s = sample[r].ok_or_else(|| bad("sample", "is null"))?;
        let b = band[r].ok_or_else(|| bad("band", "is null"))?;
        let i = id[r].ok_or_else(|| bad("case_id", "is null"))?;
        if !(frac[r].is_finite() && (0.0..=1.0 + 1e-12).contains(&frac[r])) {
            return Err(bad("fraction", "is not a share in [0, 1]"));
        }
        if out.last().is_none_or(|l| l.sample != s) {
            if out.iter().any(|l| l.sample == s) {
                return Err(bad("sample", "sample rows are not contiguous"));
            }
            out.push(SampleCases {
                sample: s.to_string(),
                years: years[r].unwrap_or_default().to_string(),
                environment_occupants: n[r],
                cases: BTreeMap::new(),
                bands: Vec::new(),
            });
        }
        let sc = out.last_mut().expect("pushed above");
        if !sc.bands.iter().any(|x| x == b) {
            sc.bands.push(b.to_string());
        }
        let entry = sc.cases.entry(i).or_insert((p[r], Vec::new()));
        entry.1.push(frac[r]);
    }
    for sc in &out {
        for (id, (_, f)) in &sc.cases {
            let sum: f64 = f.iter().sum();
            if f.len() != sc.bands.len() || (sum - 1.0).abs() > 1e-9 {
                return Err(HarmError::input(
                    layout::CASE_BANDS,
                    format!(
                        "sample {}, case {id}: band fractions {f:?} do not cover the {} bands once (sum {sum})",
                        sc.sample,
                        sc.bands.len()
                    ),
                ));
            }
        }
    }
    Ok(out)
}

impl SampleCases {
    /// Checked case weights `cw` (any sample's: the keys are the same) with this sample's p
    /// and annual occupants.
    pub(crate) fn case_weights(&self, cw: &DataFrame) -> Result<DataFrame, HarmError> {
        let ids = cw.column("case_id")?.i64()?;
        let mut p = Vec::with_capacity(cw.height());
        for id in ids.iter() {
            let id = id.unwrap_or_default();
            let (pi, _) = self.cases.get(&id).ok_or_else(|| {
                HarmError::input(
                    layout::CASE_BANDS,
                    format!("sample {} has no weight for case {id}", self.sample),
                )
            })?;
            p.push(*pi);
        }
        let n: Vec<f64> = p.iter().map(|x| x * self.environment_occupants).collect();
        let mut out = cw.clone();
        out.with_column(Column::new("p".into(), p))?;
        out.with_column(Column::new("annual_occupants".into(), n))?;
        Ok(out)
    }

    /// Per case, P(death | MAIS k) for k = 0..6: P(death | k, band) averaged over the bands
    /// with the case's band fractions.
    pub(crate) fn death_given_level(&self, table: &DeathTable) -> HashMap<i64, [f64; 7]> {
        let by_band = death_by_band(table, self.bands.len());
        self.cases
            .iter()
            .map(|(id, (_, f))| {
                let mut d = [0.0; 7];
                for (k, dk) in d.iter_mut().enumerate() {
                    *dk = f.iter().zip(&by_band).map(|(fb, pb)| fb * pb[k]).sum();
                }
                (*id, d)
            })
            .collect()
    }
    /// Harm vectors with the unsimulated regions' term combined in: per case the band-weighted
    /// term of its belt state (band fractions of this sample) and the minor-injury part of its
    /// crash mode, combined
    /// with the simulated regions' `s0..s6` as one more independent region. The simulated regions'
    /// vector stays beside it as `simulated_p0..6` and the term's own as `other_p0..6`, so the
    /// region-coverage table can tell them apart.
    pub(crate) fn with_other_regions(
        &self,
        hv: &DataFrame,
        term: &regions::OtherRegions,
    ) -> Result<DataFrame, HarmError> {
        check_term_bands(&self.bands, term)?;
        let path = Path::new("harm_vectors.parquet");
        let c = Columns::new(hv, path);
        let ids = c.i64("case_id")?;
        let belt = c.str("belt")?;
        let mode = c.str("mode")?;
        let s_cols = s_columns();
        let s: Vec<Vec<f64>> = s_cols
            .iter()
            .map(|n| c.f64_required(n))
            .collect::<Result<_, _>>()?;
        let mut combined: Vec<Vec<f64>> = (0..7).map(|_| Vec::with_capacity(hv.height())).collect();
        let mut other: Vec<Vec<f64>> = (0..7).map(|_| Vec::with_capacity(hv.height())).collect();
        for r in 0..hv.height() {
            let id = ids[r].unwrap_or_default();
            let (_, f) = self.cases.get(&id).ok_or_else(|| {
                HarmError::input(
                    layout::CASE_BANDS,
                    format!("no band fractions for case {id}"),
                )
            })?;
            let b = belt[r].as_deref().unwrap_or_default();
            let at_least = term.with_minor(
                term.at_least_over(f, b),
                mode[r].as_deref().unwrap_or_default(),
            );
            let sv: [f64; 7] = std::array::from_fn(|k| s[k][r]);
            let v = regions::combine(&sv, &at_least);
            let own = regions::combine(&[1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], &at_least);
            for k in 0..7 {
                combined[k].push(v[k]);
                other[k].push(own[k]);
            }
        }
        let mut out = hv.clone();
        for k in 0..7 {
            out.with_column(Column::new(format!("simulated_p{k}").into(), s[k].clone()))?;
            out.with_column(Column::new(format!("other_p{k}").into(), other[k].clone()))?;
            out.with_column(Column::new(s_cols[k].clone().into(), combined[k].clone()))?;
        }
        Ok(out)
    }
}

/// The case bands' labels must be the bands the other-regions term was fitted on.
pub(crate) fn check_term_bands(
    bands: &[String],
    term: &regions::OtherRegions,
) -> Result<(), HarmError> {
    let tb = term.bands();
    let labels: Vec<String> = (0..tb.len()).map(|b| tb.label(b)).collect();
    if labels != bands {
        return Err(HarmError::input(
            layout::CASE_BANDS,
            format!(
                "bands {bands:?}, but the field calibration's other-regions term was fitted on \
                 {labels:?} (rerun `fsm calibrate` with the run's [validation] delta_v_bands_kph)"
            ),
        ));
    }
    Ok(())
}

/// Add `d0`..`d6` (P(death | MAIS k) of each case) to joined cases.
pub(crate) fn with_death_columns(
    cases: &DataFrame,
    death: &HashMap<i64, [f64; 7]>,
) -> Result<DataFrame, HarmError> {
    let ids = cases.column("case_id")?.i64()?;
    let mut cols: Vec<Vec<f64>> = (0..7).map(|_| Vec::with_capacity(cases.height())).collect();
    for id in ids.iter() {
        let id = id.unwrap_or_default();
        let d = death.get(&id).ok_or_else(|| {
            HarmError::input(
                layout::CASE_BANDS,
                format!("no band fractions for case {id}"),
            )
        })?;
        for (k, c) in cols.iter_mut().enumerate() {
            c.push(d[k]);
        }
    }
    let mut out = cases.clone();
    for (k, c) in cols.into_iter().enumerate() {
        out.with_column(Column::new(format!("d{k}").into(), c))?;
    }
    Ok(out)
}

/// P(death | MAIS k, band b) of every band, k = 0..6: the table's lookups (by band label)
/// done once, not per case and band.
fn death_by_band(table: &DeathTable, bands: usize) -> Vec<[f64; 7]> {
    (0..bands)
        .map(|b| std::array::from_fn(|k| table.p(k as u8, b)))
        .collect()
}

/// The model's side of one cell: Σ p_iB, Σ p_iB P(MAIS ≥ k) (k = 1..6), Σ p_iB P(death).
#[derive(Debug, Clone, Default)]
struct Sums {
    weight: f64,
    at_least: [f64; 7],
    death: f64,
}

/// Cell key: (band, belt, airbag, vehicle) labels with `all` margins.
type CellKey = (String, String, String, String);

/// The model's dose-response shares of one sample: joined cases of the sample (case keys, p,
/// annual occupants, s0..s6) and its band fractions. Keys of every cell the cases reach.
fn model_cells(
    cases: &DataFrame,
    sc: &SampleCases,
    table: &DeathTable,
    term: Option<&regions::OtherRegions>,
) -> Result<HashMap<CellKey, Sums>, HarmError> {
    let path = Path::new("joined cases");
    let c = Columns::new(cases, path);
    let id = c.i64("case_id")?;
    let belt = c.strs("belt")?;
    let bag = c.strs("airbag")?;
    let veh = c.strs("vehicle")?;
    let mode = c.strs("mode")?;
    let p = c.f64_required("p")?;
    let s: Vec<Vec<f64>> = s_columns()
        .iter()
        .map(|n| c.f64_required(n))
        .collect::<Result<_, _>>()?;
    // With the unsimulated regions' term, the part of a case in band b carries band b's term
    // (the case's own vector carries the band-weighted mean, the same over all its bands).
    let simulated: Option<Vec<Vec<f64>>> = match term {
        Some(_) if cases.column("simulated_p0").is_ok() => Some(
            (0..7)
                .map(|k| c.f64_required(&format!("simulated_p{k}")))
                .collect::<Result<_, _>>()?,
        ),
        _ => None,
    };
    // Cells keyed by borrowed labels while summing (a case adds to 16 cells per band: owned keys
    // cost an allocation per label per addition), owned once at the end. Each cell's additions
    // run in the same case and band order either way.
    let mut cells: HashMap<(&str, &str, &str, &str), Sums> = HashMap::new();
    let death_p = death_by_band(table, sc.bands.len());
    // The term of each band for each belt state the cases carry, looked up once.
    let mut term_at: HashMap<&str, Vec<[f64; 6]>> = HashMap::new();
    if let Some(t) = term {
        for b in &belt {
            let key = b.unwrap_or_default();
            term_at.entry(key).or_insert_with(|| {
                (0..sc.bands.len())
                    .map(|band| t.at_least(band, key))
                    .collect()
            });
        }
    }
    for r in 0..cases.height() {
        let i = id[r].unwrap_or_default();
        let (_, f) = sc.cases.get(&i).ok_or_else(|| {
            HarmError::input(
                layout::CASE_BANDS,
                format!("sample {}: no case {i}", sc.sample),
            )
        })?;
        let own: [f64; 7] = std::array::from_fn(|k| s[k][r]);
        fn labels(v: Option<&str>) -> [&str; 2] {
            [v.unwrap_or_default(), ALL]
        }
        for (b, fb) in f.iter().enumerate() {
            let pb = p[r] * fb;
            if pb == 0.0 {
                continue;
            }
            let sk: [f64; 7] = match (&simulated, term) {
                (Some(sim), Some(t)) => {
                    let v: [f64; 7] = std::array::from_fn(|k| sim[k][r]);
                    let at = term_at[belt[r].unwrap_or_default()][b];
                    regions::combine(&v, &t.with_minor(at, mode[r].unwrap_or_default()))
                }
                _ => own,
            };
            let mut ge = [0.0; 7];
            let mut acc = 0.0;
            for k in (0..7).rev() {
                acc += sk[k];
                ge[k] = acc;
            }
            let death: f64 = (0..7).map(|k| sk[k] * death_p[b][k]).sum();
            for band in [sc.bands[b].as_str(), ALL] {
                for bl in labels(belt[r]) {
                    for ab in labels(bag[r]) {
                        for vh in labels(veh[r]) {
                            let e = cells.entry((band, bl, ab, vh)).or_default();
                            e.weight += pb;
                            for (acc, g) in e.at_least.iter_mut().zip(&ge) {
                                *acc += pb * g;
                            }
                            e.death += pb * death;
                        }
                    }
                }
            }
        }
    }
    Ok(cells
        .into_iter()
        .map(|((b, l, a, v), sums)| ((b.into(), l.into(), a.into(), v.into()), sums))
        .collect())
}

/// Columns of `dose_response.parquet`, in order.
pub(crate) const DOSE_RESPONSE_COLUMNS: [&str; 23] = [
    "sample",
    "years",
    "fit_relation",
    "band",
    "band_lo_kph",
    "band_hi_kph",
    "belt",
    "airbag",
    "vehicle",
    "outcome",
    "model_share",
    "model_occupants",
    "model_cases_weight",
    "field_share",
    "field_se",
    "ci_lo",
    "ci_hi",
    "difference",
    "in_interval",
    "field_rows",
    "field_events",
    "field_annual_occupants",
    "field_unknown_share",
];

/// One sample's model cells, from its (rated) case weights joined with the harm vectors.
pub(crate) struct SampleModel<'a> {
    pub(crate) cases: &'a SampleCases,
    pub(crate) joined: &'a DataFrame,
}

/// `dose_response.parquet`: every row of `field_dose` with the model's share beside it.
pub(crate) fn dose_response(
    field_dose: &DataFrame,
    models: &[SampleModel],
    calibration: &FieldCalibration,
) -> Result<DataFrame, HarmError> {
    let path = Path::new(layout::FIELD_DOSE);
    let c = Columns::new(field_dose, path);
    let sample = c.str("sample")?;
    let years = c.str("years")?;
    let band = c.str("band")?;
    let belt = c.str("belt")?;
    let bag = c.str("airbag")?;
    let veh = c.str("vehicle")?;
    let outcome = c.str("outcome")?;
    let share = c.f64("share")?;
    let (lo, hi) = (c.f64("ci_lo")?, c.f64("ci_hi")?);
    let mut cells: HashMap<String, (HashMap<CellKey, Sums>, f64)> = HashMap::new();
    for m in models {
        cells.insert(
            m.cases.sample.clone(),
            (
                model_cells(
                    m.joined,
                    m.cases,
                    &calibration.death,
                    calibration.other_regions.as_ref(),
                )?,
                m.cases.environment_occupants,
            ),
        );
    }
    let n = field_dose.height();
    let (mut model, mut occ, mut wsum, mut rel) = (
        Vec::with_capacity(n),
        Vec::with_capacity(n),
        Vec::with_capacity(n),
        Vec::with_capacity(n),
    );
    for r in 0..n {
        let s = sample[r].clone().unwrap_or_default();
        let y: crate::years::Years = years[r].clone().unwrap_or_default().parse().map_err(
            |e: crate::years::YearsError| HarmError::Column {
                table: layout::FIELD_DOSE.into(),
                column: "years".into(),
                problem: format!("row {}: {e}", r + 1),
            },
        )?;
        rel.push(calibration.relation(&y));
        let key: CellKey = (
            band[r].clone().unwrap_or_default(),
            belt[r].clone().unwrap_or_default(),
            bag[r].clone().unwrap_or_default(),
            veh[r].clone().unwrap_or_default(),
        );
        let got = cells
            .get(&s)
            .and_then(|(m, n)| m.get(&key).map(|x| (x, *n)));
        let o = outcome[r].clone().unwrap_or_default();
        let value = got.and_then(|(sums, _)| {
            if sums.weight <= 0.0 {
                return None;
            }
            let num = if o == "death" {
                sums.death
            } else {
                let k: usize = o
                    .trim_start_matches("mais")
                    .trim_end_matches("plus")
                    .parse()
                    .ok()?;
                *sums.at_least.get(k)?
            };
            Some(num / sums.weight)
        });
        model.push(value);
        occ.push(got.and_then(|(sums, n_env)| value.map(|v| v * sums.weight * n_env)));
        wsum.push(got.map(|(sums, _)| sums.weight));
    }
    let inside: Vec<Option<bool>> = (0..n)
        .map(|r| match (model[r], lo[r], hi[r]) {
            (Some(m), Some(a), Some(b)) => {
                Some(m >= a - INTERVAL_TOLERANCE && m <= b + INTERVAL_TOLERANCE)
            }
            _ => None,
        })
        .collect();
    let diff: Vec<Option<f64>> = (0..n).map(|r| Some(model[r]? - share[r]?)).collect();
    let out = field_dose
        .clone()
        .lazy()
        .with_columns([
            lit(Series::new("fit_relation".into(), rel)),
            lit(Series::new("model_share".into(), model)),
            lit(Series::new("model_occupants".into(), occ)),
            lit(Series::new("model_cases_weight".into(), wsum)),
            lit(Series::new("difference".into(), diff)),
            lit(Series::new("in_interval".into(), inside)),
        ])
        .rename(
            [
                "share",
                "se",
                "rows",
                "events",
                "annual_occupants",
                "unknown_share",
            ],
            [
                "field_share",
                "field_se",
                "field_rows",
                "field_events",
                "field_annual_occupants",
                "field_unknown_share",
            ],
            true,
        )
        .select(
            DOSE_RESPONSE_COLUMNS
                .iter()
                .map(|c| col(*c))
                .collect::<Vec<_>>(),
        )
        .collect()?;
    Ok(out)
}

/// The other-regions fit's inputs from a physics-only `dose_response` table (sample `sample`, every air bag
/// and vehicle): by band and belt, each band pooled over belts, and the field's all-occupant
/// MAIS 4+, 5+, 6+ shares.
#[allow(clippy::type_complexity)]
pub(crate) fn region_fit_cells(
    dose: &DataFrame,
    sample: &str,
    bands: &DoseBands,
) -> Result<
    (
        Vec<[regions::CellShares; 2]>,
        Vec<regions::CellShares>,
        ([f64; 3], [f64; 3]),
    ),
    HarmError,
> {
    let path = std::path::Path::new("dose_response.parquet");
    let c = crate::table::Columns::new(dose, path);
    let s_sample = c.str("sample")?;
    let s_band = c.str("band")?;
    let s_belt = c.str("belt")?;
    let s_bag = c.str("airbag")?;
    let s_veh = c.str("vehicle")?;
    let s_out = c.str("outcome")?;
    let model = c.f64_required("model_share")?;
    let weight = c.f64_required("model_cases_weight")?;
    let field = c.f64("field_share")?;
    let rows = c.i64("field_rows")?;
    let events = c.i64("field_events")?;
    let se = c.f64("field_se")?;
    let all = ALL;
    let missing = |message: String| HarmError::Input {
        table: "dose_response.parquet".into(),
        message,
    };
    let find = |band: &str, belt: &str| -> Result<regions::CellShares, HarmError> {
        let mut out = regions::CellShares {
            weight: 0.0,
            model: [0.0; 6],
            field_3plus: 0.0,
            field_rows: 0,
            field_high: [0.0; 3],
            field_high_se: [0.0; 3],
            field_high_events: [0; 3],
        };
        let mut seen = [false; 6];
        for r in 0..dose.height() {
            let is = |v: &Option<String>, w: &str| v.as_deref() == Some(w);
            if !(is(&s_sample[r], sample)
                && is(&s_band[r], band)
                && is(&s_belt[r], belt)
                && is(&s_bag[r], all)
                && is(&s_veh[r], all))
            {
                continue;
            }
            let Some(k) = s_out[r]
                .as_deref()
                .and_then(|o| o.strip_prefix("mais"))
                .and_then(|o| o.strip_suffix("plus"))
                .and_then(|k| k.parse::<usize>().ok())
                .filter(|k| (1..=6).contains(k))
            else {
                continue;
            };
            out.model[k - 1] = model[r];
            out.weight = weight[r];
            if k == 3 {
                out.field_3plus = field[r].unwrap_or(0.0);
                out.field_rows = rows[r].unwrap_or(0).max(0) as usize;
            }
            if k >= 4 {
                out.field_high[k - 4] = field[r].unwrap_or(0.0);
                out.field_high_se[k - 4] = se[r].unwrap_or(0.0);
                out.field_high_events[k - 4] = events[r].unwrap_or(0).max(0) as usize;
            }
            seen[k - 1] = true;
        }
        if !seen.iter().all(|&s| s) {
            return Err(missing(format!(
                "sample {sample}, band {band}, {belt}: MAIS 1+..6+ rows missing"
            )));
        }
        Ok(out)
    };
    let mut cells = Vec::new();
    let mut pooled = Vec::new();
    for b in 0..bands.len() {
        let label = bands.label(b);
        cells.push([
            find(&label, regions::BELTS[0])?,
            find(&label, regions::BELTS[1])?,
        ]);
        pooled.push(find(&label, all)?);
    }
    // the field's all-occupant shares and SEs: the `all` band × `all` belt rows
    let mut field_all = ([0.0; 3], [0.0; 3]);
    for (i, k) in (4..=6).enumerate() {
        let outcome = format!("mais{k}plus");
        let r = (0..dose.height())
            .find(|&r| {
                s_sample[r].as_deref() == Some(sample)
                    && s_band[r].as_deref() == Some(all)
                    && s_belt[r].as_deref() == Some(all)
                    && s_bag[r].as_deref() == Some(all)
                    && s_veh[r].as_deref() == Some(all)
                    && s_out[r].as_deref() == Some(outcome.as_str())
            })
            .filter(|&r| field[r].is_some())
            .ok_or_else(|| missing(format!("no field share of {outcome}")))?;
        field_all.0[i] = field[r].unwrap_or_default();
        field_all.1[i] = se[r].unwrap_or_default();
    }
    Ok((cells, pooled, field_all))
}

/// `belt_ratio.parquet`: for each sample, delta-V band (and `all`) and outcome of the field's
/// unbelted/belted ratio table, the model's ratio of its unbelted to its belted share (the
/// dose-response cells, air bag and vehicle pooled) beside the field's ratio and interval.
pub(crate) fn belt_ratios(dose: &DataFrame, field: &DataFrame) -> Result<DataFrame, HarmError> {
    let keys = || [col("sample"), col("band"), col("outcome")];
    let pooled = dose
        .clone()
        .lazy()
        .filter(col("airbag").eq(lit(ALL)).and(col("vehicle").eq(lit(ALL))));
    let side = |belt: &str, name: &str| {
        pooled.clone().filter(col("belt").eq(lit(belt))).select([
            col("sample"),
            col("band"),
            col("outcome"),
            col("years"),
            col("fit_relation"),
            col("model_share").alias(name),
        ])
    };
    let model = side("unbelted", "model_unbelted").join(
        side("belted", "model_belted").select([
            col("sample"),
            col("band"),
            col("outcome"),
            col("model_belted"),
        ]),
        keys(),
        keys(),
        JoinArgs::new(JoinType::Inner),
    );
    let lo = col("ci_lo") * lit(1.0 - super::validation::INTERVAL_TOLERANCE);
    let hi = col("ci_hi") * lit(1.0 + super::validation::INTERVAL_TOLERANCE);
    let model_ratio = when(col("model_belted").gt(lit(0.0)))
        .then(col("model_unbelted") / col("model_belted"))
        .otherwise(lit(NULL).cast(DataType::Float64));
    Ok(field
        .clone()
        .lazy()
        .drop(by_name(["years"], true, false))
        .join(model, keys(), keys(), JoinArgs::new(JoinType::Left))
        .with_column(model_ratio.alias("model_ratio"))
        .with_column(
            col("model_ratio")
                .gt_eq(lo)
                .and(col("model_ratio").lt_eq(hi))
                .alias("in_interval"),
        )
        .select([
            col("sample"),
            col("years"),
            col("fit_relation"),
            col("band"),
            col("outcome"),
            col("model_ratio"),
            col("model_unbelted"),
            col("model_belted"),
            col("ratio").alias("field_ratio"),
            col("se_log").alias("field_se_log"),
            col("ci_lo"),
            col("ci_hi"),
            col("in_interval"),
            col("rows_unbelted"),
            col("rows_belted"),
        ])
        .collect()?)
}
