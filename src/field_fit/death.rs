//! P(death | MAIS, delta-V band): the paper reads AIS 6 as fatal, but field deaths are about
//! three times the MAIS 6 count (many MAIS 4–5 occupants die), so expected deaths come from the
//! model's MAIS distribution times this field-fitted table.
//!
//! Fit: in each cell (MAIS level k, dose-response band b) the design-weighted share of
//! occupants with known death status who died of the crash, among those with MAIS k and a field
//! band b (GV.DVTOTAL, or a GV.DVEST band inside one band, as the dose-response table places
//! rows). A cell with fewer than `min_rows` rows takes the share of its MAIS level over every
//! band and unknown band (`pooled`).

use serde::{Deserialize, Serialize};

use super::InvalidTable;
use crate::stats::dose::{DoseBands, ValidationSettings};
use crate::stats::fit::DvBands;
use crate::stats::input::{Occ, Occupants};

/// One cell of the table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct DeathCell {
    pub(crate) mais: u8,
    /// Band label ("0-24", …).
    pub(crate) band: String,
    pub(crate) p: f64,
    pub(crate) se: Option<f64>,
    pub(crate) rows: usize,
    pub(crate) deaths: usize,
    pub(crate) pooled: bool,
}

/// The table: every MAIS 0..6 × band.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DeathTable {
    pub(crate) delta_v_bands_kph: Vec<f64>,
    pub(crate) min_rows: usize,
    pub(crate) cell: Vec<DeathCell>,
}

/// Fewer rows than this in a cell: use the MAIS level's share over every band.
pub(crate) const DEFAULT_MIN_ROWS: usize = 30;

impl DeathTable {
    pub(crate) fn bands(&self) -> DoseBands {
        DoseBands {
            lower: self.delta_v_bands_kph.clone(),
        }
    }

    /// Every cell present once, probabilities in [0, 1].
    pub(crate) fn check(&self) -> Result<(), InvalidTable> {
        let bands = self.bands();
        for k in 0..=6u8 {
            for b in 0..bands.len() {
                let label = bands.label(b);
                let n = self
                    .cell
                    .iter()
                    .filter(|c| c.mais == k && c.band == label)
                    .count();
                if n != 1 {
                    return Err(InvalidTable(format!(
                        "death: MAIS {k}, band {label} has {n} cells, expected 1"
                    )));
                }
            }
        }
        if let Some(c) = self
            .cell
            .iter()
            .find(|c| !(c.p.is_finite() && (0.0..=1.0).contains(&c.p)))
        {
            return Err(InvalidTable(format!(
                "death: MAIS {}, band {}: p = {} is not a probability",
                c.mais, c.band, c.p
            )));
        }
        Ok(())
    }

    /// P(death | MAIS k, band index b).
    pub fn p(&self, mais: u8, band: usize) -> f64 {
        let label = self.bands().label(band);
        self.cell
            .iter()
            .find(|c| c.mais == mais && c.band == label)
            .map_or(0.0, |c| c.p)
    }

    /// The table's bands must be the run's.
    pub(crate) fn check_bands(&self, bands: &DoseBands) -> Result<(), InvalidTable> {
        if self.delta_v_bands_kph != bands.lower {
            return Err(InvalidTable(format!(
                "the death table was fitted on delta-V bands {:?} km/h, the run uses {:?} \
                 (rerun `fsm calibrate` with the run's [validation] delta_v_bands_kph)",
                self.delta_v_bands_kph, bands.lower
            )));
        }
        Ok(())
    }
}

/// Fit the table on the occupants of the fit years.
pub(crate) fn fit(
    occ: &Occupants,
    dvest: &DvBands,
    validation: &ValidationSettings,
    min_rows: usize,
) -> DeathTable {
    let bands = validation.bands();
    let banded = crate::stats::dose::BandedRows::new(occ, &bands, dvest, validation.dvest_rows);
    let (design, band) = (banded.design(), &banded.band);
    // (share, se, rows, deaths) of the rows `keep` selects among those with known death status.
    let share = |keep: &dyn Fn(&Occ, Option<usize>) -> bool| {
        let x: Vec<f64> = occ
            .rows
            .iter()
            .zip(band)
            .map(|(o, &b)| f64::from(u8::from(o.fatal.is_some() && keep(o, b))))
            .collect();
        let y: Vec<f64> = occ
            .rows
            .iter()
            .zip(&x)
            .map(|(o, &k)| k * f64::from(u8::from(o.fatal == Some(true))))
            .collect();
        let rows = x.iter().filter(|v| **v > 0.0).count();
        let deaths = y.iter().filter(|v| **v > 0.0).count();
        let r = design.ratio(&y, &x);
        let p = if rows > 0 { r.estimate } else { 0.0 };
        (p, r.se.filter(|_| rows > 0), rows, deaths)
    };
    let mut cell = Vec::new();
    for k in 0..=6u8 {
        let margin = share(&|o, _| o.mais == Some(k));
        for b in 0..bands.len() {
            let own = share(&|o, ob| o.mais == Some(k) && ob == Some(b));
            let pooled = own.2 < min_rows;
            let (p, se, rows, deaths) = if pooled { margin } else { own };
            cell.push(DeathCell {
                mais: k,
                band: bands.label(b),
                p,
                se,
                rows,
                deaths,
                pooled,
            });
        }
    }
    DeathTable {
        delta_v_bands_kph: bands.lower.clone(),
        min_rows,
        cell,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stats::input::testdata::{frame, row};

    /// Planted codes: MAIS 5 rows in band 40-54 (half of them fatal, weights equal), a few
    /// MAIS 5 rows elsewhere (too few: pooled), MAIS 0 never fatal, unknown death status
    /// left out of the denominator.
    #[test]
    fn death_shares_on_planted_codes() {
        let mut rows = Vec::new();
        for i in 0..40 {
            let mut r = row();
            r.psu = i % 8;
            r.mais = Some(5);
            r.dv = Some(45.0);
            r.fatal = Some(i % 2 == 0);
            rows.push(r);
        }
        for i in 0..10 {
            let mut r = row();
            r.psu = i % 8;
            r.mais = Some(5);
            r.dv = Some(10.0);
            r.fatal = Some(true);
            rows.push(r);
        }
        for i in 0..50 {
            let mut r = row();
            r.psu = i % 8;
            r.mais = Some(0);
            r.dv = Some(10.0);
            r.fatal = if i < 5 { None } else { Some(false) };
            rows.push(r);
        }
        let occ = Occupants::from_frame(&frame(&rows)).unwrap();
        let t = fit(
            &occ,
            &DvBands::embedded(),
            &ValidationSettings::default(),
            30,
        );
        t.check().unwrap();
        let cell = |k: u8, b: &str| t.cell.iter().find(|c| c.mais == k && c.band == b).unwrap();
        let c = cell(5, "40-54");
        assert!(!c.pooled && c.rows == 40 && c.deaths == 20);
        assert!((c.p - 0.5).abs() < 1e-12);
        // 10 rows below min_rows: the MAIS 5 margin, (20 + 10) / 50.
        let c = cell(5, "0-24");
        assert!(c.pooled && c.rows == 50);
        assert!((c.p - 0.6).abs() < 1e-12);
        let c = cell(0, "0-24");
        assert_eq!((c.rows, c.deaths, c.p), (45, 0, 0.0));
        // No MAIS 6 rows at all: 0 with no SE.
        let c = cell(6, "55+");
        assert!(c.pooled && c.rows == 0 && c.se.is_none());
        assert_eq!(t.p(5, 2), 0.5);
        assert!(t
            .check_bands(&ValidationSettings::default().bands())
            .is_ok());
        assert!(t
            .check_bands(&DoseBands {
                lower: vec![0.0, 30.0]
            })
            .is_err());
    }
}
