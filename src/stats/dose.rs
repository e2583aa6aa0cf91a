//! Dose-response on the field side: the delta-V bands of the `[validation]` settings, the
//! samples a run is judged on (all its years, and its fit and check years apart), the field's
//! design-based share of MAIS ≥ k and of deaths in every band × belt × air bag × vehicle cell
//! (`field_dose.parquet`), and the share of each case's weight that falls in each band
//! (`case_bands.parquet`), integrated over the case's severity interval.
//!
//! A field occupant is in a band by GV.DVTOTAL, or, with `dvest_rows`, by a GV.DVEST band that
//! lies wholly inside one dose band (the default bands are the DVEST edges, so every DVEST band
//! does); otherwise its band is unknown and it counts only in the `all` band.

use polars::prelude::*;
use serde::{Deserialize, Serialize};

use super::fit::DvBands;
use super::input::{DesignRows, DesignSettings, Occ, Occupants};
use super::survey::{Design, LonelyPsu, VarianceStrata};
use crate::domain::{Airbag, Belt, Label, VehicleClass};
use crate::years::Years;

/// `[validation]` settings: the fit/check split of every field-fitted quantity and the
/// dose-response bands.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ValidationSettings {
    /// Accident years field-fitted quantities are fitted on (`fsm calibrate`); the run's
    /// calibration table must have been fitted on exactly these.
    pub(crate) fit_years: Option<Years>,
    /// Accident years held out to judge them; default: every run year not in `fit_years`.
    pub(crate) check_years: Option<Years>,
    /// Lower edges of the dose-response delta-V bands, km/h, from 0 (the last band is open).
    pub(crate) delta_v_bands_kph: Vec<f64>,
    /// Field rows with only a GV.DVEST band join the band that contains it.
    pub(crate) dvest_rows: bool,
    /// The strata of every design-based SE and interval of the field tables.
    pub(crate) variance_strata: VarianceStrata,
    /// What a stratum with a single cluster adds to the variance.
    pub(crate) variance_lonely_psu: LonelyPsu,
}

impl Default for ValidationSettings {
    fn default() -> Self {
        ValidationSettings {
            fit_years: None,
            check_years: None,
            // 0–24, 25–39, 40–54, 55+ km/h: the GV.DVEST band edges above 25 km/h.
            delta_v_bands_kph: vec![0.0, 25.0, 40.0, 55.0],
            dvest_rows: true,
            variance_strata: VarianceStrata::default(),
            variance_lonely_psu: LonelyPsu::default(),
        }
    }
}

/// A `[validation]` setting that cannot mean what it says.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct InvalidValidation(pub String);

impl ValidationSettings {
    pub(crate) fn validate(&self) -> Result<(), InvalidValidation> {
        let b = &self.delta_v_bands_kph;
        if b.first() != Some(&0.0) {
            return Err(InvalidValidation(
                "validation.delta_v_bands_kph must start at 0".into(),
            ));
        }
        if b.windows(2).any(|w| w[1] <= w[0]) || b.iter().any(|x| !x.is_finite()) {
            return Err(InvalidValidation(
                "validation.delta_v_bands_kph must be finite and increasing".into(),
            ));
        }
        if let (Some(f), Some(c)) = (&self.fit_years, &self.check_years) {
            if let Some(y) = f.as_slice().iter().find(|y| c.as_slice().contains(y)) {
                return Err(InvalidValidation(format!(
                    "validation: {y} is both a fit year ({f}) and a check year ({c})"
                )));
            }
        }
        Ok(())
    }

    /// The design of the field tables' variances.
    pub(crate) fn design(&self) -> DesignSettings {
        DesignSettings {
            strata: self.variance_strata,
            lonely: self.variance_lonely_psu,
        }
    }

    pub(crate) fn bands(&self) -> DoseBands {
        DoseBands {
            lower: self.delta_v_bands_kph.clone(),
        }
    }
}

/// The dose-response delta-V bands: [lower_i, lower_{i+1}), the last to ∞.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct DoseBands {
    pub(crate) lower: Vec<f64>,
}

/// The label of a marginalised band (every band, and rows of unknown band).
pub(crate) const ALL_BANDS: &str = "all";

impl DoseBands {
    pub(crate) fn len(&self) -> usize {
        self.lower.len()
    }

    pub(crate) fn interval(&self, i: usize) -> (f64, f64) {
        (
            self.lower[i],
            self.lower.get(i + 1).copied().unwrap_or(f64::INFINITY),
        )
    }

    /// "0-24", "25-39", "55+" (GV.DVTOTAL is whole km/h).
    pub(crate) fn label(&self, i: usize) -> String {
        let (lo, hi) = self.interval(i);
        if hi.is_infinite() {
            format!("{lo}+")
        } else if lo.fract() == 0.0 && hi.fract() == 0.0 {
            format!("{lo}-{}", hi - 1.0)
        } else {
            format!("{lo}-{hi}")
        }
    }

    /// The band of a value.
    pub(crate) fn of_value(&self, x: f64) -> Option<usize> {
        (0..self.len()).find(|&i| {
            let (lo, hi) = self.interval(i);
            x >= lo && x < hi
        })
    }

    /// The band wholly containing [a, b), if one does.
    pub(crate) fn of_interval(&self, a: f64, b: f64) -> Option<usize> {
        (0..self.len()).find(|&i| {
            let (lo, hi) = self.interval(i);
            a >= lo && b <= hi
        })
    }

    /// The field band of an occupant: GV.DVTOTAL, else (with `dvest_rows`) the GV.DVEST band.
    pub(crate) fn of_occupant(&self, o: &Occ, dvest: &DvBands, dvest_rows: bool) -> Option<usize> {
        match (o.delta_v_kph, o.dv_band) {
            (Some(x), _) => self.of_value(x),
            (None, Some(b)) if dvest_rows => dvest
                .interval(b)
                .and_then(|(lo, hi)| self.of_interval(lo, hi)),
            _ => None,
        }
    }
}

/// A subset of the run's accident years the model is judged on.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Sample {
    /// `all` (the run's years), `fit` or `check`.
    pub(crate) name: &'static str,
    pub(crate) years: Years,
}

/// The samples of a run: all its years, then its fit years and its check years where each is
/// a non-empty proper part of them.
pub(crate) fn samples(run_years: &Years, v: &ValidationSettings) -> Vec<Sample> {
    let mut out = vec![Sample {
        name: "all",
        years: run_years.clone(),
    }];
    let Some(fit) = &v.fit_years else {
        return out;
    };
    let run = run_years.as_slice();
    let part = |keep: &dyn Fn(u16) -> bool| {
        let y: Vec<u16> = run.iter().copied().filter(|&y| keep(y)).collect();
        (!y.is_empty() && y.len() < run.len())
            .then(|| Years::new(y).ok())
            .flatten()
    };
    if let Some(y) = part(&|y| fit.as_slice().contains(&y)) {
        out.push(Sample {
            name: "fit",
            years: y,
        });
    }
    let check = |y: u16| match &v.check_years {
        Some(c) => c.as_slice().contains(&y),
        None => !fit.as_slice().contains(&y),
    };
    if let Some(y) = part(&check) {
        out.push(Sample {
            name: "check",
            years: y,
        });
    }
    out
}

/// What a dose-response cell measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub(crate) enum Outcome {
    /// MAIS ≥ k (k = 1..6), among occupants of known MAIS 0–6.
    MaisAtLeast(u8),
    /// Died of the crash (OA.DEATH 1–95), among occupants of known death status.
    Death,
}

impl Outcome {
    pub(crate) fn all() -> Vec<Outcome> {
        let mut v: Vec<Outcome> = (1..=6).map(Outcome::MaisAtLeast).collect();
        v.push(Outcome::Death);
        v
    }

    pub fn as_str(self) -> String {
        match self {
            Outcome::MaisAtLeast(k) => format!("mais{k}plus"),
            Outcome::Death => "death".into(),
        }
    }

    /// Whether the row's outcome is known, and if so whether it occurred.
    fn of(self, o: &Occ) -> Option<bool> {
        match self {
            Outcome::MaisAtLeast(k) => o.mais.filter(|m| *m <= 6).map(|m| m >= k),
            Outcome::Death => o.fatal,
        }
    }
}

/// A dose-response cell; `None` is the `all` margin.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Cell {
    pub(crate) band: Option<usize>,
    pub(crate) belt: Option<Belt>,
    pub(crate) airbag: Option<Airbag>,
    pub(crate) vehicle: Option<VehicleClass>,
}

impl Cell {
    /// Every cell: each band and `all`, × belt, air bag and vehicle with their `all` margins.
    pub(crate) fn all(n_bands: usize, vehicles: &[VehicleClass]) -> Vec<Cell> {
        let mut out = Vec::new();
        let bands: Vec<Option<usize>> = std::iter::once(None)
            .chain((0..n_bands).map(Some))
            .collect();
        let belts: Vec<Option<Belt>> = std::iter::once(None)
            .chain(Belt::ALL.iter().copied().map(Some))
            .collect();
        let bags: Vec<Option<Airbag>> = std::iter::once(None)
            .chain(Airbag::ALL.iter().copied().map(Some))
            .collect();
        let vehs: Vec<Option<VehicleClass>> = std::iter::once(None)
            .chain(vehicles.iter().copied().map(Some))
            .collect();
        for &vehicle in &vehs {
            for &band in &bands {
                for &belt in &belts {
                    for &airbag in &bags {
                        out.push(Cell {
                            band,
                            belt,
                            airbag,
                            vehicle,
                        });
                    }
                }
            }
        }
        out
    }

    /// Whether row `o` of band `band` is in the cell (the tests' definition of membership).
    #[cfg(test)]
    fn contains(&self, o: &Occ, band: Option<usize>) -> bool {
        self.band.is_none_or(|b| band == Some(b))
            && self.belt.is_none_or(|b| o.belt == Some(b))
            && self.airbag.is_none_or(|b| o.airbag == Some(b))
            && self.vehicle.is_none_or(|v| o.vehicle == v)
    }
}

/// Each cell's rows (ascending), in the order of `cells` ([`Cell::all`]). A row belongs to the
/// cells that take each of its levels or that level's margin, so it is placed in those (at most
/// 16) directly instead of being tested against all of them.
fn cell_members(
    cells: &[Cell],
    rows: &[Occ],
    band: &[Option<usize>],
    n_bands: usize,
    vehicles: &[VehicleClass],
) -> Vec<Vec<usize>> {
    // a level's place in its dimension: 0 the margin, 1 + i the i-th level (Cell::all's order)
    let (nb, nbelt, nbag) = (n_bands + 1, Belt::ALL.len() + 1, Airbag::ALL.len() + 1);
    let slot = |veh: usize, b: usize, belt: usize, bag: usize| {
        ((veh * nb + b) * nbelt + belt) * nbag + bag
    };
    let place = |x: Option<usize>| x.map_or(0, |i| i + 1);
    let of_cell = |c: &Cell| {
        slot(
            place(
                c.vehicle
                    .and_then(|v| vehicles.iter().position(|&w| w == v)),
            ),
            place(c.band),
            place(c.belt.and_then(|b| Belt::ALL.iter().position(|&x| x == b))),
            place(
                c.airbag
                    .and_then(|b| Airbag::ALL.iter().position(|&x| x == b)),
            ),
        )
    };
    let mut by_slot = vec![usize::MAX; (vehicles.len() + 1) * nb * nbelt * nbag];
    for (i, c) in cells.iter().enumerate() {
        by_slot[of_cell(c)] = i;
    }
    let mut out = vec![Vec::new(); cells.len()];
    // the margin, and the level itself when it is known
    let options = |x: usize| if x == 0 { ([0, 0], 1) } else { ([0, x], 2) };
    for (i, (o, &b)) in rows.iter().zip(band).enumerate() {
        let veh = options(place(vehicles.iter().position(|&v| v == o.vehicle)));
        let bd = options(place(b));
        let belt = options(place(
            o.belt.and_then(|x| Belt::ALL.iter().position(|&y| y == x)),
        ));
        let bag = options(place(
            o.airbag
                .and_then(|x| Airbag::ALL.iter().position(|&y| y == x)),
        ));
        for &v in &veh.0[..veh.1] {
            for &bb in &bd.0[..bd.1] {
                for &be in &belt.0[..belt.1] {
                    for &ba in &bag.0[..bag.1] {
                        if let Some(&c) = by_slot.get(slot(v, bb, be, ba)) {
                            if c != usize::MAX {
                                out[c].push(i);
                            }
                        }
                    }
                }
            }
        }
    }
    out
}

/// A sample's rows as the design-based estimates read them: each row's cluster and weight, the
/// clusters' strata, and each row's dose-response band (`None`: unknown).
pub(crate) struct BandedRows {
    pub(crate) rows: DesignRows,
    pub(crate) band: Vec<Option<usize>>,
}

impl BandedRows {
    pub(crate) fn new(
        occ: &Occupants,
        bands: &DoseBands,
        dvest: &DvBands,
        dvest_rows: bool,
    ) -> Self {
        let rows = occ.design_rows();
        BandedRows {
            rows,
            band: occ
                .rows
                .iter()
                .map(|o| bands.of_occupant(o, dvest, dvest_rows))
                .collect(),
        }
    }

    pub(crate) fn design(&self) -> Design<'_> {
        self.rows.design()
    }
}

/// One row of `field_dose.parquet`.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct FieldDoseRow {
    pub(crate) sample: &'static str,
    pub(crate) years: String,
    pub(crate) cell: Cell,
    pub(crate) outcome: Outcome,
    pub(crate) share: Option<f64>,
    pub(crate) se: Option<f64>,
    pub(crate) ci_lo: Option<f64>,
    pub(crate) ci_hi: Option<f64>,
    /// Rows of the cell whose outcome is known.
    pub(crate) rows: usize,
    /// Of those, rows where it occurred.
    pub(crate) events: usize,
    /// Weighted occupants a year in the cell (all rows, the outcome known or not).
    pub(crate) annual_occupants: f64,
    /// Weighted share of the cell's rows whose outcome is unknown.
    pub(crate) unknown_share: f64,
}

/// The field dose-response table of one sample (its occupants and years).
pub(crate) fn field_dose_rows(
    sample: &Sample,
    occ: &Occupants,
    bands: &DoseBands,
    dvest: &DvBands,
    settings: &ValidationSettings,
    vehicles: &[VehicleClass],
    confidence: f64,
) -> Vec<FieldDoseRow> {
    let banded = BandedRows::new(occ, bands, dvest, settings.dvest_rows);
    let design = banded.design();
    let n_years = sample.years.len().max(1) as f64;
    let years = sample.years.to_string();
    let cells = Cell::all(bands.len(), vehicles);
    let members = cell_members(&cells, &occ.rows, &banded.band, bands.len(), vehicles);
    let mut out = Vec::new();
    for (&cell, members) in cells.iter().zip(&members) {
        // The cell's rows alone (`RowSubset`): the same estimate and SE as the whole sample's.
        let w_cell: f64 = members.iter().map(|&i| occ.rows[i].weight).sum();
        let subset = design.subset(members);
        let cell_design = subset.design();
        let w = cell_design.weight;
        for outcome in Outcome::all() {
            let status: Vec<Option<bool>> =
                members.iter().map(|&i| outcome.of(&occ.rows[i])).collect();
            let x: Vec<f64> = status
                .iter()
                .map(|s| f64::from(u8::from(s.is_some())))
                .collect();
            let y: Vec<f64> = status
                .iter()
                .map(|s| f64::from(u8::from(*s == Some(true))))
                .collect();
            let rows = status.iter().filter(|s| s.is_some()).count();
            let events = status.iter().filter(|s| **s == Some(true)).count();
            let w_known: f64 = w.iter().zip(&x).map(|(w, k)| w * k).sum();
            let r = cell_design.ratio(&y, &x);
            let share = (w_known > 0.0).then_some(r.estimate);
            let ci = r.interval(confidence);
            out.push(FieldDoseRow {
                sample: sample.name,
                years: years.clone(),
                cell,
                outcome,
                share,
                se: share.and(r.se),
                ci_lo: share.and(ci.map(|c| c.0)),
                ci_hi: share.and(ci.map(|c| c.1)),
                rows,
                events,
                annual_occupants: w_cell / n_years,
                unknown_share: if w_cell > 0.0 {
                    (1.0 - w_known / w_cell).max(0.0)
                } else {
                    0.0
                },
            });
        }
    }
    out
}

/// One row of `field_belt_ratio.parquet`: in a delta-V band (`None`: all), the ratio of an
/// outcome's share among unbelted occupants to its share among belted ones, with a
/// design-based interval that counts the two shares' covariance within PSUs.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct BeltRatioRow {
    pub(crate) sample: &'static str,
    pub(crate) years: String,
    pub(crate) band: Option<usize>,
    pub(crate) outcome: Outcome,
    pub(crate) ratio: Option<f64>,
    pub(crate) se_log: Option<f64>,
    pub(crate) ci_lo: Option<f64>,
    pub(crate) ci_hi: Option<f64>,
    /// Rows of known outcome, unbelted and belted.
    pub(crate) rows_unbelted: usize,
    pub(crate) rows_belted: usize,
}

/// The outcomes whose unbelted/belted ratio is reported.
pub(crate) const RATIO_OUTCOMES: [Outcome; 2] = [Outcome::MaisAtLeast(3), Outcome::Death];

/// The unbelted/belted ratios of one sample, each band and `all`, air bag and vehicle pooled.
pub(crate) fn field_belt_ratio_rows(
    sample: &Sample,
    occ: &Occupants,
    bands: &DoseBands,
    dvest: &DvBands,
    settings: &ValidationSettings,
    confidence: f64,
) -> Vec<BeltRatioRow> {
    let banded = BandedRows::new(occ, bands, dvest, settings.dvest_rows);
    let (design, band_of) = (banded.design(), &banded.band);
    let mut out = Vec::new();
    for band in std::iter::once(None).chain((0..bands.len()).map(Some)) {
        for outcome in RATIO_OUTCOMES {
            let (mut y, mut a, mut b) = (Vec::new(), Vec::new(), Vec::new());
            for (o, ob) in occ.rows.iter().zip(band_of) {
                let known = outcome.of(o);
                let inside = band.is_none_or(|x| *ob == Some(x)) && known.is_some();
                y.push(f64::from(u8::from(known == Some(true))));
                a.push(f64::from(u8::from(
                    inside && o.belt == Some(Belt::Unbelted),
                )));
                b.push(f64::from(u8::from(inside && o.belt == Some(Belt::Belted))));
            }
            let count = |v: &[f64]| v.iter().filter(|x| **x > 0.0).count();
            let r = design.share_ratio(&y, &a, &b);
            let ratio = r.estimate.is_finite().then_some(r.estimate);
            let ci = ratio.and(r.interval(confidence));
            out.push(BeltRatioRow {
                sample: sample.name,
                years: sample.years.to_string(),
                band,
                outcome,
                ratio,
                se_log: ratio.and(r.se_log),
                ci_lo: ci.map(|c| c.0),
                ci_hi: ci.map(|c| c.1),
                rows_unbelted: count(&a),
                rows_belted: count(&b),
            });
        }
    }
    out
}

/// `field_belt_ratio.parquet`.
pub(crate) fn field_belt_ratio_frame(
    rows: &[BeltRatioRow],
    bands: &DoseBands,
) -> PolarsResult<DataFrame> {
    let band = |b: Option<usize>| b.map_or(ALL_BANDS.to_string(), |b| bands.label(b));
    df!(
        "sample" => rows.iter().map(|r| r.sample).collect::<Vec<_>>(),
        "years" => rows.iter().map(|r| r.years.as_str()).collect::<Vec<_>>(),
        "band" => rows.iter().map(|r| band(r.band)).collect::<Vec<_>>(),
        "outcome" => rows.iter().map(|r| r.outcome.as_str()).collect::<Vec<_>>(),
        "ratio" => rows.iter().map(|r| r.ratio).collect::<Vec<_>>(),
        "se_log" => rows.iter().map(|r| r.se_log).collect::<Vec<_>>(),
        "ci_lo" => rows.iter().map(|r| r.ci_lo).collect::<Vec<_>>(),
        "ci_hi" => rows.iter().map(|r| r.ci_hi).collect::<Vec<_>>(),
        "rows_unbelted" => rows.iter().map(|r| r.rows_unbelted as i64).collect::<Vec<_>>(),
        "rows_belted" => rows.iter().map(|r| r.rows_belted as i64).collect::<Vec<_>>(),
    )
}

fn opt_label<L: Label>(v: Option<L>) -> &'static str {
    v.map_or(ALL_BANDS, |l| l.as_str())
}

/// `field_dose.parquet`.
pub(crate) fn field_dose_frame(
    rows: &[FieldDoseRow],
    bands: &DoseBands,
) -> PolarsResult<DataFrame> {
    let band = |c: &Cell| c.band.map_or(ALL_BANDS.to_string(), |b| bands.label(b));
    let lo = |c: &Cell| c.band.map(|b| bands.interval(b).0);
    let hi = |c: &Cell| {
        c.band
            .map(|b| bands.interval(b).1)
            .filter(|h| h.is_finite())
    };
    df!(
        "sample" => rows.iter().map(|r| r.sample).collect::<Vec<_>>(),
        "years" => rows.iter().map(|r| r.years.as_str()).collect::<Vec<_>>(),
        "band" => rows.iter().map(|r| band(&r.cell)).collect::<Vec<_>>(),
        "band_lo_kph" => rows.iter().map(|r| lo(&r.cell)).collect::<Vec<_>>(),
        "band_hi_kph" => rows.iter().map(|r| hi(&r.cell)).collect::<Vec<_>>(),
        "belt" => rows.iter().map(|r| opt_label(r.cell.belt)).collect::<Vec<_>>(),
        "airbag" => rows.iter().map(|r| opt_label(r.cell.airbag)).collect::<Vec<_>>(),
        "vehicle" => rows.iter().map(|r| opt_label(r.cell.vehicle)).collect::<Vec<_>>(),
        "outcome" => rows.iter().map(|r| r.outcome.as_str()).collect::<Vec<_>>(),
        "share" => rows.iter().map(|r| r.share).collect::<Vec<_>>(),
        "se" => rows.iter().map(|r| r.se).collect::<Vec<_>>(),
        "ci_lo" => rows.iter().map(|r| r.ci_lo).collect::<Vec<_>>(),
        "ci_hi" => rows.iter().map(|r| r.ci_hi).collect::<Vec<_>>(),
        "rows" => rows.iter().map(|r| r.rows as i64).collect::<Vec<_>>(),
        "events" => rows.iter().map(|r| r.events as i64).collect::<Vec<_>>(),
        "annual_occupants" => rows.iter().map(|r| r.annual_occupants).collect::<Vec<_>>(),
        "unknown_share" => rows.iter().map(|r| r.unknown_share).collect::<Vec<_>>(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every row is placed in exactly the cells whose definition it meets, for rows of every
    /// combination of known and unknown belt, air bag and band.
    #[test]
    fn cell_members_are_the_rows_each_cell_contains() {
        use super::super::input::testdata::{frame, row};
        let mut rows = Vec::new();
        for (k, vehicle) in ["car", "ltv"].into_iter().enumerate() {
            for belt in [Some("belted"), Some("unbelted"), None] {
                for airbag in [Some("available"), Some("unavailable"), None] {
                    for dv in [Some(10.0), Some(30.0), Some(70.0), None] {
                        let mut r = row();
                        (r.vehicle, r.belt, r.airbag, r.dv) = (vehicle, belt, airbag, dv);
                        r.psu = 1 + k as i32;
                        rows.push(r);
                    }
                }
            }
        }
        let occ = Occupants::from_frame(&frame(&rows)).expect("test frame");
        let bands = ValidationSettings::default().bands();
        let dvest = DvBands::embedded();
        let band: Vec<Option<usize>> = occ
            .rows
            .iter()
            .map(|o| bands.of_occupant(o, &dvest, true))
            .collect();
        let vehicles = [VehicleClass::Car, VehicleClass::Ltv];
        let cells = Cell::all(bands.len(), &vehicles);
        let members = cell_members(&cells, &occ.rows, &band, bands.len(), &vehicles);
        assert_eq!(members.len(), cells.len());
        for (c, m) in cells.iter().zip(&members) {
            let expected: Vec<usize> = (0..occ.rows.len())
                .filter(|&i| c.contains(&occ.rows[i], band[i]))
                .collect();
            assert_eq!(*m, expected, "cell {c:?}");
        }
        // the all-margins cell holds every row
        assert_eq!(members[0].len(), occ.rows.len());
    }

    #[test]
    fn bands_label_and_place_whole_km_h_values() {
        let b = ValidationSettings::default().bands();
        let labels: Vec<String> = (0..b.len()).map(|i| b.label(i)).collect();
        assert_eq!(labels, ["0-24", "25-39", "40-54", "55+"]);
        assert_eq!(b.of_value(24.0), Some(0));
        assert_eq!(b.of_value(25.0), Some(1));
        assert_eq!(b.of_value(160.0), Some(3));
        // Every DVEST band lies inside one dose band with the default edges.
        let dvest = DvBands::embedded();
        for band in &dvest.band {
            assert!(
                b.of_interval(band.lo_kph, band.hi_kph).is_some(),
                "{band:?}"
            );
        }
        let coarse = DoseBands {
            lower: vec![0.0, 30.0],
        };
        assert_eq!(coarse.of_interval(25.0, 40.0), None);
    }

    #[test]
    fn samples_split_the_run_years() {
        let v = ValidationSettings {
            fit_years: Some("2005-2009".parse().unwrap()),
            ..Default::default()
        };
        let run: Years = "2005-2011".parse().unwrap();
        let s = samples(&run, &v);
        let names: Vec<(&str, String)> = s.iter().map(|s| (s.name, s.years.to_string())).collect();
        assert_eq!(
            names,
            [
                ("all", "2005-2011".to_string()),
                ("fit", "2005-2009".to_string()),
                ("check", "2010-2011".to_string())
            ]
        );
        // A run on unseen years has no fit part; a run inside the fit years no check part.
        let unseen: Years = "2012-2013".parse().unwrap();
        assert_eq!(samples(&unseen, &v).len(), 1);
        let inside: Years = "2006-2007".parse().unwrap();
        assert_eq!(samples(&inside, &v).len(), 1);
        let bad = ValidationSettings {
            fit_years: Some("2005-2009".parse().unwrap()),
            check_years: Some("2009-2011".parse().unwrap()),
            ..Default::default()
        };
        assert!(bad.validate().unwrap_err().to_string().contains("2009"));
    }
}
