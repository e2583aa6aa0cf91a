//! PDF fits of one group of rows: every candidate family by weighted MLE, AIC choice, fit
//! statistics; and the delta-V sample of a group (exact GV.DVTOTAL rows, GV.DVEST-only rows
//! interval-censored by the band table).

use serde::Deserialize;
use std::collections::HashMap;
use std::path::Path;

use super::family::{Dist, Family};
use super::gof::{binned_chi_square, ChiSquare};
use super::input::Occ;
use super::mle::{self, Fit, MleError, Obs, Sample, Value};
use super::quadrature::{checked_bin, QuadratureError, Tolerance};
use super::DataTableError;

const EMBEDDED_BANDS: &str = include_str!("../../pipelines/tables/dvest_bands.toml");

/// One GV.DVEST band.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct Band {
    pub(crate) code: u8,
    pub(crate) lo_kph: f64,
    pub(crate) hi_kph: f64,
}

/// The GV.DVEST band table.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct DvBands {
    pub(crate) band: Vec<Band>,
}

impl DvBands {
    pub(crate) fn embedded() -> DvBands {
        // Part of the source tree; checked by a unit test.
        Self::parse(EMBEDDED_BANDS, "pipelines/tables/dvest_bands.toml")
            .expect("embedded dvest_bands.toml is valid")
    }

    pub(crate) fn load(path: &Path) -> Result<DvBands, DataTableError> {
        let text = DataTableError::read(path)?;
        Self::parse(&text, &path.display().to_string())
    }

    pub(crate) fn parse(text: &str, path: &str) -> Result<DvBands, DataTableError> {
        let invalid = |message: String| DataTableError::Invalid {
            path: path.to_string(),
            message,
        };
        let mut t: DvBands = toml::from_str(text).map_err(|source| DataTableError::Toml {
            path: path.to_string(),
            source,
        })?;
        t.band.sort_by_key(|b| b.code);
        let contiguous = t.band.windows(2).all(|w| w[0].hi_kph == w[1].lo_kph);
        if t.band.is_empty()
            || !contiguous
            || t.band
                .iter()
                .any(|b| !(b.lo_kph >= 0.0 && b.hi_kph > b.lo_kph))
        {
            return Err(invalid(
                "bands must be non-empty, contiguous in code order, with 0 ≤ lo_kph < hi_kph"
                    .into(),
            ));
        }
        Ok(t)
    }

    pub(crate) fn interval(&self, code: u8) -> Option<(f64, f64)> {
        self.band
            .iter()
            .find(|b| b.code == code)
            .map(|b| (b.lo_kph, b.hi_kph))
    }

    /// Band edges (goodness-of-fit bins of the delta-V fits).
    pub(crate) fn edges(&self) -> Vec<f64> {
        let mut e: Vec<f64> = self.band.iter().map(|b| b.lo_kph).collect();
        if let Some(last) = self.band.last() {
            e.push(last.hi_kph);
        }
        e
    }
}

/// The delta-V observation of a row: exact DVTOTAL (a recorded 0 km/h enters as the interval
/// [0, 0.5), the rounding interval of an integer-coded value, since the log-normal density is
/// zero there), else the DVEST band, else `None` (unknown).
pub(crate) fn delta_v_value(o: &Occ, bands: &DvBands) -> Option<Value> {
    match (o.delta_v_kph, o.dv_band) {
        (Some(x), _) if x >= 0.5 => Some(Value::Exact(x)),
        (Some(_), _) => Some(Value::Interval(0.0, 0.5)),
        (None, Some(b)) => bands.interval(b).map(|(a, b)| Value::Interval(a, b)),
        (None, None) => None,
    }
}

/// How the rows without a delta-V stand in the fit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum DeltaVMissing {
    /// Missing at random: the rows with a delta-V stand for every row of the group.
    Mar,
    /// Missing at random given the crush's CDC extent zone (VE.EXTENT1): the rows with a
    /// delta-V of each extent zone (no zone is a class of its own) are weighted up to every row
    /// of that zone, so zones whose delta-V is mostly missing count as much as they occur.
    #[default]
    MarGivenExtent,
}

/// The delta-V sample of a group's rows; with [`DeltaVMissing::MarGivenExtent`] each row's
/// weight is RATWGT × (weight of its extent zone) / (weight of that zone's rows with a value).
/// A zone without any value gives its weight to all zones alike (the whole sample is scaled up
/// to the group's weight).
pub(crate) fn delta_v_sample(rows: &[&Occ], bands: &DvBands, missing: DeltaVMissing) -> Sample {
    let obs: Vec<(Obs, Option<u8>)> = rows
        .iter()
        .filter_map(|o| {
            delta_v_value(o, bands).map(|value| {
                (
                    Obs {
                        value,
                        weight: o.weight,
                    },
                    o.crush_extent,
                )
            })
        })
        .collect();
    if missing == DeltaVMissing::Mar {
        return Sample::new(obs.into_iter().map(|(o, _)| o).collect());
    }
    let mut all: std::collections::BTreeMap<Option<u8>, f64> = Default::default();
    let mut known: std::collections::BTreeMap<Option<u8>, f64> = Default::default();
    for o in rows {
        *all.entry(o.crush_extent).or_default() += o.weight;
    }
    for (ob, e) in &obs {
        *known.entry(*e).or_default() += ob.weight;
    }
    let factor = |e: &Option<u8>| -> f64 {
        match known.get(e) {
            Some(k) if *k > 0.0 => all.get(e).copied().unwrap_or(0.0) / k,
            _ => 1.0,
        }
    };
    let mut out: Vec<Obs> = obs
        .iter()
        .map(|(ob, e)| Obs {
            value: ob.value,
            weight: ob.weight * factor(e),
        })
        .collect();
    // zones without a value: their weight spread over everything
    let total: f64 = all.values().sum();
    let got: f64 = out.iter().map(|o| o.weight).sum();
    if got > 0.0 {
        let scale = total / got;
        out.iter_mut().for_each(|o| o.weight *= scale);
    }
    Sample::new(out)
}

/// One family's fit with its statistics.
#[derive(Debug, Clone)]
pub(crate) struct FamilyFit {
    pub(crate) fit: Fit,
    pub(crate) ks: Option<f64>,
    pub(crate) chi2: ChiSquare,
}

/// Every candidate fitted to one group, and the AIC choice.
#[derive(Debug, Clone)]
pub struct GroupFit {
    /// The group the fit used ("var=value,…").
    pub(crate) group: String,
    pub(crate) variable: &'static str,
    pub(crate) sample: Sample,
    pub(crate) fits: Vec<FamilyFit>,
    /// Index into `fits` of the lowest AIC.
    pub(crate) chosen: usize,
    /// Rows of the group (usable or not).
    pub(crate) rows: usize,
    /// Weighted share of the group's rows without a usable value.
    pub(crate) unknown_share: f64,
    /// Rows whose value lies outside the plausible range (left out of the fit).
    pub(crate) excluded_rows: usize,
}

impl GroupFit {
    pub(crate) fn best(&self) -> &FamilyFit {
        &self.fits[self.chosen]
    }
}

/// Why a group's distribution could not be fitted.
#[derive(Debug, thiserror::Error)]
pub enum GroupFitError {
    #[error(transparent)]
    NoBin(#[from] super::gof::NoBin),
    #[error("group `{0}`: no family could be fitted")]
    NoFamily(String),
    #[error("delta-V group `{group}`: {source}")]
    Mle {
        group: String,
        #[source]
        source: MleError,
    },
    #[error("stature group `{0}`: fewer than 2 rows with a known stature")]
    TooFewStatures(String),
    #[error("stature group `{group}`: `{model}` is not a stature model")]
    NotStature { group: String, model: &'static str },
}

/// Where a replicate's fits start: the full sample's optimum of the same variable, group and
/// family, which a resample's lies near. A replicate also skips the goodness-of-fit
/// statistics, which only the full sample's tables report.
#[derive(Debug, Clone, Default)]
pub(crate) struct WarmStarts {
    by: HashMap<(&'static str, String, Family), Dist>,
}

impl WarmStarts {
    /// The chosen and candidate fits of `groups`.
    pub(crate) fn of<'a>(groups: impl IntoIterator<Item = &'a GroupFit>) -> WarmStarts {
        let mut by = HashMap::new();
        for g in groups {
            for f in &g.fits {
                by.insert(
                    (g.variable, g.group.clone(), f.fit.dist.family()),
                    f.fit.dist.clone(),
                );
            }
        }
        WarmStarts { by }
    }

    pub(crate) fn get(&self, variable: &'static str, group: &str, family: Family) -> Option<&Dist> {
        self.by.get(&(variable, group.to_string(), family))
    }
}

/// How a group is fitted: from scratch with its statistics (the stage), or warm-started
/// without them (a replicate).
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Fitting<'a> {
    pub(crate) warm: Option<&'a WarmStarts>,
}

impl Fitting<'_> {
    pub(crate) fn start(
        &self,
        variable: &'static str,
        group: &str,
        family: Family,
    ) -> Option<&Dist> {
        self.warm.and_then(|w| w.get(variable, group, family))
    }
    fn gof(&self) -> bool {
        self.warm.is_none()
    }
}

/// Attach statistics to fits (unless `fitting` is a replicate's) and choose the lowest AIC.
#[allow(clippy::too_many_arguments)]
pub(crate) fn choose(
    group: String,
    variable: &'static str,
    sample: Sample,
    fits: Vec<Fit>,
    gof_edges: Vec<f64>,
    rows: usize,
    unknown_share: f64,
    fitting: Fitting,
) -> Result<GroupFit, GroupFitError> {
    let mut out = Vec::with_capacity(fits.len());
    for fit in fits {
        let (ks, chi2) = if fitting.gof() {
            (
                super::gof::weighted_ks(&sample, &fit.dist),
                binned_chi_square(&sample, &fit.dist, &gof_edges, fit.dist.family().n_params())?,
            )
        } else {
            (None, ChiSquare::default())
        };
        out.push(FamilyFit { fit, ks, chi2 });
    }
    let chosen = out
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.fit.aic.total_cmp(&b.1.fit.aic))
        .map(|(i, _)| i)
        .ok_or_else(|| GroupFitError::NoFamily(group.clone()))?;
    Ok(GroupFit {
        group,
        variable,
        sample,
        fits: out,
        chosen,
        rows,
        unknown_share,
        excluded_rows: 0,
    })
}

/// Fit the delta-V families to a group's rows.
pub(crate) fn fit_delta_v(
    group: String,
    rows: &[&Occ],
    bands: &DvBands,
    families: &[Family],
    missing: DeltaVMissing,
    fitting: Fitting,
) -> Result<GroupFit, GroupFitError> {
    let sample = delta_v_sample(rows, bands, missing);
    let total: f64 = rows.iter().map(|o| o.weight).sum();
    let with_value: f64 = rows
        .iter()
        .filter(|o| delta_v_value(o, bands).is_some())
        .map(|o| o.weight)
        .sum();
    let unknown_share = if total > 0.0 {
        1.0 - with_value / total
    } else {
        0.0
    };
    let fits = families
        .iter()
        .map(|&f| mle::fit_from(f, &sample, fitting.start("delta_v_kph", &group, f)))
        .collect::<Result<Vec<_>, MleError>>()
        .map_err(|source| GroupFitError::Mle {
            group: group.clone(),
            source,
        })?;
    choose(
        group,
        "delta_v_kph",
        sample,
        fits,
        bands.edges(),
        rows.len(),
        unknown_share.max(0.0),
        fitting,
    )
}

/// Probabilities of bins under `d` by adaptive quadrature of its density, each checked against
/// the CDF difference (|difference| ≤ `limit`), then divided by their sum so that they sum to 1
/// to rounding (the correction is of the order of the quadrature error). Returns (p, check).
pub(crate) fn bin_probabilities(
    d: &Dist,
    bins: &[(f64, f64)],
    limit: f64,
) -> Result<Vec<(f64, f64)>, QuadratureError> {
    let tol = Tolerance::default();
    let breaks = d.breakpoints();
    let raw = bins
        .iter()
        .map(|&(a, b)| {
            let inner: Vec<f64> = breaks.iter().copied().filter(|&x| x > a && x < b).collect();
            checked_bin(|x| d.pdf(x), d.prob(a, b), a, b, &inner, &tol, limit)
        })
        .collect::<Result<Vec<_>, _>>()?;
    let total: f64 = raw.iter().map(|r| r.0).sum();
    Ok(raw.into_iter().map(|(p, c)| (p / total, c)).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_narrow_mixture_component_in_an_open_bin_is_not_missed() {
        // A tall narrow component deep in the open top bin: without splitting at the
        // distribution's breakpoints the mapped semi-infinite rule converged to a wrong value.
        let d = Dist::new(
            super::super::family::Family::NormalMixture,
            &[0.9, 172.0, 10.0, 196.0, 0.4],
        )
        .expect("valid mixture");
        let bins = [
            (f64::NEG_INFINITY, 163.0),
            (163.0, 181.5),
            (181.5, f64::INFINITY),
        ];
        let p = bin_probabilities(&d, &bins, 1e-9)
            .expect("every bin within 1e-9 of its CDF difference");
        for (&(a, b), &(q, check)) in bins.iter().zip(&p) {
            assert!(check <= 1e-9, "bin [{a}, {b}] check {check}");
            assert!((q - d.prob(a, b)).abs() < 1e-9);
        }
    }

    #[test]
    fn embedded_bands_follow_the_codebook() {
        let b = DvBands::embedded();
        assert_eq!(b.interval(1), Some((0.0, 10.0)));
        assert_eq!(b.interval(5), Some((55.0, f64::INFINITY)));
        assert_eq!(b.edges(), vec![0.0, 10.0, 25.0, 40.0, 55.0, f64::INFINITY]);
        assert!(DvBands::parse("[[band]]\ncode=1\nlo_kph=5.0\nhi_kph=1.0\n", "x").is_err());
    }
}
