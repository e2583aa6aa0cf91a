//! The harm stage's sums for many case weights at once: what a survey-design replicate needs.
//!
//! A [`Plan`] holds everything that does not depend on the case weights — each case's row, its
//! labels, its harm-table groups, its harm vector, the other-regions term and the death table by
//! band — built once per run from the full sample's tables. A replicate's tables are then a few
//! weighted sums over plain arrays ([`Plan::parse`], [`Plan::harm`], [`Plan::validation`],
//! [`Plan::dose`], [`Plan::fleet_mix`]), with the same operations in the same order as the
//! Polars path ([`super::run_parts`]), so they give the same bits; Polars only builds the small
//! output frames. Weight settings other than none (`[harm.weights]` rates, a fleet share) are
//! applied by the Polars path's own function and read back.

use std::collections::{BTreeMap, HashMap};

use polars::prelude::*;

use super::aggregate::HARM_COLUMNS;
use super::compare::TABLE2_COLUMNS;
use super::fleet_mix::FLEET_MIX_COLUMNS;
use super::{HarmError, HarmSettings, AIS_LEVELS, ALL};
use crate::domain::{Airbag, Belt, Label, Mode, VehicleClass};
use crate::field_fit::{regions, FieldCalibration};
use crate::layout;
use crate::table::stable_sum;

/// AIS levels of a harm vector.
const LEVELS: usize = 7;

/// One group of the harm table: its labels and its cases (rows, in case order).
#[derive(Debug, Clone)]
struct Group {
    labels: [String; 3],
    members: Vec<usize>,
}

/// Label vocabulary of one case key: each distinct value's index, `all` last.
#[derive(Debug, Clone, Default)]
struct Vocab {
    labels: Vec<String>,
}

impl Vocab {
    fn of(values: &[String]) -> (Vocab, Vec<usize>) {
        let mut v = Vocab::default();
        let idx = values.iter().map(|x| v.index_or_push(x)).collect();
        v.labels.push(ALL.to_string());
        (v, idx)
    }
    fn index_or_push(&mut self, x: &str) -> usize {
        match self.labels.iter().position(|l| l == x) {
            Some(i) => i,
            None => {
                self.labels.push(x.to_string());
                self.labels.len() - 1
            }
        }
    }
    fn all(&self) -> usize {
        self.labels.len() - 1
    }
    fn find(&self, x: &str) -> Option<usize> {
        self.labels.iter().position(|l| l == x)
    }
}

/// What every replicate shares: see the module doc.
pub(crate) struct Plan {
    /// Case ids in case order (ascending), and each id's row.
    ids: Vec<i64>,
    row: HashMap<i64, usize>,
    vehicle_ltv: Vec<bool>,
    partner_ltv: Vec<bool>,
    headon: Vec<bool>,
    mode: Vec<String>,
    /// The harm vectors as simulated (before the other-regions term).
    sim: Vec<[f64; LEVELS]>,
    /// Every group of the harm table, in its row order.
    groups: Vec<Group>,
    group_index: HashMap<[String; 3], usize>,
    /// Belt, air bag and vehicle of each case, as indices into their vocabularies.
    belt: (Vocab, Vec<usize>),
    airbag: (Vocab, Vec<usize>),
    vehicle: (Vocab, Vec<usize>),
    /// Bands of the case-band fractions.
    bands: usize,
    /// With the other-regions term: its P(AIS ≥ k) by belt index and band.
    term: Option<Vec<Vec<[f64; 6]>>>,
    /// With the term: each case's minor-injury probability (its crash mode's).
    minor: Vec<f64>,
    /// P(death | MAIS k, band b): `death[b][k]`.
    death: Vec<[f64; LEVELS]>,
    /// The case weights are used as they are (no `[harm.weights]` change).
    identity_weights: bool,
    /// The belt and air-bag rates as array steps, when they are the only weight settings
    /// (with a fleet share too, [`Plan::adjusted`] takes the Polars path).
    rate_steps: Option<Vec<RateStep>>,
    settings: HarmSettings,
}

/// One `[harm.weights]` rate on arrays, as [`super::weights::set_level_rate`] applies it: each
/// cell of every other case variable keeps its mass, of which the rated level gets `rate` and
/// the other levels the rest in proportion to their weights (equally if they have none).
struct RateStep {
    column: &'static str,
    level: &'static str,
    rate: f64,
    /// Whether each case row has the rated level.
    target: Vec<bool>,
    /// Each case row's cell of every other case variable, and the number of cells.
    cell: Vec<usize>,
    cells: usize,
}

impl RateStep {
    /// The step for `column` = `level` at `rate` over the checked case weights `cw`, sorted by
    /// case id (the plan's case rows).
    fn new(
        cw: &DataFrame,
        column: &'static str,
        level: &'static str,
        rate: f64,
    ) -> Result<RateStep, HarmError> {
        let text = |c: &str| -> Result<Vec<String>, HarmError> {
            let col = cw.column(c)?.cast(&DataType::String)?;
            Ok(col
                .str()?
                .iter()
                .map(|v| v.unwrap_or_default().to_string())
                .collect())
        };
        let target: Vec<bool> = text(column)?.iter().map(|v| v == level).collect();
        let others: Vec<Vec<String>> = super::inputs::CASE_KEYS
            .iter()
            .filter(|k| **k != column)
            .map(|k| text(k))
            .collect::<Result<_, _>>()?;
        let mut index: HashMap<Vec<&str>, usize> = HashMap::new();
        let cell = (0..target.len())
            .map(|i| {
                let key: Vec<&str> = others.iter().map(|c| c[i].as_str()).collect();
                let next = index.len();
                *index.entry(key).or_insert(next)
            })
            .collect();
        Ok(RateStep {
            column,
            level,
            rate,
            target,
            cell,
            cells: index.len(),
        })
    }

    /// `w` with the rate applied; the same checks and arithmetic as the Polars path, the cell
    /// sums in the table's row order.
    fn apply(&self, w: &Weights, ids: &[i64]) -> Result<Weights, HarmError> {
        let (column, level, rate) = (self.column, self.level, self.rate);
        if !(0.0..=1.0).contains(&rate) {
            return Err(HarmError::Settings(format!(
                "rate {rate} for `{column}` = {level} is not in [0, 1]"
            )));
        }
        let total = stable_sum(w.order.iter().map(|&i| w.annual[i]));
        let mut members: Vec<Vec<usize>> = vec![Vec::new(); self.cells];
        for &i in &w.order {
            members[self.cell[i]].push(i);
        }
        let sums: Vec<(f64, f64, usize, usize)> = members
            .iter()
            .map(|m| {
                let n_t = m.iter().filter(|&&i| self.target[i]).count();
                (
                    stable_sum(m.iter().map(|&i| w.p[i])),
                    stable_sum(m.iter().map(|&i| if self.target[i] { 0.0 } else { w.p[i] })),
                    n_t,
                    m.len() - n_t,
                )
            })
            .collect();
        let mut p = vec![0.0; w.p.len()];
        for &i in &w.order {
            let (mass, other_mass, n_t, n_o) = sums[self.cell[i]];
            super::weights::rate_applies(ids[i], column, level, rate, n_t, n_o)?;
            p[i] = if self.target[i] {
                mass * rate
            } else if other_mass > 0.0 {
                mass * (1.0 - rate) * w.p[i] / other_mass
            } else {
                mass * (1.0 - rate) / n_o as f64
            };
        }
        let annual = p.iter().map(|&x| x * total).collect();
        Ok(Weights {
            p,
            annual,
            order: w.order.clone(),
        })
    }
}

/// Case weights by case row, and the row of each of the table's rows (its order).
#[derive(Debug, Clone)]
pub(crate) struct Weights {
    p: Vec<f64>,
    annual: Vec<f64>,
    order: Vec<usize>,
}

/// One sample of a replicate's `case_bands`.
#[derive(Debug, Clone)]
struct SampleRows {
    name: String,
    environment_occupants: f64,
    p: Vec<f64>,
    /// `fractions[row * bands + b]`.
    fractions: Vec<f64>,
    bands: Vec<String>,
}

/// A replicate's statistics as arrays: the case weights and every sample's band weights (any
/// plan over the same cases and bands reads them alike).
pub(crate) struct Rows {
    weights: Weights,
    samples: Vec<SampleRows>,
}

/// [`Rows`] under one plan: with the per-case harm and death vectors they imply.
pub(crate) struct Parsed<'r> {
    rows: &'r Rows,
    s: Vec<[f64; LEVELS]>,
    d: Vec<[f64; LEVELS]>,
}

/// The harm table's sums: per group, occupants and deaths at each level and the group's
/// occupants.
#[derive(Debug, Clone)]
pub(crate) struct HarmSums {
    totals: Vec<[f64; 2 * LEVELS + 1]>,
}

fn f64s(df: &DataFrame, name: &str) -> Result<Vec<f64>, HarmError> {
    let c = df.column(name)?.cast(&DataType::Float64)?;
    c.f64()?
        .iter()
        .enumerate()
        .map(|(i, v)| {
            v.ok_or_else(|| HarmError::Column {
                table: "replicate".into(),
                column: name.into(),
                problem: format!("is null in row {}", i + 1),
            })
        })
        .collect()
}

fn opt_f64s(df: &DataFrame, name: &str) -> Result<Vec<Option<f64>>, HarmError> {
    Ok(df
        .column(name)?
        .cast(&DataType::Float64)?
        .f64()?
        .iter()
        .collect())
}

fn i64s(df: &DataFrame, name: &str) -> Result<Vec<Option<i64>>, HarmError> {
    Ok(df
        .column(name)?
        .cast(&DataType::Int64)?
        .i64()?
        .iter()
        .collect())
}

fn strs(df: &DataFrame, name: &str) -> Result<Column, HarmError> {
    Ok(df.column(name)?.cast(&DataType::String)?)
}

impl Plan {
    /// The plan of one harm evaluation (`settings`, `harm_vectors`, `calibration`) for the case
    /// weights of `case_weights` and the bands of `case_bands` (the full sample's: the
    /// replicates' cover the same cases). `None` where the lean path does not apply (harm
    /// vectors that already carry a combined term); the caller then uses the Polars path.
    pub(crate) fn new(
        settings: &HarmSettings,
        harm_vectors: &DataFrame,
        calibration: &FieldCalibration,
        case_weights: &DataFrame,
        case_bands: &DataFrame,
    ) -> Result<Option<Plan>, HarmError> {
        if harm_vectors.column("simulated_p0").is_ok() {
            return Ok(None);
        }
        let cw = super::inputs::check_case_weights(case_weights)?;
        let hv = super::inputs::check_harm_vectors(harm_vectors)?;
        let cw = cw.sort(["case_id"], Default::default())?;
        let ids: Vec<i64> = i64s(&cw, "case_id")?.into_iter().flatten().collect();
        let row: HashMap<i64, usize> = ids.iter().enumerate().map(|(i, &id)| (id, i)).collect();
        let text = |c: &str| -> Result<Vec<String>, HarmError> {
            let col = strs(&cw, c)?;
            Ok(col
                .str()?
                .iter()
                .map(|v| v.unwrap_or_default().to_string())
                .collect())
        };
        let (mode, vehicle, partner) = (text("mode")?, text("vehicle")?, text("partner")?);
        let (belt, airbag) = (text("belt")?, text("airbag")?);
        let mut sim = vec![[0.0; LEVELS]; ids.len()];
        let mut seen = vec![false; ids.len()];
        let hv_ids = i64s(&hv, "case_id")?;
        let hv_s: Vec<Vec<f64>> = super::inputs::s_columns()
            .iter()
            .map(|c| f64s(&hv, c))
            .collect::<Result<_, _>>()?;
        for (r, id) in hv_ids.iter().enumerate() {
            let id = id.unwrap_or_default();
            let i = *row.get(&id).ok_or_else(|| {
                HarmError::input(
                    layout::CASE_WEIGHTS,
                    format!("no case weight for case {id} of {}", layout::HARM_VECTORS),
                )
            })?;
            sim[i] = std::array::from_fn(|k| hv_s[k][r]);
            seen[i] = true;
        }
        if let Some(i) = seen.iter().position(|s| !s) {
            return Err(HarmError::input(
                layout::HARM_VECTORS,
                format!("no harm vector for case {}", ids[i]),
            ));
        }
        let samples = super::dose::read_case_bands(case_bands)?;
        let all = samples
            .iter()
            .find(|s| s.sample == "all")
            .ok_or_else(|| HarmError::input(layout::CASE_BANDS, "has no sample `all`"))?;
        let bands = all.bands.len();
        let (belt_vocab, belt_idx) = Vocab::of(&belt);
        let with_term = !settings.simulated_regions_only && calibration.other_regions.is_some();
        let term = match (&calibration.other_regions, with_term) {
            (Some(t), true) => {
                super::dose::check_term_bands(&all.bands, t)?;
                Some(
                    belt_vocab
                        .labels
                        .iter()
                        .map(|b| (0..bands).map(|band| t.at_least(band, b)).collect())
                        .collect(),
                )
            }
            _ => None,
        };
        let minor: Vec<f64> = match (&calibration.other_regions, with_term) {
            (Some(t), true) => mode.iter().map(|m| t.minor(m)).collect(),
            _ => vec![0.0; mode.len()],
        };
        let death = (0..bands)
            .map(|b| std::array::from_fn(|k| calibration.death.p(k as u8, b)))
            .collect();
        // The harm table's groups, as `aggregate::harm_table` forms them.
        let headon_label = Mode::HeadOn.to_string();
        let headon: Vec<bool> = mode.iter().map(|m| *m == headon_label).collect();
        let keys_of = [&mode, &vehicle, &partner];
        let mut groups = Vec::new();
        for (keys, headon_only) in [
            (&[][..], false),
            (&[0][..], false),
            (&[1][..], false),
            (&[0, 1][..], false),
            (&[0, 1, 2][..], true),
        ] {
            let mut index: BTreeMap<Vec<&str>, Vec<usize>> = BTreeMap::new();
            for i in (0..ids.len()).filter(|&i| !headon_only || headon[i]) {
                let key: Vec<&str> = keys
                    .iter()
                    .map(|&c: &usize| keys_of[c][i].as_str())
                    .collect();
                index.entry(key).or_default().push(i);
            }
            for (key, members) in index {
                let labels = std::array::from_fn(|c| match keys.iter().position(|&k| k == c) {
                    Some(j) => key[j].to_string(),
                    None => ALL.to_string(),
                });
                groups.push(Group { labels, members });
            }
        }
        let group_index = groups
            .iter()
            .enumerate()
            .map(|(g, x)| (x.labels.clone(), g))
            .collect();
        let ltv = VehicleClass::Ltv.as_str();
        let w = &settings.weights;
        // The order of `weights::apply_rates`: belt, then air bag.
        let rate_steps = if w.ltv_share.is_none() {
            let mut steps = Vec::new();
            if let Some(r) = w.belt_rate {
                steps.push(RateStep::new(
                    &cw,
                    Belt::VARIABLE,
                    Belt::Belted.as_str(),
                    r,
                )?);
            }
            if let Some(r) = w.airbag_rate {
                steps.push(RateStep::new(
                    &cw,
                    Airbag::VARIABLE,
                    Airbag::Available.as_str(),
                    r,
                )?);
            }
            Some(steps)
        } else {
            None
        };
        Ok(Some(Plan {
            vehicle_ltv: vehicle.iter().map(|v| v == ltv).collect(),
            partner_ltv: partner.iter().map(|v| v == ltv).collect(),
            headon,
            ids,
            row,
            sim,
            groups,
            group_index,
            belt: (belt_vocab, belt_idx),
            airbag: Vocab::of(&airbag),
            vehicle: Vocab::of(&vehicle),
            mode,
            bands,
            term,
            minor,
            death,
            identity_weights: w.belt_rate.is_none()
                && w.airbag_rate.is_none()
                && w.ltv_share.is_none(),
            rate_steps,
            settings: settings.clone(),
        }))
    }

    /// The case weights are summed as they are (no `[harm.weights]` change): the plan computes
    /// every table itself; otherwise only the harm table.
    pub(crate) fn takes_weights_as_they_are(&self) -> bool {
        self.identity_weights
    }

    /// Case weights of a table (`case_id`, `p`, `annual_occupants`) by case row.
    fn weights_of(&self, df: &DataFrame) -> Result<Weights, HarmError> {
        let ids = i64s(df, "case_id")?;
        let (p_in, n_in) = (f64s(df, "p")?, f64s(df, "annual_occupants")?);
        if ids.len() != self.ids.len() {
            return Err(HarmError::input(
                layout::CASE_WEIGHTS,
                format!(
                    "{} cases, the run's harm vectors {}",
                    ids.len(),
                    self.ids.len()
                ),
            ));
        }
        let (mut p, mut annual) = (vec![0.0; ids.len()], vec![0.0; ids.len()]);
        let mut order = Vec::with_capacity(ids.len());
        for (r, id) in ids.iter().enumerate() {
            let id = id.unwrap_or_default();
            let i = *self.row.get(&id).ok_or_else(|| {
                HarmError::input(
                    layout::HARM_VECTORS,
                    format!("no harm vector for case {id}"),
                )
            })?;
            p[i] = p_in[r];
            annual[i] = n_in[r];
            order.push(i);
        }
        Ok(Weights { p, annual, order })
    }

    /// A replicate's statistics tables (`case_weights`, `case_bands`) as arrays.
    pub(crate) fn read(
        &self,
        case_weights: &DataFrame,
        case_bands: &DataFrame,
    ) -> Result<Rows, HarmError> {
        Ok(Rows {
            weights: self.weights_of(case_weights)?,
            samples: self.samples(case_bands)?,
        })
    }

    /// [`Rows`] under this plan: `s` and `d` as the harm stage derives them from the `all`
    /// sample's band fractions (`dose::SampleCases::with_other_regions`, `death_given_level`).
    pub(crate) fn parse<'r>(&self, rows: &'r Rows) -> Result<Parsed<'r>, HarmError> {
        if rows.weights.p.len() != self.ids.len() {
            return Err(HarmError::input(
                layout::CASE_WEIGHTS,
                "the replicate's cases are not the plan's",
            ));
        }
        let all = rows
            .samples
            .iter()
            .find(|s| s.name == "all")
            .ok_or_else(|| HarmError::input(layout::CASE_BANDS, "has no sample `all`"))?;
        let nb = self.bands;
        let (mut s, mut d) = (
            Vec::with_capacity(self.ids.len()),
            Vec::with_capacity(self.ids.len()),
        );
        for i in 0..self.ids.len() {
            let f = &all.fractions[i * nb..(i + 1) * nb];
            let mut di = [0.0; LEVELS];
            for (k, dk) in di.iter_mut().enumerate() {
                *dk = f
                    .iter()
                    .enumerate()
                    .map(|(b, fb)| fb * self.death[b][k])
                    .sum();
            }
            d.push(di);
            s.push(match &self.term {
                Some(t) => {
                    let by_band = &t[self.belt.1[i]];
                    let mut at = [0.0; 6];
                    for (b, &fb) in f.iter().enumerate() {
                        if fb == 0.0 {
                            continue;
                        }
                        for (o, a) in at.iter_mut().zip(by_band[b]) {
                            *o += fb * a;
                        }
                    }
                    regions::combine(&self.sim[i], &regions::add_minor(at, self.minor[i]))
                }
                None => self.sim[i],
            });
        }
        Ok(Parsed { rows, s, d })
    }

    /// `case_bands` by sample (as `dose::read_case_bands`, by case row).
    fn samples(&self, df: &DataFrame) -> Result<Vec<SampleRows>, HarmError> {
        let (sample, band) = (strs(df, "sample")?, strs(df, "band")?);
        let (sample, band) = (sample.str()?, band.str()?);
        let ids = i64s(df, "case_id")?;
        let (p, n, frac) = (
            f64s(df, "p")?,
            f64s(df, "environment_occupants")?,
            f64s(df, "fraction")?,
        );
        let nb = self.bands;
        let mut out: Vec<SampleRows> = Vec::new();
        let mut filled: Vec<usize> = Vec::new();
        for (r, (s, b)) in sample.iter().zip(band.iter()).enumerate() {
            let bad = |what: &str| HarmError::Column {
                table: layout::CASE_BANDS.into(),
                column: what.into(),
                problem: format!("row {}: is null or not a case of the run", r + 1),
            };
            let (s, b) = (
                s.ok_or_else(|| bad("sample"))?,
                b.ok_or_else(|| bad("band"))?,
            );
            let i = ids[r]
                .and_then(|id| self.row.get(&id).copied())
                .ok_or_else(|| bad("case_id"))?;
            if out.last().is_none_or(|l| l.name != s) {
                if out.iter().any(|l| l.name == s) {
                    return Err(bad("sample"));
                }
                out.push(SampleRows {
                    name: s.to_string(),
                    environment_occupants: n[r],
                    p: vec![0.0; self.ids.len()],
                    fractions: vec![0.0; self.ids.len() * nb],
                    bands: Vec::new(),
                });
                filled = vec![0; self.ids.len()];
            }
            let sc = out.last_mut().ok_or_else(|| bad("sample"))?;
            if !sc.bands.iter().any(|x| x == b) {
                sc.bands.push(b.to_string());
            }
            if filled[i] >= nb {
                return Err(HarmError::input(
                    layout::CASE_BANDS,
                    format!("sample {s}, case {}: more than {nb} bands", self.ids[i]),
                ));
            }
            if filled[i] == 0 {
                sc.p[i] = p[r];
            }
            sc.fractions[i * nb + filled[i]] = frac[r];
            filled[i] += 1;
        }
        Ok(out)
    }

    /// The weights the harm table sums: the case weights with the plan's weight settings (none:
    /// as they are; rates alone: on arrays; else by the Polars path's [`super::adjusted`]).
    pub(crate) fn adjusted(
        &self,
        parsed: &Parsed,
        case_weights: &DataFrame,
    ) -> Result<Weights, HarmError> {
        if self.identity_weights {
            return Ok(parsed.rows.weights.clone());
        }
        if let Some(steps) = &self.rate_steps {
            let mut w = parsed.rows.weights.clone();
            for step in steps {
                w = step.apply(&w, &self.ids)?;
            }
            return Ok(w);
        }
        let checked = super::inputs::check_case_weights(case_weights)?;
        self.weights_of(&super::adjusted(&self.settings, &checked)?.1)
    }

    /// The harm table's sums under `annual` (by case row), as `aggregate::harm_table` adds them.
    pub(crate) fn harm(&self, parsed: &Parsed, annual: &[f64]) -> HarmSums {
        let (s, d) = (&parsed.s, &parsed.d);
        let totals = self
            .groups
            .iter()
            .map(|g| {
                let mut t = [0.0; 2 * LEVELS + 1];
                for k in 0..LEVELS {
                    t[k] = stable_sum(g.members.iter().map(|&i| annual[i] * s[i][k]));
                    t[LEVELS + k] =
                        stable_sum(g.members.iter().map(|&i| annual[i] * s[i][k] * d[i][k]));
                }
                t[2 * LEVELS] = stable_sum(g.members.iter().map(|&i| annual[i]));
                t
            })
            .collect();
        HarmSums { totals }
    }

    /// `harm.parquet` (without fatal equivalents) of `sums`.
    pub(crate) fn harm_frame(&self, sums: &HarmSums) -> PolarsResult<DataFrame> {
        let n = self.groups.len() * LEVELS;
        let (mut labels, mut mais) = (
            [(); 3].map(|_| Vec::with_capacity(n)),
            Vec::with_capacity(n),
        );
        let (mut expected, mut share, mut group_occ, mut deaths) = (
            Vec::with_capacity(n),
            Vec::with_capacity(n),
            Vec::with_capacity(n),
            Vec::with_capacity(n),
        );
        for (g, t) in self.groups.iter().zip(&sums.totals) {
            let group = t[2 * LEVELS];
            for k in AIS_LEVELS {
                let c = t[k as usize];
                for (l, v) in labels.iter_mut().zip(&g.labels) {
                    l.push(v.as_str());
                }
                mais.push(k);
                expected.push(c);
                share.push((group > 0.0).then(|| c / group));
                group_occ.push(group);
                deaths.push(Some(t[LEVELS + k as usize]));
            }
        }
        let [mode, vehicle, partner] = labels;
        DataFrame::new_infer_height(vec![
            Column::new(HARM_COLUMNS[0].into(), mode),
            Column::new(HARM_COLUMNS[1].into(), vehicle),
            Column::new(HARM_COLUMNS[2].into(), partner),
            Column::new(HARM_COLUMNS[3].into(), mais),
            Column::new(HARM_COLUMNS[4].into(), expected),
            Column::new(HARM_COLUMNS[5].into(), share),
            Column::new(HARM_COLUMNS[6].into(), group_occ),
            Column::new(HARM_COLUMNS[7].into(), deaths),
        ])
    }

    /// The row of group `labels` at level `k` of a harm table: (expected occupants, share).
    fn harm_row(&self, sums: &HarmSums, labels: [&str; 3], k: i64) -> Option<(f64, Option<f64>)> {
        if !(0..LEVELS as i64).contains(&k) {
            return None;
        }
        let g = *self.group_index.get(&labels.map(str::to_string))?;
        let t = &sums.totals[g];
        let c = t[k as usize];
        let group = t[2 * LEVELS];
        Some((c, (group > 0.0).then(|| c / group)))
    }

    /// The uncertainty stage's columns of `validation.parquet` (keys `sample`, `mode`,
    /// `vehicle`, `partner`, `mais`; `model_share`, `model_occupants`, `field_share`,
    /// `difference`, `model_at_least`, `field_at_least`) for the replicate's samples and
    /// `field_mais`, `base` being the `all` sample's harm sums.
    pub(crate) fn validation(
        &self,
        parsed: &Parsed,
        base: &HarmSums,
        field_mais: &DataFrame,
    ) -> Result<DataFrame, HarmError> {
        if !self.identity_weights {
            return Err(HarmError::Settings(
                "the lean validation table takes the case weights as they are".into(),
            ));
        }
        let sample = strs(field_mais, "sample")?;
        let sample = sample.str()?;
        let cols: Vec<Column> = ["mode", "vehicle", "partner"]
            .iter()
            .map(|c| strs(field_mais, c))
            .collect::<Result<_, _>>()?;
        let labels: Vec<&StringChunked> =
            cols.iter().map(|c| c.str()).collect::<PolarsResult<_>>()?;
        let mais = i64s(field_mais, "mais")?;
        let (share, at_least_share) = (
            opt_f64s(field_mais, "share")?,
            opt_f64s(field_mais, "at_least_share")?,
        );
        let mut out: [Vec<Option<String>>; 4] = Default::default();
        let mut out_mais: Vec<Option<i32>> = Vec::new();
        let mut v: [Vec<Option<f64>>; 6] = Default::default();
        for sc in &parsed.rows.samples {
            let own;
            let sums = if sc.name == "all" {
                base
            } else {
                let annual: Vec<f64> = sc.p.iter().map(|x| x * sc.environment_occupants).collect();
                own = self.harm(parsed, &annual);
                &own
            };
            let rows: Vec<usize> = (0..field_mais.height())
                .filter(|&r| sample.get(r) == Some(sc.name.as_str()))
                .collect();
            let key = |r: usize| {
                let k: [Option<&str>; 3] = std::array::from_fn(|c| labels[c].get(r));
                k
            };
            let model: Vec<Option<(f64, Option<f64>)>> = rows
                .iter()
                .map(|&r| {
                    let [m, vh, p] = key(r);
                    self.harm_row(sums, [m?, vh?, p?], mais[r]?)
                })
                .collect();
            // The model's share of MAIS ≥ each row's level within its group, over the
            // validation rows in row order (`validation::at_least`).
            let mut groups: HashMap<[Option<&str>; 3], Vec<usize>> = HashMap::new();
            for (j, &r) in rows.iter().enumerate() {
                groups.entry(key(r)).or_default().push(j);
            }
            for (j, &r) in rows.iter().enumerate() {
                let model_share = model[j].and_then(|m| m.1);
                let at_least = mais[r].and_then(|level| {
                    let terms = groups[&key(r)]
                        .iter()
                        .filter(|&&x| mais[rows[x]].is_some_and(|k| k >= level))
                        .map(|&x| model[x].and_then(|m| m.1))
                        .collect::<Option<Vec<f64>>>()?;
                    Some(stable_sum(terms))
                });
                out[0].push(Some(sc.name.clone()));
                for c in 0..3 {
                    out[c + 1].push(labels[c].get(r).map(str::to_string));
                }
                out_mais.push(mais[r].and_then(|k| i32::try_from(k).ok()));
                v[0].push(model_share);
                v[1].push(model[j].map(|m| m.0));
                v[2].push(share[r]);
                v[3].push(model_share.zip(share[r]).map(|(a, b)| a - b));
                v[4].push(at_least);
                v[5].push(at_least_share[r]);
            }
        }
        let [s, m, vh, p] = out;
        let [ms, mo, fs, diff, mal, fal] = v;
        Ok(df!(
            "sample" => s,
            "mode" => m,
            "vehicle" => vh,
            "partner" => p,
            "mais" => out_mais,
            "model_share" => ms,
            "model_occupants" => mo,
            "field_share" => fs,
            "difference" => diff,
            "model_at_least" => mal,
            "field_at_least" => fal,
        )?)
    }

    /// The uncertainty stage's columns of `dose_response.parquet` (keys `sample`, `band`,
    /// `belt`, `airbag`, `vehicle`, `outcome`; `model_share`, `model_occupants`,
    /// `field_share`, `difference`), as `dose::dose_response` adds them.
    pub(crate) fn dose(
        &self,
        parsed: &Parsed,
        field_dose: &DataFrame,
    ) -> Result<DataFrame, HarmError> {
        if !self.identity_weights {
            return Err(HarmError::Settings(
                "the lean dose-response table takes the case weights as they are".into(),
            ));
        }
        let nb = self.bands;
        let (bl_v, bl_i) = &self.belt;
        let (ab_v, ab_i) = &self.airbag;
        let (vh_v, vh_i) = &self.vehicle;
        let (n_bl, n_ab, n_vh) = (bl_v.labels.len(), ab_v.labels.len(), vh_v.labels.len());
        let cell = |band: usize, bl: usize, ab: usize, vh: usize| {
            ((band * n_bl + bl) * n_ab + ab) * n_vh + vh
        };
        let n_cells = (nb + 1) * n_bl * n_ab * n_vh;
        // Per sample: per cell Σ p_iB, Σ p_iB P(MAIS ≥ k), Σ p_iB P(death).
        let mut by_sample: HashMap<&str, (Vec<[f64; LEVELS + 2]>, &SampleRows)> = HashMap::new();
        for sc in &parsed.rows.samples {
            let p = if sc.name == "all" {
                &parsed.rows.weights.p
            } else {
                &sc.p
            };
            let mut cells = vec![[0.0; LEVELS + 2]; n_cells];
            for i in 0..self.ids.len() {
                let f = &sc.fractions[i * nb..(i + 1) * nb];
                for (b, fb) in f.iter().enumerate() {
                    let pb = p[i] * fb;
                    if pb == 0.0 {
                        continue;
                    }
                    // With the term, band b's own term (`t.at_least(b, belt)`) on the simulated
                    // regions' vector; without, the case's vector.
                    let sk: [f64; LEVELS] = match &self.term {
                        Some(t) => regions::combine(
                            &self.sim[i],
                            &regions::add_minor(t[bl_i[i]][b], self.minor[i]),
                        ),
                        None => parsed.s[i],
                    };
                    let mut ge = [0.0; LEVELS];
                    let mut acc = 0.0;
                    for k in (0..LEVELS).rev() {
                        acc += sk[k];
                        ge[k] = acc;
                    }
                    let death: f64 = (0..LEVELS).map(|k| sk[k] * self.death[b][k]).sum();
                    for band in [b, nb] {
                        for bl in [bl_i[i], bl_v.all()] {
                            for ab in [ab_i[i], ab_v.all()] {
                                for vh in [vh_i[i], vh_v.all()] {
                                    let e = &mut cells[cell(band, bl, ab, vh)];
                                    e[0] += pb;
                                    for (acc, g) in e[1..=LEVELS].iter_mut().zip(&ge) {
                                        *acc += pb * g;
                                    }
                                    e[LEVELS + 1] += pb * death;
                                }
                            }
                        }
                    }
                }
            }
            by_sample.insert(sc.name.as_str(), (cells, sc));
        }
        let names = ["sample", "band", "belt", "airbag", "vehicle", "outcome"];
        let key_cols: Vec<Column> = names
            .iter()
            .map(|c| strs(field_dose, c))
            .collect::<Result<_, _>>()?;
        let keys: Vec<&StringChunked> = key_cols
            .iter()
            .map(|c| c.str())
            .collect::<PolarsResult<_>>()?;
        let share = opt_f64s(field_dose, "share")?;
        let n = field_dose.height();
        let (mut model, mut occ) = (Vec::with_capacity(n), Vec::with_capacity(n));
        for r in 0..n {
            let got = (|| {
                let (cells, sc) = by_sample.get(keys[0].get(r)?)?;
                let band = keys[1].get(r)?;
                let band = if band == ALL {
                    nb
                } else {
                    sc.bands.iter().position(|b| b == band)?
                };
                let c = cell(
                    band,
                    bl_v.find(keys[2].get(r)?)?,
                    ab_v.find(keys[3].get(r)?)?,
                    vh_v.find(keys[4].get(r)?)?,
                );
                Some((cells[c], sc.environment_occupants))
            })();
            let o = keys[5].get(r).unwrap_or_default();
            let value = got.and_then(|(sums, _)| {
                // A cell no case reached is absent in the Polars path: no share either way.
                if sums[0] <= 0.0 {
                    return None;
                }
                let num = if o == "death" {
                    sums[LEVELS + 1]
                } else {
                    let k: usize = o
                        .trim_start_matches("mais")
                        .trim_end_matches("plus")
                        .parse()
                        .ok()?;
                    *sums[1..=LEVELS].get(k)?
                };
                Some(num / sums[0])
            });
            model.push(value);
            occ.push(got.and_then(|(sums, n_env)| value.map(|v| v * sums[0] * n_env)));
        }
        let diff: Vec<Option<f64>> = (0..n).map(|r| Some(model[r]? - share[r]?)).collect();
        let mut cols: Vec<Column> = key_cols
            .into_iter()
            .zip(names)
            .map(|(c, name)| c.with_name(name.into()))
            .collect();
        cols.extend([
            Column::new("model_share".into(), model),
            Column::new("model_occupants".into(), occ),
            Column::new("field_share".into(), share),
            Column::new("difference".into(), diff),
        ]);
        Ok(DataFrame::new_infer_height(cols)?)
    }

    /// `fleet_mix.parquet` of the sweep (`fleet_mix::fleet_mix_sweep` from the rated weights,
    /// the odds rule of `fleet_mix::reweight_fleet_mix` on arrays).
    pub(crate) fn fleet_mix(
        &self,
        parsed: &Parsed,
        rated: &Weights,
    ) -> Result<Option<DataFrame>, HarmError> {
        let settings = &self.settings.fleet_mix;
        if settings.ltv_shares.is_empty() {
            return Ok(None);
        }
        let s0 = match settings.baseline_ltv_share {
            Some(s) => s,
            None => stable_sum(
                rated
                    .order
                    .iter()
                    .filter(|&&i| self.vehicle_ltv[i])
                    .map(|&i| rated.p[i]),
            ),
        };
        let steps = super::fleet_mix::sweep_steps(&settings.ltv_shares, s0);
        let mut frames = Vec::with_capacity(steps.len());
        for (s, is_baseline) in steps {
            let annual = self.reweighted(rated, s, s0)?;
            let h = self.harm_frame(&self.harm(parsed, &annual))?;
            let n = h.height();
            let mut h = h;
            h.with_column(Column::new("ltv_share".into(), vec![s; n]))?;
            h.with_column(Column::new("is_baseline".into(), vec![is_baseline; n]))?;
            frames.push(h.select(FLEET_MIX_COLUMNS)?);
        }
        let mut out = frames.remove(0);
        for f in &frames {
            out.vstack_mut(f)?;
        }
        Ok(Some(out))
    }

    /// Annual occupants (by case row) at LTV share `s` from baseline share `s0`.
    fn reweighted(&self, w: &Weights, s: f64, s0: f64) -> Result<Vec<f64>, HarmError> {
        if !(s0 > 0.0 && s0 < 1.0) {
            return Err(HarmError::Settings(format!(
                "the baseline LTV share is {s0}; the fleet-mix rule needs it strictly between 0 and 1"
            )));
        }
        if !(0.0..=1.0).contains(&s) {
            return Err(HarmError::Settings(format!(
                "LTV share {s} is not in [0, 1]"
            )));
        }
        let total = stable_sum(w.order.iter().map(|&i| w.annual[i]));
        let share = |ltv: bool, x: f64| if ltv { x } else { 1.0 - x };
        let factor: Vec<f64> = (0..self.ids.len())
            .map(|i| {
                let subject = share(self.vehicle_ltv[i], s) / share(self.vehicle_ltv[i], s0);
                if self.headon[i] {
                    subject * (share(self.partner_ltv[i], s) / share(self.partner_ltv[i], s0))
                } else {
                    subject
                }
            })
            .collect();
        // Mode sums in the table's row order (`GroupSums`).
        let mut modes: BTreeMap<&str, Vec<usize>> = BTreeMap::new();
        for &i in &w.order {
            modes.entry(self.mode[i].as_str()).or_default().push(i);
        }
        let mut mass = HashMap::new();
        for (m, rows) in &modes {
            let a = stable_sum(rows.iter().map(|&i| w.p[i]));
            let b = stable_sum(rows.iter().map(|&i| w.p[i] * factor[i]));
            if a > 0.0 && b <= 0.0 {
                return Err(HarmError::input(
                    layout::CASE_WEIGHTS,
                    format!(
                        "mode {m}: at an LTV share of {s} no vehicle pairing of the baseline keeps any weight"
                    ),
                ));
            }
            mass.insert(*m, (a, b));
        }
        Ok((0..self.ids.len())
            .map(|i| {
                let (a, b) = mass[self.mode[i].as_str()];
                let p = if b > 0.0 {
                    w.p[i] * factor[i] * a / b
                } else {
                    0.0
                };
                p * total
            })
            .collect())
    }

    /// A change table (`reference`, `column`, `mais`, `change`, `scenario_occupants`,
    /// `reference_occupants`) of Table 2's columns: `scenario` under this plan against
    /// `reference` under `reference_plan`, as `compare::change_table` joins them.
    pub(crate) fn change(
        &self,
        scenario: &HarmSums,
        reference_plan: &Plan,
        reference: &HarmSums,
        reference_name: &str,
    ) -> PolarsResult<DataFrame> {
        let (mut column, mut mais, mut sc, mut rf, mut ch) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for (label, m, v, p) in TABLE2_COLUMNS {
            for k in AIS_LEVELS {
                let (Some(a), Some(b)) = (
                    self.harm_row(scenario, [m, v, p], i64::from(k)),
                    reference_plan.harm_row(reference, [m, v, p], i64::from(k)),
                ) else {
                    continue;
                };
                column.push(label);
                mais.push(k);
                sc.push(a.0);
                rf.push(b.0);
                ch.push(a.0 - b.0);
            }
        }
        df!(
            "reference" => vec![reference_name; column.len()],
            "column" => column,
            "mais" => mais,
            "change" => ch,
            "scenario_occupants" => sc,
            "reference_occupants" => rf,
        )
    }
}

impl Parsed<'_> {
    /// The case weights as read.
    pub(crate) fn weights(&self) -> &Weights {
        &self.rows.weights
    }
}

impl Weights {
    pub(crate) fn annual(&self) -> &[f64] {
        &self.annual
    }
}
