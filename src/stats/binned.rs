//! The two fitted factors of eq. (3): p(speed | …) and p(size | …). Each cell of the factor's
//! conditioning set resolves to a fit group (falling back to the parent group below
//! `min_fit_rows` usable rows); the group's lowest-AIC PDF is integrated over the cell's bins.

use std::collections::BTreeMap;

use super::cpt::{given_string, grid_cells, resolve, CptRow, FactorTable};
use super::dose::DoseBands;
use super::fit::{bin_probabilities, fit_delta_v, DvBands, Fitting, GroupFit};
use super::input::Occ;
use super::settings::{Factor, StatsSettings, Var};
use super::speed::{bins_around, SubjectDv};
use super::stature::fit_stature;
use super::StatsError;
use crate::domain::{Case, CrashKey, GridLevels, Label, Size};
use crate::dummy::DummyTable;

/// A fitted factor: its CPT rows and the group fits behind them (one per distinct group).
pub(crate) struct Fitted {
    pub(crate) table: FactorTable,
    pub(crate) fits: Vec<GroupFit>,
    /// Speed factor only: for each crash key, the share of its bin's probability in each
    /// dose-response band (summing to 1).
    pub(crate) band_fractions: Vec<(CrashKey, Vec<f64>)>,
}

/// The share of a bin's probability under `dist` in each band: the bin cut at the band edges,
/// each part integrated by the same checked quadrature as the bins themselves.
fn band_fractions(
    dist: &super::family::Dist,
    (lo, hi): (f64, f64),
    bands: &DoseBands,
    limit: f64,
) -> Result<Vec<f64>, StatsError> {
    let tol = super::quadrature::Tolerance::default();
    let breaks = dist.breakpoints();
    let mut out = vec![0.0; bands.len()];
    for (i, o) in out.iter_mut().enumerate() {
        let (a, b) = bands.interval(i);
        let (a, b) = (a.max(lo), b.min(hi));
        if b > a {
            let inner: Vec<f64> = breaks.iter().copied().filter(|&x| x > a && x < b).collect();
            *o = super::quadrature::checked_bin(
                |x| dist.pdf(x),
                dist.prob(a, b),
                a,
                b,
                &inner,
                &tol,
                limit,
            )?
            .0;
        }
    }
    let total: f64 = out.iter().sum();
    if total > 0.0 && total.is_finite() {
        out.iter_mut().for_each(|p| *p /= total);
    } else {
        // A bin the fitted PDF gives no mass: its (zero) weight goes to the band it starts in.
        out.iter_mut().for_each(|p| *p = 0.0);
        out[bands.of_value(lo).unwrap_or(0)] = 1.0;
    }
    Ok(out)
}

/// The delta-V distribution a crash configuration's bins integrate: the group's fitted PDF f
/// for the rows with a delta-V, and for the share `unknown` of rows without one (neither
/// GV.DVTOTAL nor a DVEST band) the same PDF on a scale `scale` times as severe,
/// f(v / scale) / scale. `scale` = 1 is the missing-at-random assumption of the fit itself.
struct SeverityMix<'a> {
    dist: &'a super::family::Dist,
    unknown: f64,
    scale: f64,
}

impl SeverityMix<'_> {
    fn is_plain(&self) -> bool {
        self.unknown <= 0.0 || self.scale == 1.0
    }

    /// Each bin's probability (summing to 1) and its quadrature check.
    fn bins(&self, bins: &[(f64, f64)], limit: f64) -> Result<Vec<(f64, f64)>, StatsError> {
        let known = bin_probabilities(self.dist, bins, limit)?;
        if self.is_plain() {
            return Ok(known);
        }
        let scaled: Vec<(f64, f64)> = bins
            .iter()
            .map(|&(a, b)| (a / self.scale, b / self.scale))
            .collect();
        let unknown = bin_probabilities(self.dist, &scaled, limit)?;
        Ok(known
            .iter()
            .zip(&unknown)
            .map(|(k, u)| {
                (
                    (1.0 - self.unknown) * k.0 + self.unknown * u.0,
                    k.1.max(u.1),
                )
            })
            .collect())
    }

    /// The share of the bin's probability in each dose-response band.
    fn band_fractions(
        &self,
        (lo, hi): (f64, f64),
        bands: &DoseBands,
        limit: f64,
    ) -> Result<Vec<f64>, StatsError> {
        let known = band_fractions(self.dist, (lo, hi), bands, limit)?;
        if self.is_plain() {
            return Ok(known);
        }
        let k = self.scale;
        let scaled_bands = DoseBands {
            lower: bands.lower.iter().map(|b| b / k).collect(),
        };
        let unknown = band_fractions(self.dist, (lo / k, hi / k), &scaled_bands, limit)?;
        let (mk, mu) = (
            (1.0 - self.unknown) * self.dist.prob(lo, hi),
            self.unknown * self.dist.prob(lo / k, hi / k),
        );
        if mk + mu <= 0.0 || (mk + mu).is_nan() {
            return Ok(known);
        }
        Ok(known
            .iter()
            .zip(&unknown)
            .map(|(a, b)| (mk * a + mu * b) / (mk + mu))
            .collect())
    }
}

/// Fits keyed by group, computed once per group.
#[derive(Default)]
struct FitCache {
    fits: BTreeMap<String, GroupFit>,
}

impl FitCache {
    fn get_or_fit(
        &mut self,
        group: String,
        fit: impl FnOnce(String) -> Result<GroupFit, super::fit::GroupFitError>,
    ) -> Result<&GroupFit, StatsError> {
        if !self.fits.contains_key(&group) {
            let g = fit(group.clone()).map_err(StatsError::Fit)?;
            self.fits.insert(group.clone(), g);
        }
        Ok(&self.fits[&group])
    }
}

/// p(speed | mode, vehicle, partner): bins around each crash configuration's subject delta-Vs.
#[allow(clippy::too_many_arguments)]
pub(crate) fn speed_factor(
    s: &StatsSettings,
    grid: &GridLevels,
    occ: &[Occ],
    dvs: &[SubjectDv],
    dv_source: &str,
    bands: &DvBands,
    dose: &DoseBands,
    unknown_scale: f64,
    fitting: Fitting,
) -> Result<Fitted, StatsError> {
    let vars = &s.conditioning.speed;
    let key_vars = vec![Var::Mode, Var::Vehicle, Var::Partner];
    let usable = |o: &Occ| super::fit::delta_v_value(o, bands).is_some();
    let mut cache = FitCache::default();
    let mut rows = Vec::new();
    let mut fractions = Vec::new();
    for (mode, vehicle, partner) in grid.crash_configs() {
        let config: Vec<&SubjectDv> = dvs
            .iter()
            .filter(|d| d.key.mode == mode && d.key.vehicle == vehicle && d.key.partner == partner)
            .collect();
        let values: Vec<&str> = vars
            .iter()
            .map(|v| match v {
                Var::Mode => mode.as_str(),
                Var::Vehicle => vehicle.as_str(),
                _ => partner.as_str(),
            })
            .collect();
        let r = resolve(occ, vars, &values, usable, s.min_fit_rows);
        let group = given_string(&vars[..r.kept], &values[..r.kept]);
        let g = cache.get_or_fit(group.clone(), |grp| {
            fit_delta_v(
                grp,
                &r.rows,
                bands,
                &s.delta_v_families,
                s.delta_v_missing,
                fitting,
            )
        })?;
        let dist = &g.best().fit.dist;
        let mix = SeverityMix {
            dist,
            unknown: g.unknown_share,
            scale: unknown_scale,
        };
        let bins = bins_around(&config.iter().map(|d| d.delta_v_kph).collect::<Vec<_>>()).map_err(
            |source| StatsError::Bins {
                mode: mode.to_string(),
                vehicle: vehicle.to_string(),
                partner: partner.to_string(),
                source,
            },
        )?;
        let probs = mix.bins(&bins, s.quadrature_check)?;
        let given = given_string(
            &key_vars,
            &[mode.as_str(), vehicle.as_str(), partner.as_str()],
        );
        for ((d, (lo, hi)), (p, check)) in config.iter().zip(&bins).zip(probs) {
            fractions.push((
                d.key,
                mix.band_fractions((*lo, *hi), dose, s.quadrature_check)?,
            ));
            rows.push(CptRow {
                factor: Factor::Speed,
                given: given.clone(),
                level: d.key.speed_index.to_string(),
                probability: p,
                rows: g.sample.obs.len(),
                weight: g.sample.total_weight,
                cell_rows: r.cell_rows,
                unknown_share: g.unknown_share,
                excluded_share: 0.0,
                margin: group.clone(),
                fallback: r.fallback(vars.len()),
                model: dist.family().as_str().into(),
                bin_lo: Some(*lo),
                bin_hi: Some(*hi),
                value: Some(d.delta_v_kph),
                delta_v_source: Some(dv_source.to_string()),
                quadrature_check: Some(check),
            });
        }
    }
    Ok(Fitted {
        table: FactorTable::new(Factor::Speed, key_vars, rows),
        fits: cache.fits.into_values().collect(),
        band_fractions: fractions,
    })
}

/// p(size | …): the stature PDF integrated over bins split at the midpoints of the statures of
/// the grid's dummies.
pub(crate) fn size_factor(
    s: &StatsSettings,
    cases: &[Case],
    occ: &[Occ],
    dummies: &DummyTable,
    grid_sizes: &[Size],
    fitting: Fitting,
) -> Result<Fitted, StatsError> {
    let vars = &s.conditioning.size;
    let in_grid = DummyTable {
        dummy: dummies
            .dummy
            .iter()
            .filter(|d| grid_sizes.contains(&d.size))
            .cloned()
            .collect(),
    };
    let size_bins = in_grid.stature_bins();
    let bins: Vec<(f64, f64)> = size_bins.iter().map(|b| (b.1, b.2)).collect();
    let range = s.stature_range_cm;
    let usable = |o: &Occ| o.height_cm.is_some_and(|h| h >= range[0] && h <= range[1]);
    let mut cache = FitCache::default();
    let mut rows = Vec::new();
    for values in grid_cells(Factor::Size, vars, cases).into_keys() {
        let r = resolve(occ, vars, &values, usable, s.min_fit_rows);
        let group = given_string(&vars[..r.kept], &values[..r.kept]);
        let g = cache.get_or_fit(group.clone(), |grp| {
            fit_stature(grp, &r.rows, &s.stature_families, range, fitting)
        })?;
        let dist = &g.best().fit.dist;
        let probs = bin_probabilities(dist, &bins, s.quadrature_check)?;
        let given = given_string(vars, &values);
        for ((size, lo, hi), (p, check)) in size_bins.iter().zip(probs) {
            rows.push(CptRow {
                factor: Factor::Size,
                given: given.clone(),
                level: size.as_str().into(),
                probability: p,
                rows: g.sample.obs.len(),
                weight: g.sample.total_weight,
                cell_rows: r.cell_rows,
                unknown_share: g.unknown_share,
                excluded_share: 0.0,
                margin: group.clone(),
                fallback: r.fallback(vars.len()),
                model: dist.family().as_str().into(),
                bin_lo: Some(*lo),
                bin_hi: Some(*hi),
                value: in_grid
                    .dummy
                    .iter()
                    .find(|d| d.size == *size)
                    .map(|d| d.stature_cm),
                delta_v_source: None,
                quadrature_check: Some(check),
            });
        }
    }
    Ok(Fitted {
        table: FactorTable::new(Factor::Size, vars.clone(), rows),
        fits: cache.fits.into_values().collect(),
        band_fractions: Vec::new(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stats::family::{Dist, Family};

    /// The scaled component of a Weibull(k, λ) is Weibull(k, scale × λ): the mixture's bins and
    /// band fractions are the closed-form mixture of the two CDFs.
    #[test]
    fn crashes_without_a_delta_v_on_a_scale_mix_two_closed_form_weibulls() {
        let (k, lam, u, scale) = (1.8, 24.0, 0.4, 0.8);
        let d = Dist::new(Family::Weibull, &[k, lam]).expect("valid Weibull");
        let cdf = |x: f64, l: f64| {
            if x.is_infinite() {
                1.0
            } else {
                1.0 - (-(x / l).powf(k)).exp()
            }
        };
        let mix_cdf = |x: f64| (1.0 - u) * cdf(x, lam) + u * cdf(x, scale * lam);
        let mix = SeverityMix {
            dist: &d,
            unknown: u,
            scale,
        };
        let bins = [
            (0.0, 12.0),
            (12.0, 28.0),
            (28.0, 44.0),
            (44.0, f64::INFINITY),
        ];
        let p = mix.bins(&bins, 1e-9).unwrap();
        let total: f64 = p.iter().map(|x| x.0).sum();
        assert!((total - 1.0).abs() < 1e-12, "{total}");
        for ((lo, hi), (pi, _)) in bins.iter().zip(&p) {
            let want = mix_cdf(*hi) - mix_cdf(*lo);
            assert!((pi - want).abs() < 1e-10, "bin {lo}-{hi}: {pi} vs {want}");
        }
        let bands = crate::stats::dose::ValidationSettings::default().bands();
        for (lo, hi) in bins {
            let f = mix.band_fractions((lo, hi), &bands, 1e-9).unwrap();
            let whole = mix_cdf(hi) - mix_cdf(lo);
            for (i, fi) in f.iter().enumerate() {
                let (a, b) = bands.interval(i);
                let (a, b) = (a.max(lo), b.min(hi));
                let want = if b > a {
                    (mix_cdf(b) - mix_cdf(a)) / whole
                } else {
                    0.0
                };
                assert!((fi - want).abs() < 1e-10, "bin {lo}-{hi} band {i}");
            }
        }
        // scale 1, or no rows without a delta-V: the fitted PDF itself, bit for bit
        for (unknown, scale) in [(u, 1.0), (0.0, scale)] {
            let plain = SeverityMix {
                dist: &d,
                unknown,
                scale,
            };
            assert_eq!(
                plain.bins(&bins, 1e-9).unwrap(),
                bin_probabilities(&d, &bins, 1e-9).unwrap()
            );
        }
    }

    /// A planted case bin of a Weibull(k = 2, λ = 20 km/h) severity PDF cut by the default
    /// dose-response bands: each fraction is the closed-form CDF difference over the overlap,
    /// over the bin's own probability.
    #[test]
    fn band_fractions_are_closed_form_cdf_shares_of_the_bin() {
        let d = Dist::new(Family::Weibull, &[2.0, 20.0]).expect("valid Weibull");
        let cdf = |x: f64| 1.0 - (-(x / 20.0f64).powi(2)).exp();
        let bands = crate::stats::dose::ValidationSettings::default().bands();
        for (lo, hi) in [
            (12.0, 36.0),
            (20.0, 48.0),
            (50.0, f64::INFINITY),
            (0.0, 10.0),
        ] {
            let f = band_fractions(&d, (lo, hi), &bands, 1e-9).unwrap();
            let total = if hi.is_finite() { cdf(hi) } else { 1.0 } - cdf(lo);
            for (i, fi) in f.iter().enumerate() {
                let (a, b) = bands.interval(i);
                let (a, b) = (a.max(lo), b.min(hi));
                let want = if b > a {
                    ((if b.is_finite() { cdf(b) } else { 1.0 }) - cdf(a)) / total
                } else {
                    0.0
                };
                assert!(
                    (fi - want).abs() < 1e-10,
                    "bin {lo}-{hi} band {i}: {fi} vs {want}"
                );
            }
            assert!((f.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        }
        // A bin the PDF gives no mass goes whole to the band it starts in.
        let narrow = Dist::new(Family::Weibull, &[2.0, 1.0]).unwrap();
        let f = band_fractions(&narrow, (140.0, f64::INFINITY), &bands, 1e-9).unwrap();
        assert_eq!(f, vec![0.0, 0.0, 0.0, 1.0]);
    }
}
