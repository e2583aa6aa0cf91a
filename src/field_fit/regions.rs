//! The injuries of body regions the model does not simulate (abdomen, spine, pelvis, upper and
//! lower extremities below the knee, face, neck), as a field-fitted term with a physical
//! reading: the probability `q(band, belt)` that an occupant of a delta-V band and belt state
//! has a serious (AIS 3+) injury to such a region, with one set of level shares
//! P(AIS ≥ k | AIS ≥ 3), k = 4, 5, 6, shared by every cell. It adds no minor injury of its own
//! (P(≥1) = P(≥2) = P(≥3) = q) — those the simulated regions already over-explain.
//!
//! It enters a case's MAIS as one more independent region (the `independent_max` rule):
//! P(MAIS ≥ k) = 1 − (1 − S_k)(1 − q_k), with S_k the simulated regions' combination. A case
//! spanning several bands takes the band-weighted mean of q (the combination is linear in q).
//!
//! Fit (fit years only, from a run of the physics alone on those years): in each cell the
//! model's MAIS 3+ share is S + q(1 − S), so q = (F − S)/(1 − S) reproduces the field share F,
//! clamped at 0 where the physics already reaches it. A cell with fewer than `min_rows` field
//! rows takes its band's value with both belt states pooled. Then the level shares: the
//! all-occupant MAIS k+ share is Σ_c w_c [S_kc + q_c r_k (1 − S_kc)], linear in r_k, solved for
//! the field's share and kept non-increasing in k within [0, 1].

use serde::{Deserialize, Serialize};

use super::InvalidTable;
use crate::stats::dose::DoseBands;

/// Fewer field rows than this in a band × belt cell: the band's value, belts pooled.
pub(crate) const DEFAULT_MIN_ROWS: usize = 100;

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

/// The term: every band × belt cell and the shared level shares.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OtherRegions {
    pub(crate) delta_v_bands_kph: Vec<f64>,
    pub min_rows: usize,
    /// P(AIS ≥ k | AIS ≥ 3) of the unsimulated regions, k = 4, 5, 6.
    pub(crate) given_serious: [f64; 3],
    pub cell: Vec<RegionCell>,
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
        let r = self.given_serious;
        if !r.iter().all(|&x| prob(x)) || r[1] > r[0] || r[2] > r[1] {
            return Err(InvalidTable(format!(
                "other_regions: given_serious {r:?} must be probabilities, non-increasing"
            )));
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

    /// The term's P(AIS ≥ k), k = 1..6, for serious-injury probability `q`.
    pub fn at_least(&self, q: f64) -> [f64; 6] {
        let r = self.given_serious;
        [q, q, q, q * r[0], q * r[1], q * r[2]]
    }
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
}

/// Fit the term. `cells[band][belt]` are the physics-only shares of the fit years' sample by
/// band and belt (in [`BELTS`] order), `pooled[band]` the band's with both belts together,
/// `field_all` the field's all-occupant MAIS k+ shares, k = 4, 5, 6.
pub(crate) fn fit(
    bands: &DoseBands,
    cells: &[[CellShares; 2]],
    pooled: &[CellShares],
    field_all: [f64; 3],
    min_rows: usize,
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
    let mut given = [0.0; 3];
    let mut cap = 1.0;
    for (i, k) in (3..6).enumerate() {
        let model: f64 = qs.iter().map(|(_, c)| c.weight * c.model[k]).sum();
        let room: f64 = qs
            .iter()
            .map(|(q, c)| c.weight * q * (1.0 - c.model[k]))
            .sum();
        let r = if room > 0.0 {
            ((field_all[i] - model) / room).clamp(0.0, cap)
        } else {
            0.0
        };
        given[i] = r;
        cap = r;
    }
    let t = OtherRegions {
        delta_v_bands_kph: bands.lower.clone(),
        min_rows,
        given_serious: given,
        cell,
    };
    t.check()?;
    Ok(t)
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
        let t = fit(&bands(), &cells, &pooled, [0.04, 0.01, 0.002], 100).expect("fits");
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
    fn a_bad_table_is_refused() {
        let cells = vec![
            [shares(0.5, 0.02, 0.05, 500), shares(0.5, 0.1, 0.3, 200)],
            [shares(0.0, 0.0, 0.0, 500), shares(0.0, 0.0, 0.0, 500)],
        ];
        let pooled = vec![shares(1.0, 0.05, 0.1, 700), shares(0.0, 0.0, 0.0, 1000)];
        let mut t = fit(&bands(), &cells, &pooled, [0.0; 3], 100).expect("fits");
        t.given_serious = [0.1, 0.2, 0.0];
        assert!(t.check().is_err());
        t.given_serious = [0.1, 0.0, 0.0];
        t.cell.pop();
        assert!(t.check().unwrap_err().to_string().contains("has 0 cells"));
    }
}
