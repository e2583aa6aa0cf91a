//! The approximating functions (paper section 4): per occupant configuration, one linear
//! regression of each response on the five pulse features
//! (delta-V, peak g and its time, peak displacement and its time), by least squares (SVD, so a
//! rank-deficient design still gets the minimum-norm fit). HIC is fitted as ln HIC, as the
//! paper did; chest g and deflection linearly. Each fit reports R², RMSE and the leave-one-out
//! RMSE (PRESS residuals e_i / (1 − h_ii), exact for least squares).
//!
//! Fitted coefficients are data (`approx_fits.parquet`); [`ApproxFunctions::from_table`] reads
//! them back and [`ApproxFunctions::predict`] applies them to any pulse's features, so a
//! scenario can re-simulate a vehicle and re-predict with the same fitted functions.

use nalgebra::{DMatrix, DVector};
use polars::prelude::*;
use std::collections::BTreeMap;
use std::path::Path;

use super::surrogate::OccupantConfig;
use super::OccupantError;
use crate::domain::{Airbag, Belt, Label, Seat, Size, VehicleClass};
use crate::table::Columns;

/// The five pulse features, in coefficient order (columns of `pulse_features`).
pub(crate) const FEATURES: [&str; 5] = [
    "delta_v_kph",
    "peak_g",
    "t_peak_ms",
    "peak_disp_m",
    "t_peak_disp_ms",
];

/// What a regression predicts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub(crate) enum Target {
    LnHic15,
    LnHic36,
    ChestG,
    ChestDmm,
    /// ln of the peak femur load of one leg (kN), floored at [`FEMUR_FLOOR_KN`].
    LnFemurKn,
}

/// A femur load below this carries no risk; the floor keeps ln finite where the knees never
/// reach the bolster.
pub(crate) const FEMUR_FLOOR_KN: f64 = 0.05;

impl Target {
    pub(crate) const ALL: [Target; 5] = [
        Target::LnHic15,
        Target::LnHic36,
        Target::ChestG,
        Target::ChestDmm,
        Target::LnFemurKn,
    ];
    pub fn as_str(self) -> &'static str {
        match self {
            Target::LnHic15 => "ln_hic15",
            Target::LnHic36 => "ln_hic36",
            Target::ChestG => "chest_g",
            Target::ChestDmm => "chest_d_mm",
            Target::LnFemurKn => "ln_femur_kn",
        }
    }
    fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|t| t.as_str() == s)
    }
}

/// One training observation: a configuration, its pulse features and the responses.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Observation {
    pub(crate) cfg: OccupantConfig,
    pub(crate) x: [f64; 5],
    pub(crate) hic15: f64,
    pub(crate) hic36: f64,
    pub(crate) chest_g: f64,
    pub(crate) chest_d_mm: f64,
    /// Peak femur load of one leg, kN; `None` where the training source has none (then no
    /// femur function is fitted for the configuration).
    pub(crate) femur_kn: Option<f64>,
}

impl Observation {
    /// The value a fit of `t` is fitted to (on its scale: ln for HIC and femur load).
    pub(crate) fn y(&self, t: Target) -> Option<f64> {
        Some(match t {
            // HIC below 1 carries no risk; the floor keeps ln finite for trivial pulses
            Target::LnHic15 => self.hic15.max(1.0).ln(),
            Target::LnHic36 => self.hic36.max(1.0).ln(),
            Target::ChestG => self.chest_g,
            Target::ChestDmm => self.chest_d_mm,
            Target::LnFemurKn => self.femur_kn?.max(FEMUR_FLOOR_KN).ln(),
        })
    }
}

/// One fitted regression and its quality.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Fit {
    pub(crate) cfg: OccupantConfig,
    pub(crate) target: Target,
    /// Intercept, then one coefficient per feature of [`FEATURES`].
    pub(crate) coef: [f64; 6],
    pub(crate) n: usize,
    pub(crate) rank: usize,
    pub(crate) r2: f64,
    pub(crate) rmse: f64,
    pub(crate) loo_rmse: f64,
}

/// Fewest observations a fit accepts: six coefficients plus one for leave-one-out.
pub(crate) const MIN_OBSERVATIONS: usize = 7;

/// Why a least-squares fit has no solution.
#[derive(Debug, thiserror::Error)]
pub enum FitError {
    #[error("needs at least {MIN_OBSERVATIONS} observations, has {0}")]
    TooFew(usize),
    /// The SVD's own failure (nalgebra reports it as text).
    #[error("{0}")]
    Svd(&'static str),
}

/// Least-squares fit of y on [1, x].
pub(crate) fn fit_one(
    xs: &[[f64; 5]],
    ys: &[f64],
) -> Result<([f64; 6], usize, f64, f64, f64), FitError> {
    let n = xs.len();
    if n < MIN_OBSERVATIONS || ys.len() != n {
        return Err(FitError::TooFew(n));
    }
    // Features differ by orders of magnitude (m vs ms): scale columns for a well-posed SVD.
    let mut scale = [1.0f64; 6];
    for j in 0..5 {
        let m = xs.iter().map(|x| x[j].abs()).fold(0.0, f64::max);
        scale[j + 1] = if m > 0.0 { m } else { 1.0 };
    }
    let a = DMatrix::from_fn(
        n,
        6,
        |i, j| {
            if j == 0 {
                1.0
            } else {
                xs[i][j - 1] / scale[j]
            }
        },
    );
    let y = DVector::from_column_slice(ys);
    let svd = a.clone().svd(true, true);
    let smax = svd.singular_values.max();
    let tol = smax * 1e-10 * n as f64;
    let b = svd.solve(&y, tol).map_err(FitError::Svd)?;
    let rank = svd.rank(tol);
    let u = svd.u.as_ref().ok_or(FitError::Svd("SVD without U"))?;
    let resid = &y - &a * &b;
    let mean = y.mean();
    let ss_tot: f64 = y.iter().map(|v| (v - mean).powi(2)).sum();
    let ss_res: f64 = resid.iter().map(|r| r * r).sum();
    let mut press = 0.0;
    for i in 0..n {
        let h: f64 = (0..svd.singular_values.len())
            .filter(|&k| svd.singular_values[k] > tol)
            .map(|k| u[(i, k)].powi(2))
            .sum();
        let denom = (1.0 - h).max(1e-12);
        press += (resid[i] / denom).powi(2);
    }
    let mut coef = [0.0; 6];
    for j in 0..6 {
        coef[j] = b[j] / scale[j];
    }
    // A response without variance (a contact plateau that every pulse reaches) has no R².
    let yy: f64 = y.iter().map(|v| v * v).sum();
    let r2 = if ss_tot > 1e-12 * yy {
        1.0 - ss_res / ss_tot
    } else {
        f64::NAN
    };
    Ok((
        coef,
        rank,
        r2,
        (ss_res / n as f64).sqrt(),
        (press / n as f64).sqrt(),
    ))
}

/// Fit every configuration present in `obs`, four targets each.
pub(crate) fn fit_all(obs: &[Observation]) -> Result<Vec<Fit>, OccupantError> {
    let mut by_cfg: BTreeMap<OccupantConfig, Vec<&Observation>> = BTreeMap::new();
    for o in obs {
        by_cfg.entry(o.cfg).or_default().push(o);
    }
    let mut fits = Vec::new();
    for (cfg, rows) in by_cfg {
        let xs: Vec<[f64; 5]> = rows.iter().map(|o| o.x).collect();
        for target in Target::ALL {
            let ys: Option<Vec<f64>> = rows.iter().map(|o| o.y(target)).collect();
            // a training source without femur loads fits no femur function
            let Some(ys) = ys else {
                continue;
            };
            let (coef, rank, r2, rmse, loo_rmse) =
                fit_one(&xs, &ys).map_err(|source| OccupantError::Fit {
                    config: cfg.label(),
                    target: target.as_str().into(),
                    source,
                })?;
            fits.push(Fit {
                cfg,
                target,
                coef,
                n: rows.len(),
                rank,
                r2,
                rmse,
                loo_rmse,
            });
        }
    }
    Ok(fits)
}

/// `approx_fits`: one row per configuration and target.
pub(crate) fn fits_table(fits: &[Fit]) -> Result<DataFrame, OccupantError> {
    let s = |f: fn(&Fit) -> &'static str| fits.iter().map(f).collect::<Vec<_>>();
    let v = |f: &dyn Fn(&Fit) -> f64| fits.iter().map(f).collect::<Vec<f64>>();
    let mut df = df!(
        "vehicle" => s(|f| f.cfg.vehicle.as_str()),
        "size" => s(|f| f.cfg.size.as_str()),
        "seat" => s(|f| f.cfg.seat.as_str()),
        "belt" => s(|f| f.cfg.belt.as_str()),
        "airbag" => s(|f| f.cfg.airbag.as_str()),
        "target" => s(|f| f.target.as_str()),
        "n" => fits.iter().map(|f| f.n as u32).collect::<Vec<_>>(),
        "rank" => fits.iter().map(|f| f.rank as u32).collect::<Vec<_>>(),
        "intercept" => v(&|f| f.coef[0]),
    )?;
    for (j, name) in FEATURES.iter().enumerate() {
        df.with_column(Column::new(
            format!("b_{name}").into(),
            v(&|f| f.coef[j + 1]),
        ))?;
    }
    df.with_column(Column::new("r2".into(), v(&|f| f.r2)))?;
    df.with_column(Column::new("rmse".into(), v(&|f| f.rmse)))?;
    df.with_column(Column::new("loo_rmse".into(), v(&|f| f.loo_rmse)))?;
    Ok(df)
}

/// A Markdown summary of an `approx_fits` table: per target, the spread of R², RMSE and
/// leave-one-out RMSE over the configurations, and the worst configuration by R².
/// Header of the regression-quality summary ([`quality_table`]).
pub(crate) const QUALITY_HEADER: [&str; 9] = [
    "target",
    "fits",
    "n per fit",
    "R² min",
    "R² median",
    "RMSE median",
    "LOO RMSE median",
    "LOO RMSE max",
    "worst R² configuration",
];

/// The regression-quality summary of a fit table, one row per target ([`QUALITY_HEADER`]).
pub(crate) fn quality_table(fits: &DataFrame) -> Result<Vec<Vec<String>>, OccupantError> {
    let path = Path::new("approx_fits.parquet");
    let c = Columns::new(fits, path);
    let target = c.str("target")?;
    let r2 = c.f64_required("r2")?;
    let rmse = c.f64_required("rmse")?;
    let loo = c.f64_required("loo_rmse")?;
    let n = c.i64("n")?;
    let label: Vec<String> = {
        let cols: Vec<Vec<Option<String>>> = ["vehicle", "size", "seat", "belt", "airbag"]
            .iter()
            .map(|k| c.str(k))
            .collect::<Result<_, _>>()?;
        (0..fits.height())
            .map(|r| {
                cols.iter()
                    .map(|col| col[r].clone().unwrap_or_default())
                    .collect::<Vec<_>>()
                    .join("/")
            })
            .collect()
    };
    let mut out = Vec::new();
    for t in Target::ALL {
        let rows: Vec<usize> = (0..fits.height())
            .filter(|&r| target[r].as_deref() == Some(t.as_str()))
            .collect();
        if rows.is_empty() {
            continue;
        }
        let median = |v: &mut Vec<f64>| {
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        let mut r2s: Vec<f64> = rows
            .iter()
            .map(|&r| r2[r])
            .filter(|v| v.is_finite())
            .collect();
        if r2s.is_empty() {
            r2s.push(f64::NAN);
        }
        let mut rm: Vec<f64> = rows.iter().map(|&r| rmse[r]).collect();
        let mut lo: Vec<f64> = rows.iter().map(|&r| loo[r]).collect();
        let worst = rows
            .iter()
            .copied()
            .filter(|&r| r2[r].is_finite())
            .min_by(|&a, &b| r2[a].total_cmp(&r2[b]))
            .unwrap_or(rows[0]);
        let nmin = rows.iter().filter_map(|&r| n[r]).min().unwrap_or(0);
        let nmax = rows.iter().filter_map(|&r| n[r]).max().unwrap_or(0);
        let lo_max = lo.iter().copied().fold(0.0, f64::max);
        let f3 = |x: f64| format!("{x:.3}");
        out.push(vec![
            t.as_str().to_string(),
            rows.len().to_string(),
            format!("{nmin}–{nmax}"),
            f3(r2s.iter().copied().fold(f64::INFINITY, f64::min)),
            f3(median(&mut r2s)),
            f3(median(&mut rm)),
            f3(median(&mut lo)),
            f3(lo_max),
            label[worst].clone(),
        ]);
    }
    Ok(out)
}

/// [`quality_table`] as a Markdown document.
pub fn quality_markdown(fits: &DataFrame) -> Result<String, OccupantError> {
    let mut out = format!(
        "# Approximating functions: regression quality\n\n| {} |\n|{}\n",
        QUALITY_HEADER.join(" | "),
        "---|".repeat(QUALITY_HEADER.len())
    );
    for row in quality_table(fits)? {
        out.push_str(&format!("| {} |\n", row.join(" | ")));
    }
    Ok(out)
}

/// Predicted responses of one configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prediction {
    pub(crate) hic15: f64,
    pub(crate) hic36: f64,
    pub(crate) chest_g: f64,
    pub(crate) chest_d_mm: f64,
    /// 0 where no femur function was fitted (a training source without femur loads).
    pub(crate) femur_kn: f64,
}

/// Fitted coefficients by configuration and target.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ApproxFunctions {
    coef: BTreeMap<(OccupantConfig, Target), [f64; 6]>,
}

impl ApproxFunctions {
    pub(crate) fn from_fits(fits: &[Fit]) -> Self {
        ApproxFunctions {
            coef: fits.iter().map(|f| ((f.cfg, f.target), f.coef)).collect(),
        }
    }

    /// Read an `approx_fits` table (`path` labels errors).
    pub fn from_table(df: &DataFrame, path: &Path) -> Result<Self, OccupantError> {
        let c = Columns::new(df, path);
        let vehicle: Vec<VehicleClass> = c.label("vehicle")?;
        let size: Vec<Size> = c.label("size")?;
        let seat: Vec<Seat> = c.label("seat")?;
        let belt: Vec<Belt> = c.label("belt")?;
        let airbag: Vec<Airbag> = c.label("airbag")?;
        let target = c.str("target")?;
        let mut cols = vec![c.f64_required("intercept")?];
        for name in FEATURES {
            cols.push(c.f64_required(&format!("b_{name}"))?);
        }
        let mut out = ApproxFunctions::default();
        for r in 0..df.height() {
            let t = target[r]
                .as_deref()
                .and_then(Target::parse)
                .ok_or_else(|| OccupantError::Table {
                    path: path.display().to_string(),
                    message: format!(
                        "row {}: column `target` must be one of ln_hic15, ln_hic36, chest_g, chest_d_mm, ln_femur_kn",
                        r + 1
                    ),
                })?;
            let cfg = OccupantConfig {
                vehicle: vehicle[r],
                size: size[r],
                seat: seat[r],
                belt: belt[r],
                airbag: airbag[r],
            };
            let mut coef = [0.0; 6];
            for j in 0..6 {
                coef[j] = cols[j][r];
            }
            out.coef.insert((cfg, t), coef);
        }
        Ok(out)
    }

    /// The fitted function of `cfg` and `t` at pulse features `x`, on the fitted scale (ln for
    /// HIC and femur load), before any floor.
    pub(crate) fn linear(
        &self,
        cfg: &OccupantConfig,
        t: Target,
        x: &[f64; 5],
    ) -> Result<f64, OccupantError> {
        let c = self
            .coef
            .get(&(*cfg, t))
            .ok_or_else(|| OccupantError::MissingFit {
                config: cfg.label(),
                target: t.as_str().into(),
            })?;
        Ok(c[0] + (0..5).map(|j| c[j + 1] * x[j]).sum::<f64>())
    }

    /// Apply the fitted functions of `cfg` to pulse features `x` (in [`FEATURES`] order).
    /// Chest g and deflection are floored at 0 (a linear fit can dip below at mild pulses).
    pub(crate) fn predict(
        &self,
        cfg: &OccupantConfig,
        x: &[f64; 5],
    ) -> Result<Prediction, OccupantError> {
        let eval = |t: Target| self.linear(cfg, t, x);
        let femur = if self.coef.contains_key(&(*cfg, Target::LnFemurKn)) {
            let f = eval(Target::LnFemurKn)?.exp();
            if f > FEMUR_FLOOR_KN {
                f
            } else {
                0.0
            }
        } else {
            0.0
        };
        Ok(Prediction {
            hic15: eval(Target::LnHic15)?.exp(),
            hic36: eval(Target::LnHic36)?.exp(),
            chest_g: eval(Target::ChestG)?.max(0.0),
            chest_d_mm: eval(Target::ChestDmm)?.max(0.0),
            femur_kn: femur,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn recovers_a_known_linear_law_and_its_loo_error() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let truth = [2.0, 0.03, 0.05, -0.01, 1.5, 0.002];
        let xs: Vec<[f64; 5]> = (0..40)
            .map(|_| {
                [
                    rng.random_range(20.0..100.0),
                    rng.random_range(10.0..50.0),
                    rng.random_range(20.0..90.0),
                    rng.random_range(0.2..0.9),
                    rng.random_range(40.0..110.0),
                ]
            })
            .collect();
        let y = |x: &[f64; 5]| truth[0] + (0..5).map(|j| truth[j + 1] * x[j]).sum::<f64>();
        let ys: Vec<f64> = xs.iter().map(y).collect();
        let (coef, rank, r2, rmse, loo) = fit_one(&xs, &ys).unwrap();
        assert_eq!(rank, 6);
        for j in 0..6 {
            assert!(
                (coef[j] - truth[j]).abs() < 1e-8 * truth[j].abs().max(1.0),
                "{coef:?}"
            );
        }
        assert!(r2 > 1.0 - 1e-12 && rmse < 1e-9 && loo < 1e-9);

        // With noise, the PRESS shortcut equals refitting without each point.
        let noisy: Vec<f64> = ys.iter().map(|v| v + rng.random_range(-0.5..0.5)).collect();
        let (_, _, _, _, loo) = fit_one(&xs, &noisy).unwrap();
        let mut press = 0.0;
        for i in 0..xs.len() {
            let (xr, yr): (Vec<_>, Vec<_>) = xs
                .iter()
                .zip(&noisy)
                .enumerate()
                .filter(|(k, _)| *k != i)
                .map(|(_, (x, y))| (*x, *y))
                .unzip();
            let (c, ..) = fit_one(&xr, &yr).unwrap();
            let pred = c[0] + (0..5).map(|j| c[j + 1] * xs[i][j]).sum::<f64>();
            press += (noisy[i] - pred).powi(2);
        }
        let brute = (press / xs.len() as f64).sqrt();
        assert!((loo - brute).abs() < 1e-8 * brute, "{loo} vs {brute}");
        assert!(fit_one(&xs[..6], &ys[..6]).is_err());
    }
}
