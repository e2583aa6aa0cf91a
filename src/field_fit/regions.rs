//! The injuries of body regions the model does not simulate (abdomen, spine, pelvis, upper and
//! lower extremities below the knee, face, neck), as a field-fitted term with a physical
//! reading: the probability `q(band, belt)` that an occupant of a delta-V band and belt state
//! has a serious (AIS 3+) injury to such a region, and the level shares P(AIS ≥ k | AIS ≥ 3),
//! k = 4, 5, 6, of those injuries by delta-V band: at low severity a serious injury of these
//! regions is mostly an AIS 3 extremity fracture, at high severity abdominal, spinal and pelvic
//! injuries of AIS 4–5 take a larger part. It adds no minor injury of its own
//! (P(≥1) = P(≥2) = P(≥3) = q) — those the simulated regions already over-explain.
//!
//! Beside it, by crash mode (`minor`): the probability of a minor (AIS 1) injury to an
//! unsimulated region — contusions, abrasions, lacerations, neck strain — beyond what the
//! simulated regions and the serious term give. In the field, occupants of two-vehicle head-on
//! crashes are far less often uninjured than single-vehicle occupants at the same delta-V and
//! belt state (fit years, belted, 0–24 km/h: MAIS 0 36% against 59%; check years 53% against
//! 63%), which the simulated regions do not reproduce. It moves occupants from MAIS 0 to MAIS 1
//! only: every level from AIS 2 up is unchanged. Fitted last, on the fit years, so that each
//! mode's MAIS 1+ share of all occupants (with and without a field delta-V) is the field's:
//! the model's share with everything else in place, A, takes m(1 − A) more, so
//! m = (F − A)/(1 − A), clamped at 0 where the model already reaches the field; a mode with
//! fewer than `min_rows` field rows gets none.
//!
//! It enters a case's MAIS as one more independent region (the `independent_max` rule):
//! P(MAIS ≥ k) = 1 − (1 − S_k)(1 − q_k), with S_k the simulated regions' combination. A case
//! spanning several bands takes the band-weighted mean of q (the combination is linear in q).
//!
//! Fit (fit years only, from a run of the physics alone on those years): in each cell the
//! model's MAIS 3+ share is S + q(1 − S), so q = (F − S)/(1 − S) reproduces the field share F,
//! clamped at 0 where the physics already reaches it. A cell with fewer than `min_rows` field
//! rows takes its band's value with both belt states pooled. Then the level shares: a band's
//! MAIS k+ share is Σ_c w_c [S_kc + q_c r_kb (1 − S_kc)] / Σ_c w_c over its two belt cells,
//! linear in r_kb and solved for the band's field share; where the three solutions are not
//! non-increasing in k (the physics above the field at one level and below it at the next)
//! they are pooled by weighted isotonic regression. A band with fewer than `min_events` field
//! rows at MAIS ≥ k takes the all-band value r_k for that level (`pooled`), solved the same
//! way from the all-occupant shares.

use serde::{Deserialize, Serialize};

use super::InvalidTable;
use crate::stats::dose::DoseBands;

/// Fewer field rows than this in a band × belt cell: the band's value, belts pooled.
pub(crate) const DEFAULT_MIN_ROWS: usize = 100;
/// Fewer field rows than this at MAIS ≥ k in a band: the all-band level share for that k.
pub(crate) const DEFAULT_MIN_EVENTS: usize = 10;

/// One band × belt cell.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RegionCell {
    /// Band label ("0-24", …).
    pub band: String,
    /// `belted` or `unbelted`.
    pub belt: String,
    /// P(serious injury to an unsimulated region).
    pub q: f64,
    /// The fit years' field MAIS 3+ share of the cell and the physics' share beside it.
    pub(crate) field_share: f64,
    pub physics_share: f64,
    pub(crate) field_rows: usize,
    pub pooled: bool,
}

/// The level shares of one delta-V band.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BandSeverity {
    /// Band label ("0-24", …).
    pub band: String,
    /// P(AIS ≥ k | AIS ≥ 3), k = 4, 5, 6, in this band.
    pub given_serious: [f64; 3],
    /// The fit years' field MAIS k+ share of the band and its rows at that level, k = 4, 5, 6.
    pub(crate) field_share: [f64; 3],
    pub(crate) field_events: [usize; 3],
    /// Level k took the all-band value (fewer than `min_events` field rows).
    pub pooled: [bool; 3],
}

/// The minor-injury part of one crash mode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModeMinor {
    /// Crash mode (`single`, `headon`).
    pub mode: String,
    /// P(minor (AIS 1) injury to an unsimulated region, beyond the rest of the model).
    pub p: f64,
    /// The fit years' field MAIS 1+ share of the mode's occupants, the model's before this
    /// part, and the field rows.
    pub(crate) field_share: f64,
    pub model_share: f64,
    pub(crate) field_rows: usize,
}

/// The term: every band × belt cell and the level shares by band.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OtherRegions {
    pub(crate) delta_v_bands_kph: Vec<f64>,
    pub min_rows: usize,
    /// Fewer field rows than this at MAIS ≥ k in a band: that band takes `given_serious`.
    #[serde(default)]
    pub min_events: usize,
    /// P(AIS ≥ k | AIS ≥ 3) of the unsimulated regions over all bands, k = 4, 5, 6: the value
    /// of a band without its own (a table fitted before the level shares had bands has only
    /// this one set).
    pub(crate) given_serious: [f64; 3],
    /// The level shares of each band, in band order.
    #[serde(default)]
    pub severity: Vec<BandSeverity>,
    pub cell: Vec<RegionCell>,
    /// The minor-injury part by crash mode (none in a table fitted before it existed).
    #[serde(default)]
    pub minor: Vec<ModeMinor>,
}

/// The belt states of a cell.
pub(crate) const BELTS: [&str; 2] = ["belted", "unbelted"];

impl OtherRegions {
    pub(crate) fn bands(&self) -> DoseBands {
        DoseBands {
            lower: self.delta_v_bands_kph.clone(),
        }
    }

    /// Every band × belt cell once, probabilities in [0, 1], level shares non-increasing.
    pub(crate) fn check(&self) -> Result<(), InvalidTable> {
        let bands = self.bands();
        for b in 0..bands.len() {
            let label = bands.label(b);
            for belt in BELTS {
                let n = self
                    .cell
                    .iter()
                    .filter(|c| c.band == label && c.belt == belt)
                    .count();
                if n != 1 {
                    return Err(InvalidTable(format!(
                        "other_regions: band {label}, {belt} has {n} cells, expected 1"
                    )));
                }
            }
        }
        let prob = |x: f64| x.is_finite() && (0.0..=1.0).contains(&x);
        if let Some(c) = self.cell.iter().find(|c| !prob(c.q)) {
            return Err(InvalidTable(format!(
                "other_regions: band {}, {}: q = {} is not a probability",
                c.band, c.belt, c.q
            )));
        }
        for m in &self.minor {
            if !prob(m.p) {
                return Err(InvalidTable(format!(
                    "other_regions: minor injury of mode {}: p = {} is not a probability",
                    m.mode, m.p
                )));
            }
            if self.minor.iter().filter(|o| o.mode == m.mode).count() != 1 {
                return Err(InvalidTable(format!(
                    "other_regions: mode {} has more than one minor-injury row",
                    m.mode
                )));
            }
        }
        let levels_ok = |r: &[f64; 3]| r.iter().all(|&x| prob(x)) && r[1] <= r[0] && r[2] <= r[1];
        let r = self.given_serious;
        if !levels_ok(&r) {
            return Err(InvalidTable(format!(
                "other_regions: given_serious {r:?} must be probabilities, non-increasing"
            )));
        }
        if !self.severity.is_empty() {
            if self.severity.len() != bands.len() {
                return Err(InvalidTable(format!(
                    "other_regions: {} severity rows for {} bands",
                    self.severity.len(),
                    bands.len()
                )));
            }
            for (b, sv) in self.severity.iter().enumerate() {
                if sv.band != bands.label(b) {
                    return Err(InvalidTable(format!(
                        "other_regions: severity row {} is band {}, expected {}",
                        b + 1,
                        sv.band,
                        bands.label(b)
                    )));
                }
                if !levels_ok(&sv.given_serious) {
                    return Err(InvalidTable(format!(
                        "other_regions: band {}: given_serious {:?} must be probabilities, \
                         non-increasing",
                        sv.band, sv.given_serious
                    )));
                }
            }
        }
        Ok(())
    }

    /// The table's bands must be the run's.
    pub(crate) fn check_bands(&self, bands: &DoseBands) -> Result<(), InvalidTable> {
        if self.delta_v_bands_kph != bands.lower {
            return Err(InvalidTable(format!(
                "the other-regions term was fitted on delta-V bands {:?} km/h, the run uses {:?} \
                 (rerun `fsm calibrate` with the run's [validation] delta_v_bands_kph)",
                self.delta_v_bands_kph, bands.lower
            )));
        }
        Ok(())
    }

    /// q of band index `band` and belt state `belt` (0 for an unknown state).
    pub fn q(&self, band: usize, belt: &str) -> f64 {
        let label = self.bands().label(band);
        self.cell
            .iter()
            .find(|c| c.band == label && c.belt == belt)
            .map_or(0.0, |c| c.q)
    }

    /// P(AIS ≥ k | AIS ≥ 3), k = 4, 5, 6, in band index `band`.
    pub fn given_serious(&self, band: usize) -> [f64; 3] {
        self.severity
            .get(band)
            .map_or(self.given_serious, |s| s.given_serious)
    }

    /// The term's P(AIS ≥ k), k = 1..6, in band index `band` for belt state `belt`.
    pub fn at_least(&self, band: usize, belt: &str) -> [f64; 6] {
        let q = self.q(band, belt);
        let r = self.given_serious(band);
        [q, q, q, q * r[0], q * r[1], q * r[2]]
    }

    /// P(minor injury) of crash mode `mode` (0 for a mode without a row).
    pub fn minor(&self, mode: &str) -> f64 {
        self.minor
            .iter()
            .find(|m| m.mode == mode)
            .map_or(0.0, |m| m.p)
    }

    /// A term's P(AIS ≥ k), k = 1..6, with the minor-injury part of crash mode `mode`
    /// combined in as one more independent region (it adds at AIS 1 only).
    pub fn with_minor(&self, at_least: [f64; 6], mode: &str) -> [f64; 6] {
        add_minor(at_least, self.minor(mode))
    }

    /// The term's P(AIS ≥ k), k = 1..6, of a case whose severity falls in band b with
    /// probability `fractions[b]`: the band-weighted mean (each band's term is linear in its
    /// probabilities, and so is the combination with the simulated regions).
    pub fn at_least_over(&self, fractions: &[f64], belt: &str) -> [f64; 6] {
        let mut out = [0.0; 6];
        for (b, &f) in fractions.iter().enumerate() {
            if f == 0.0 {
                continue;
            }
            for (o, a) in out.iter_mut().zip(self.at_least(b, belt)) {
                *o += f * a;
            }
        }
        out
    }
}

/// A term's P(AIS ≥ k), k = 1..6, with an independent minor injury of probability `m` (AIS 1
/// only) combined in.
pub fn add_minor(mut at_least: [f64; 6], m: f64) -> [f64; 6] {
    if m > 0.0 {
        at_least[0] = 1.0 - (1.0 - at_least[0]) * (1.0 - m);
    }
    at_least
}

/// Combine one more independent region into a probability vector over MAIS 0..6: `s` the
/// simulated regions' vector, `at_least` the added region's P(AIS ≥ k), k = 1..6.
pub fn combine(s: &[f64; 7], at_least: &[f64; 6]) -> [f64; 7] {
    // cumulative P(≥k) of the simulated regions, k = 0..6 (P(≥0) = 1)
    let mut cum = [0.0; 8];
    for k in (0..7).rev() {
        cum[k] = cum[k + 1] + s[k];
    }
    let mut both = [0.0; 8];
    both[0] = cum[0];
    for k in 1..7 {
        both[k] = 1.0 - (1.0 - cum[k].min(1.0)) * (1.0 - at_least[k - 1]);
    }
    let mut out = [0.0; 7];
    for k in 0..7 {
        out[k] = (both[k] - both[k + 1]).max(0.0);
    }
    out
}

/// One cell of a physics-only dose-response table, as the fit reads it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct CellShares {
    /// The cell's share of the case weight (Σ p_iB).
    pub(crate) weight: f64,
    /// The model's MAIS k+ share, k = 1..6.
    pub(crate) model: [f64; 6],
    /// The field's MAIS 3+ share and rows.
    pub(crate) field_3plus: f64,
    pub(crate) field_rows: usize,
    /// The field's MAIS k+ share, its SE and its rows at that level, k = 4, 5, 6.
    pub(crate) field_high: [f64; 3],
    pub(crate) field_high_se: [f64; 3],
    pub(crate) field_high_events: [usize; 3],
}

/// Fit the term. `cells[band][belt]` are the physics-only shares of the fit years' sample by
/// band and belt (in [`BELTS`] order), `pooled[band]` the band's with both belts together
/// (its `field_high` the band's field MAIS 4+..6+ shares), `field_all` the field's
/// all-occupant MAIS k+ shares, k = 4, 5, 6, and their SEs.
pub(crate) fn fit(
    bands: &DoseBands,
    cells: &[[CellShares; 2]],
    pooled: &[CellShares],
    field_all: ([f64; 3], [f64; 3]),
    min_rows: usize,
    min_events: usize,
) -> Result<OtherRegions, InvalidTable> {
    if cells.len() != bands.len() || pooled.len() != bands.len() {
        return Err(InvalidTable(format!(
            "other_regions: {} band rows for {} bands",
            cells.len(),
            bands.len()
        )));
    }
    let q_of = |c: &CellShares| {
        let s = c.model[2];
        if s >= 1.0 {
            0.0
        } else {
            ((c.field_3plus - s) / (1.0 - s)).clamp(0.0, 1.0)
        }
    };
    let mut cell = Vec::new();
    let mut qs = Vec::new();
    for (b, pair) in cells.iter().enumerate() {
        for (j, c) in pair.iter().enumerate() {
            let small = c.field_rows < min_rows;
            let q = if small { q_of(&pooled[b]) } else { q_of(c) };
            qs.push((q, *c));
            cell.push(RegionCell {
                band: bands.label(b),
                belt: BELTS[j].into(),
                q,
                field_share: c.field_3plus,
                physics_share: c.model[2],
                field_rows: c.field_rows,
                pooled: small,
            });
        }
    }
    let given = level_shares(&qs, field_all.0, field_all.1, [None; 3]);
    let mut severity = Vec::with_capacity(bands.len());
    for (b, band) in pooled.iter().enumerate() {
        let few = band.field_high_events.map(|n| n < min_events);
        let fixed: [Option<f64>; 3] = std::array::from_fn(|i| few[i].then_some(given[i]));
        let r = level_shares(
            &qs[2 * b..2 * b + 2],
            band.field_high,
            band.field_high_se,
            fixed,
        );
        severity.push(BandSeverity {
            band: bands.label(b),
            given_serious: r,
            field_share: band.field_high,
            field_events: band.field_high_events,
            pooled: few,
        });
    }
    let t = OtherRegions {
        delta_v_bands_kph: bands.lower.clone(),
        min_rows,
        min_events,
        given_serious: given,
        severity,
        cell,
        minor: Vec::new(),
    };
    t.check()?;
    Ok(t)
}

/// One crash mode's MAIS 1+ shares as the minor-injury fit reads them: the model's with the
/// rest of the term in place, the field's, and the field rows.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct ModeShares {
    pub(crate) mode: String,
    pub(crate) model: f64,
    pub(crate) field: f64,
    pub(crate) field_rows: usize,
}

/// The minor-injury part: per mode m = (F − A)/(1 − A), clamped to [0, 1]; none for a mode
/// with fewer than `min_rows` field rows.
pub(crate) fn fit_minor(modes: &[ModeShares], min_rows: usize) -> Vec<ModeMinor> {
    modes
        .iter()
        .map(|s| {
            let p = if s.field_rows < min_rows || s.model >= 1.0 {
                0.0
            } else {
                ((s.field - s.model) / (1.0 - s.model)).clamp(0.0, 1.0)
            };
            ModeMinor {
                mode: s.mode.clone(),
                p,
                field_share: s.field,
                model_share: s.model,
                field_rows: s.field_rows,
            }
        })
        .collect()
}

/// P(AIS ≥ k | AIS ≥ 3), k = 4, 5, 6, for the `cells` (q_c, shares) of one band or of all
/// bands: the model's MAIS k+ share of those cells, Σ_c w_c [S_kc + q_c r_k (1 − S_kc)] / Σ_c w_c,
/// is linear in r_k, and r_k = `field[k]` solves each level alone. The three must also be
/// non-increasing in k and within [0, 1]; where the solutions break that (the physics already
/// above the field at one level, below it at the next) the levels are pooled by weighted
/// isotonic regression, each weighted by its precision on the share scale,
/// (∂share/∂r_k / field SE_k)², so the better-measured level moves less. A level marked in
/// `fixed` takes that value instead (capped by the level before it) and takes no part in the
/// pooling of the others.
fn level_shares(
    cells: &[(f64, CellShares)],
    field: [f64; 3],
    field_se: [f64; 3],
    fixed: [Option<f64>; 3],
) -> [f64; 3] {
    let w: f64 = cells.iter().map(|(_, c)| c.weight).sum();
    if w <= 0.0 {
        return fixed.map(|f| f.unwrap_or(0.0));
    }
    // each free level's own solution and its precision; the fixed ones wait
    let mut free: Vec<(usize, f64, f64)> = Vec::with_capacity(3);
    for (i, k) in (3..6).enumerate() {
        if fixed[i].is_some() {
            continue;
        }
        let model: f64 = cells
            .iter()
            .map(|(_, c)| c.weight * c.model[k])
            .sum::<f64>()
            / w;
        let slope: f64 = cells
            .iter()
            .map(|(q, c)| c.weight * q * (1.0 - c.model[k]))
            .sum::<f64>()
            / w;
        let est = if slope > 0.0 {
            (field[i] - model) / slope
        } else {
            0.0
        };
        // a level the term cannot move carries (almost) no weight
        let precision = (slope / field_se[i].max(MIN_SE)).powi(2).max(MIN_PRECISION);
        free.push((i, est, precision));
    }
    let values: Vec<f64> = free.iter().map(|f| f.1).collect();
    let weights: Vec<f64> = free.iter().map(|f| f.2).collect();
    let pooled = non_increasing(&values, &weights);
    // the fixed levels fill in, and every level stays within [0, its predecessor]
    let mut r = [0.0; 3];
    let mut cap = 1.0_f64;
    for i in 0..3 {
        let v = match fixed[i] {
            Some(v) => v,
            None => free
                .iter()
                .position(|f| f.0 == i)
                .map_or(0.0, |j| pooled[j]),
        };
        r[i] = v.clamp(0.0, cap);
        cap = r[i];
    }
    r
}

/// Floor of a field share's SE in the isotonic weights (a share measured as exactly 0 or 1).
const MIN_SE: f64 = 1e-6;
/// Floor of a level's isotonic weight (a level the term cannot move).
const MIN_PRECISION: f64 = 1e-12;

/// The weighted least-squares non-increasing sequence nearest `x` (pool adjacent violators).
fn non_increasing(x: &[f64], w: &[f64]) -> Vec<f64> {
    // blocks of (value, weight, length), merged while a block exceeds the one before it
    let mut blocks: Vec<(f64, f64, usize)> = Vec::with_capacity(x.len());
    for (&v, &wt) in x.iter().zip(w) {
        blocks.push((v, wt, 1));
        while blocks.len() > 1 {
            let n = blocks.len();
            let (b, a) = (blocks[n - 1], blocks[n - 2]);
            if b.0 <= a.0 {
                break;
            }
            let wt = a.1 + b.1;
            blocks.truncate(n - 2);
            blocks.push(((a.0 * a.1 + b.0 * b.1) / wt, wt, a.2 + b.2));
        }
    }
    blocks
        .into_iter()
        .flat_map(|(v, _, len)| std::iter::repeat_n(v, len))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bands() -> DoseBands {
        DoseBands {
            lower: vec![0.0, 25.0],
        }
    }

    fn shares(weight: f64, s3: f64, field: f64, rows: usize) -> CellShares {
        CellShares {
            weight,
            model: [3.0 * s3, 2.0 * s3, s3, 0.5 * s3, 0.2 * s3, 0.1 * s3],
            field_3plus: field,
            field_rows: rows,
            field_high: [0.5 * field, 0.2 * field, 0.05 * field],
            field_high_se: [0.01, 0.005, 0.002],
            field_high_events: [rows / 4, rows / 10, rows / 40],
        }
    }

    #[test]
    fn combining_keeps_a_probability_vector_and_the_closed_form() {
        let s = [0.5, 0.2, 0.15, 0.1, 0.03, 0.015, 0.005];
        let q = [0.2, 0.2, 0.2, 0.1, 0.05, 0.01];
        let v = combine(&s, &q);
        assert!((v.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        assert!(v.iter().all(|&x| x >= 0.0));
        // P(≥3) = 1 − (1 − 0.15)(1 − 0.2)
        let ge3: f64 = v[3..].iter().sum();
        assert!((ge3 - (1.0 - 0.85 * 0.8)).abs() < 1e-12);
        // nothing added: unchanged
        let same = combine(&s, &[0.0; 6]);
        assert!(same.iter().zip(&s).all(|(a, b)| (a - b).abs() < 1e-15));
    }

    #[test]
    fn the_fit_reproduces_each_cells_field_share() {
        // physics 2 % MAIS 3+ where the field has 5 %; 10 % where it has 30 %
        let cells = vec![
            [shares(0.4, 0.02, 0.05, 500), shares(0.1, 0.10, 0.30, 200)],
            [shares(0.3, 0.06, 0.04, 400), shares(0.2, 0.10, 0.30, 50)],
        ];
        let pooled = vec![shares(0.5, 0.036, 0.10, 700), shares(0.5, 0.076, 0.12, 450)];
        let t = fit(
            &bands(),
            &cells,
            &pooled,
            ([0.04, 0.01, 0.002], [0.004, 0.002, 0.001]),
            100,
            1,
        )
        .expect("fits");
        let q = |b, belt| t.q(b, belt);
        assert!(((0.02 + q(0, "belted") * 0.98) - 0.05).abs() < 1e-12);
        assert!(((0.10 + q(0, "unbelted") * 0.90) - 0.30).abs() < 1e-12);
        // physics already above the field: nothing added
        assert_eq!(q(1, "belted"), 0.0);
        // 50 rows: the band's pooled value
        let pooled_q = (0.12 - 0.076) / (1.0 - 0.076);
        assert!((q(1, "unbelted") - pooled_q).abs() < 1e-12);
        assert!(t.cell.iter().any(|c| c.pooled && c.belt == "unbelted"));
        // the level shares reproduce the all-occupant MAIS 4+ share
        let r4 = t.given_serious[0];
        let all4: f64 = cells
            .iter()
            .enumerate()
            .flat_map(|(b, pair)| {
                let t = &t;
                pair.iter().enumerate().map(move |(j, c)| {
                    let q = t.q(b, BELTS[j]);
                    c.weight * (c.model[3] + q * r4 * (1.0 - c.model[3]))
                })
            })
            .sum();
        assert!((all4 - 0.04).abs() < 1e-12, "{all4}");
        assert!(t.given_serious[1] <= t.given_serious[0]);
        assert!(t.given_serious[2] <= t.given_serious[1]);
    }

    #[test]
    fn each_band_takes_its_own_level_shares_unless_its_rows_are_few() {
        let cells = vec![
            [shares(0.4, 0.02, 0.05, 500), shares(0.1, 0.10, 0.30, 200)],
            [shares(0.3, 0.06, 0.20, 400), shares(0.2, 0.10, 0.40, 300)],
        ];
        let mut pooled = vec![shares(0.5, 0.036, 0.10, 700), shares(0.5, 0.076, 0.28, 700)];
        // band 0: few MAIS 5+ and 6+ rows; band 1: enough of every level
        pooled[0].field_high = [0.02, 0.004, 0.001];
        pooled[0].field_high_events = [40, 5, 1];
        pooled[1].field_high = [0.12, 0.05, 0.01];
        pooled[1].field_high_events = [90, 40, 25];
        let t = fit(
            &bands(),
            &cells,
            &pooled,
            ([0.07, 0.027, 0.0055], [0.005, 0.003, 0.001]),
            100,
            20,
        )
        .expect("fits");
        assert_eq!(t.severity.len(), 2);
        // a band's MAIS k+ share, the weighted mean over its two belt cells, is its field share
        let band_share = |b: usize, k: usize| {
            let (mut num, mut w) = (0.0, 0.0);
            for (j, c) in cells[b].iter().enumerate() {
                let a = t.at_least(b, BELTS[j]);
                num += c.weight * (1.0 - (1.0 - c.model[k]) * (1.0 - a[k]));
                w += c.weight;
            }
            num / w
        };
        assert!(
            (band_share(0, 3) - 0.02).abs() < 1e-12,
            "{}",
            band_share(0, 3)
        );
        for (i, k) in (3..6).enumerate() {
            let f = pooled[1].field_high[i];
            assert!((band_share(1, k) - f).abs() < 1e-12, "band 1, {k}+");
        }
        // band 0's MAIS 5+ and 6+ take the all-band values (capped by its own 4+ value)
        assert_eq!(t.severity[0].pooled, [false, true, true]);
        let g0 = t.given_serious(0);
        assert_eq!(g0[1], t.given_serious[1].min(g0[0]));
        assert_eq!(g0[2], t.given_serious[2].min(g0[1]));
        assert!(g0[1] <= g0[0] && g0[2] <= g0[1]);
        // a case split over both bands carries the band-weighted mean of their terms
        let over = t.at_least_over(&[0.25, 0.75], "unbelted");
        let (a, b) = (t.at_least(0, "unbelted"), t.at_least(1, "unbelted"));
        for k in 0..6 {
            assert!((over[k] - (0.25 * a[k] + 0.75 * b[k])).abs() < 1e-15);
        }
        // a table without band rows uses the all-band value everywhere
        let mut old = t.clone();
        old.severity.clear();
        assert_eq!(old.given_serious(1), old.given_serious);
        assert!(old.check().is_ok());
        // a band row out of order is refused
        let mut bad = t.clone();
        bad.severity.swap(0, 1);
        assert!(bad
            .check()
            .unwrap_err()
            .to_string()
            .contains("severity row 1"));
    }

    #[test]
    fn the_minor_part_reproduces_each_modes_share_and_adds_at_ais_1_only() {
        let modes = [
            ModeShares {
                mode: "headon".into(),
                model: 0.53,
                field: 0.63,
                field_rows: 2800,
            },
            ModeShares {
                mode: "single".into(),
                model: 0.47,
                field: 0.44,
                field_rows: 3600,
            },
            ModeShares {
                mode: "rare".into(),
                model: 0.2,
                field: 0.9,
                field_rows: 40,
            },
        ];
        let cells = vec![
            [shares(0.5, 0.02, 0.05, 500), shares(0.5, 0.1, 0.3, 200)],
            [shares(0.5, 0.06, 0.04, 400), shares(0.5, 0.1, 0.3, 300)],
        ];
        let pooled = vec![shares(1.0, 0.05, 0.1, 700), shares(1.0, 0.08, 0.2, 700)];
        let mut t = fit(
            &bands(),
            &cells,
            &pooled,
            ([0.01, 0.004, 0.001], [0.001; 3]),
            100,
            1,
        )
        .expect("fits");
        t.minor = fit_minor(&modes, 100);
        assert!(t.check().is_ok());
        // A + m (1 − A) = F where the model is below the field; nothing where it is above, or
        // where the rows are few
        let m = t.minor("headon");
        assert!((0.53 + m * (1.0 - 0.53) - 0.63).abs() < 1e-12, "{m}");
        assert_eq!(t.minor("single"), 0.0);
        assert_eq!(t.minor("rare"), 0.0);
        assert_eq!(t.minor("unknown"), 0.0);
        // combined into a case's vector: MAIS 0 loses m of itself to MAIS 1, the rest is kept
        let s = [0.5, 0.3, 0.12, 0.05, 0.02, 0.008, 0.002];
        let at = t.at_least(0, "belted");
        let plain = combine(&s, &at);
        let with = combine(&s, &t.with_minor(at, "headon"));
        assert!((with[0] - plain[0] * (1.0 - m)).abs() < 1e-15);
        assert!((with[1] - (plain[1] + m * plain[0])).abs() < 1e-15);
        for k in 2..7 {
            assert_eq!(with[k], plain[k], "MAIS {k}");
        }
        assert_eq!(t.with_minor(at, "single"), at);
        // a bad row is refused
        t.minor[0].p = 1.5;
        assert!(t
            .check()
            .unwrap_err()
            .to_string()
            .contains("not a probability"));
        t.minor[0].p = 0.1;
        t.minor[1].mode = "headon".into();
        assert!(t.check().unwrap_err().to_string().contains("more than one"));
    }

    #[test]
    fn isotonic_pooling_has_its_closed_form() {
        // already non-increasing: unchanged
        assert_eq!(non_increasing(&[0.5, 0.3, 0.1], &[1.0; 3]), [0.5, 0.3, 0.1]);
        // one violation: the pair takes its weighted mean, (−0.2·3 + 0.4·1)/4 = −0.05
        let r = non_increasing(&[-0.2, 0.4, -0.1], &[3.0, 1.0, 1.0]);
        assert!(
            (r[0] + 0.05).abs() < 1e-15 && (r[1] + 0.05).abs() < 1e-15,
            "{r:?}"
        );
        assert_eq!(r[2], -0.1);
        // a cascade: all three pooled, (0.1 + 0.2 + 0.6)/3
        let r = non_increasing(&[0.1, 0.2, 0.6], &[1.0; 3]);
        assert!(r.iter().all(|v| (v - 0.3).abs() < 1e-15), "{r:?}");
    }

    #[test]
    fn levels_in_conflict_share_the_misfit_by_precision() {
        // the physics is above the field at MAIS 4+ and below it at 5+: r4 alone would be
        // negative, r5 alone positive; pooled, both take one value between them
        let mut c = shares(1.0, 0.2, 0.3, 500);
        c.model = [0.9, 0.6, 0.2, 0.10, 0.02, 0.01];
        let cells = [(0.5, c)];
        let r = level_shares(&cells, [0.08, 0.04, 0.01], [0.01, 0.01, 0.01], [None; 3]);
        let slope = |k: usize| 0.5 * (1.0 - c.model[k]);
        let alone = |i: usize, f: f64| (f - c.model[3 + i]) / slope(3 + i);
        let (a4, a5) = (alone(0, 0.08), alone(1, 0.04));
        assert!(a4 < 0.0 && a5 > 0.0);
        let (w4, w5) = (slope(3).powi(2), slope(4).powi(2));
        let pooled = (a4 * w4 + a5 * w5) / (w4 + w5);
        assert!(
            (r[0] - pooled).abs() < 1e-12 && (r[1] - pooled).abs() < 1e-12,
            "{r:?}"
        );
        assert!(r[2] <= r[1]);
    }

    #[test]
    fn a_bad_table_is_refused() {
        let cells = vec![
            [shares(0.5, 0.02, 0.05, 500), shares(0.5, 0.1, 0.3, 200)],
            [shares(0.0, 0.0, 0.0, 500), shares(0.0, 0.0, 0.0, 500)],
        ];
        let pooled = vec![shares(1.0, 0.05, 0.1, 700), shares(0.0, 0.0, 0.0, 1000)];
        let mut t = fit(&bands(), &cells, &pooled, ([0.0; 3], [0.001; 3]), 100, 1).expect("fits");
        t.given_serious = [0.1, 0.2, 0.0];
        assert!(t.check().is_err());
        t.given_serious = [0.1, 0.0, 0.0];
        t.cell.pop();
        assert!(t.check().unwrap_err().to_string().contains("has 0 cells"));
    }
}
