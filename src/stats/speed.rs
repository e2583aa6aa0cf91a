//! p(speed | vehicle, mode): the severity of every simulated crash on the field's delta-V scale
//! (from the vehicle stage's `pulse_features.parquet`, or the momentum/restitution stand-in),
//! bins around those severities (edges at the midpoints, the first from 0, the last to ∞), and
//! the fitted delta-V PDF of the crash's group integrated over each bin.
//!
//! The severity is the crash-phase velocity change by default (`[stats] severity`), the
//! quantity GV.DVTOTAL reconstructs, times an optional named correction of the field scale
//! (`[stats] delta_v_correction`, table `delta_v_corrections.toml`).

use polars::prelude::DataFrame;
use serde::Deserialize;
use std::collections::HashMap;
use std::path::Path;

use super::settings::Severity;
use super::{DataTableError, StatsError};
use crate::domain::{CrashKey, GridLevels, Mode, Partner, VehicleClass};
use crate::layout;
use crate::table::{Columns, TableError};

const EMBEDDED_STANDIN: &str = include_str!("../../pipelines/tables/delta_v_standin.toml");
const EMBEDDED_CORRECTIONS: &str = include_str!("../../pipelines/tables/delta_v_corrections.toml");

/// The severity of one simulated crash.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct SubjectDv {
    pub(crate) key: CrashKey,
    pub(crate) impact_speed_kph: f64,
    /// Severity on the field's delta-V scale (the bins are built around it), km/h.
    pub(crate) delta_v_kph: f64,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct Masses {
    pub(crate) car: f64,
    pub(crate) ltv: f64,
}

/// Impact speeds per mode, one per speed index.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Speeds {
    pub single: Vec<f64>,
    /// Per vehicle; closing speed is twice this.
    pub headon: Vec<f64>,
}

/// The momentum/restitution stand-in table.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct Standin {
    pub(crate) restitution_barrier: f64,
    pub(crate) restitution_headon: f64,
    pub(crate) mass_kg: Masses,
    /// The stand-in's own speed lists; absent, the vehicle stage's (`[vehicle]` speed lists),
    /// so stand-in and simulation describe the same cases.
    #[serde(default)]
    pub(crate) impact_speed_kph: Option<Speeds>,
}

impl Standin {
    pub(crate) fn embedded() -> Standin {
        // Part of the source tree; checked by a unit test.
        Self::parse(EMBEDDED_STANDIN, "pipelines/tables/delta_v_standin.toml")
            .expect("embedded delta_v_standin.toml is valid")
    }

    pub(crate) fn load(path: &Path) -> Result<Standin, DataTableError> {
        let text = DataTableError::read(path)?;
        Self::parse(&text, &path.display().to_string())
    }

    pub(crate) fn parse(text: &str, path: &str) -> Result<Standin, DataTableError> {
        let invalid = |message: String| DataTableError::Invalid {
            path: path.to_string(),
            message,
        };
        let t: Standin = toml::from_str(text).map_err(|source| DataTableError::Toml {
            path: path.to_string(),
            source,
        })?;
        let ok_e = |e: f64| (0.0..=1.0).contains(&e);
        if !(ok_e(t.restitution_barrier) && ok_e(t.restitution_headon)) {
            return Err(invalid("restitution coefficients must be in [0, 1]".into()));
        }
        if !(t.mass_kg.car > 0.0 && t.mass_kg.ltv > 0.0) {
            return Err(invalid("masses must be positive".into()));
        }
        if let Some(sp) = &t.impact_speed_kph {
            check_speeds(sp).map_err(|m| invalid(m.into()))?;
        }
        Ok(t)
    }

    fn mass(&self, v: VehicleClass) -> f64 {
        match v {
            VehicleClass::Car => self.mass_kg.car,
            VehicleClass::Ltv => self.mass_kg.ltv,
        }
    }

    /// Severity of every crash key of the grid: the momentum change to the common velocity,
    /// times (1 + e) when the severity includes rebound. `speeds` are the vehicle stage's lists,
    /// used unless the table has its own.
    pub(crate) fn delta_vs(
        &self,
        grid: &GridLevels,
        severity: Severity,
        speeds: &Speeds,
    ) -> Result<Vec<SubjectDv>, DataTableError> {
        let speeds = self.impact_speed_kph.as_ref().unwrap_or(speeds);
        check_speeds(speeds).map_err(|m| DataTableError::Standin(m.into()))?;
        for (m, v) in [
            (Mode::Single, &speeds.single),
            (Mode::HeadOn, &speeds.headon),
        ] {
            if grid.modes.contains(&m) && v.len() != grid.n_speeds {
                return Err(DataTableError::Standin(format!(
                    "delta-V stand-in: impact_speed_kph.{m} has {} speeds, the grid has {}",
                    v.len(),
                    grid.n_speeds
                )));
            }
        }
        let rebound = |e: f64| match severity {
            Severity::CrashPhase => 1.0,
            Severity::WithRebound => 1.0 + e,
        };
        Ok(grid
            .crash_keys()
            .into_iter()
            .map(|key| {
                let (v, dv) = match (key.mode, key.partner.class()) {
                    (Mode::HeadOn, Some(p)) => {
                        let v = speeds.headon[key.speed_index];
                        let (ms, mp) = (self.mass(key.vehicle), self.mass(p));
                        (
                            v,
                            2.0 * v * mp / (ms + mp) * rebound(self.restitution_headon),
                        )
                    }
                    _ => {
                        let v = speeds.single[key.speed_index];
                        (v, v * rebound(self.restitution_barrier))
                    }
                };
                SubjectDv {
                    key,
                    impact_speed_kph: v,
                    delta_v_kph: dv,
                }
            })
            .collect())
    }
}

fn check_speeds(sp: &Speeds) -> Result<(), &'static str> {
    for (v, message) in [
        (
            &sp.single,
            "impact_speed_kph.single must be positive speeds",
        ),
        (
            &sp.headon,
            "impact_speed_kph.headon must be positive speeds",
        ),
    ] {
        if v.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
            return Err(message);
        }
    }
    Ok(())
}

/// Which simulated velocity change a correction is meant for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum AppliesTo {
    Any,
    CrashPhase,
    WithRebound,
}

/// One named correction of the field delta-V scale.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct Correction {
    pub(crate) name: String,
    /// Field delta-V per simulated delta-V.
    pub(crate) factor: f64,
    pub(crate) applies_to: AppliesTo,
    pub(crate) source: String,
}

/// The table of delta-V corrections.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct Corrections {
    pub(crate) correction: Vec<Correction>,
}

impl Corrections {
    pub(crate) fn embedded() -> Corrections {
        // Part of the source tree; checked by a unit test.
        Self::parse(
            EMBEDDED_CORRECTIONS,
            "pipelines/tables/delta_v_corrections.toml",
        )
        .expect("embedded delta_v_corrections.toml is valid")
    }

    pub(crate) fn load(path: &Path) -> Result<Corrections, DataTableError> {
        let text = DataTableError::read(path)?;
        Self::parse(&text, &path.display().to_string())
    }

    pub(crate) fn parse(text: &str, path: &str) -> Result<Corrections, DataTableError> {
        let invalid = |message: String| DataTableError::Invalid {
            path: path.to_string(),
            message,
        };
        let t: Corrections = toml::from_str(text).map_err(|source| DataTableError::Toml {
            path: path.to_string(),
            source,
        })?;
        for (i, c) in t.correction.iter().enumerate() {
            if !(c.factor.is_finite() && c.factor > 0.0) {
                return Err(invalid(format!(
                    "correction `{}`: factor {} must be positive",
                    c.name, c.factor
                )));
            }
            if t.correction[..i].iter().any(|d| d.name == c.name) {
                return Err(invalid(format!("correction `{}` is listed twice", c.name)));
            }
        }
        Ok(t)
    }

    /// The factor of the named correction, checked against the severity it is applied to.
    pub(crate) fn factor(&self, name: &str, severity: Severity) -> Result<f64, StatsError> {
        let c = self
            .correction
            .iter()
            .find(|c| c.name == name)
            .ok_or_else(|| {
                StatsError::Settings(format!(
                    "stats.delta_v_correction = `{name}` is not in the correction table (known: {})",
                    self.correction
                        .iter()
                        .map(|c| c.name.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                ))
            })?;
        let fits = matches!(
            (c.applies_to, severity),
            (AppliesTo::Any, _)
                | (AppliesTo::CrashPhase, Severity::CrashPhase)
                | (AppliesTo::WithRebound, Severity::WithRebound)
        );
        if !fits {
            return Err(StatsError::Settings(format!(
                "stats.delta_v_correction = `{name}` corrects the {:?} velocity change, but stats.severity is `{}`",
                c.applies_to,
                severity.as_str()
            )));
        }
        Ok(c.factor)
    }
}

/// The `pulse_features` column holding a severity.
pub(crate) fn severity_column(severity: Severity) -> &'static str {
    match severity {
        Severity::CrashPhase => "crash_delta_v_kph",
        Severity::WithRebound => "delta_v_kph",
    }
}

/// Subject delta-Vs from the vehicle stage's `pulse_features.parquet`: one row per crash key
/// of the grid (extra rows for keys outside the grid are ignored).
pub(crate) fn from_pulse_features(
    df: &DataFrame,
    grid: &GridLevels,
    severity: Severity,
) -> Result<Vec<SubjectDv>, TableError> {
    let column = severity_column(severity);
    let path = Path::new(layout::PULSE_FEATURES);
    let cols = Columns::new(df, path);
    let mode: Vec<Mode> = cols.label("mode")?;
    let vehicle: Vec<VehicleClass> = cols.label("vehicle")?;
    let partner: Vec<Partner> = cols.label("partner")?;
    let speed = cols.i64("speed_index")?;
    let impact = cols.f64("impact_speed_kph")?;
    let dv = cols.f64(column)?;
    let bad = |column: &str, problem: String| TableError::Column {
        path: path.into(),
        column: column.into(),
        problem,
    };
    let mut by_key: HashMap<CrashKey, (usize, f64, f64)> = HashMap::new();
    for i in 0..df.height() {
        let r = i + 1;
        let s = speed[i].ok_or_else(|| bad("speed_index", format!("row {r}: is null")))?;
        let key = CrashKey {
            mode: mode[i],
            vehicle: vehicle[i],
            partner: partner[i],
            speed_index: usize::try_from(s)
                .map_err(|_| bad("speed_index", format!("row {r}: {s} is negative")))?,
        };
        let d = dv[i].filter(|d| d.is_finite() && *d > 0.0).ok_or_else(|| {
            bad(
                column,
                format!("row {r}: {:?} is not a positive delta-V", dv[i]),
            )
        })?;
        let v = impact[i].unwrap_or(f64::NAN);
        if let Some((first, _, _)) = by_key.insert(key, (r, v, d)) {
            return Err(bad(
                "speed_index",
                format!("rows {first} and {r} have the same crash key"),
            ));
        }
    }
    grid.crash_keys()
        .into_iter()
        .map(|key| {
            by_key
                .get(&key)
                .map(|&(_, v, d)| SubjectDv {
                    key,
                    impact_speed_kph: v,
                    delta_v_kph: d,
                })
                .ok_or_else(|| {
                    bad(
                        column,
                        format!(
                            "has no row for crash mode={} vehicle={} partner={} speed_index={}",
                            key.mode, key.vehicle, key.partner, key.speed_index
                        ),
                    )
                })
        })
        .collect()
}

/// Two simulated speeds of one crash configuration with the same delta-V (km/h): no bin between.
#[derive(Debug, thiserror::Error)]
#[error("two simulated speeds give the same delta-V {0} km/h")]
pub struct SameDeltaV(pub f64);

/// Bins around delta-Vs: edges at the midpoints between consecutive (sorted) values, the first
/// from 0 and the last to ∞. Returned in the input order; equal delta-Vs are an error.
pub(crate) fn bins_around(dvs: &[f64]) -> Result<Vec<(f64, f64)>, SameDeltaV> {
    let mut order: Vec<usize> = (0..dvs.len()).collect();
    order.sort_by(|&a, &b| dvs[a].total_cmp(&dvs[b]));
    let mut out = vec![(0.0, 0.0); dvs.len()];
    for (rank, &i) in order.iter().enumerate() {
        let lo = if rank == 0 {
            0.0
        } else {
            let j = order[rank - 1];
            if dvs[j] >= dvs[i] {
                return Err(SameDeltaV(dvs[i]));
            }
            0.5 * (dvs[j] + dvs[i])
        };
        let hi = match order.get(rank + 1) {
            Some(&j) => 0.5 * (dvs[i] + dvs[j]),
            None => f64::INFINITY,
        };
        out[i] = (lo, hi);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::domain::Label;
    use polars::prelude::*;

    #[test]
    fn standin_reproduces_the_papers_section_6_delta_vs() {
        let s = Standin::embedded();
        let g = GridLevels {
            n_speeds: 7,
            ..GridLevels::default()
        };
        // The paper's speed lists (section 6: 78 km/h per vehicle at the top).
        let paper = Speeds {
            single: vec![24.0, 32.0, 40.0, 48.0, 56.0, 64.0, 80.0],
            headon: vec![24.0, 32.0, 40.0, 48.0, 58.0, 68.0, 78.0],
        };
        let dvs = s.delta_vs(&g, Severity::WithRebound, &paper).unwrap();
        assert_eq!(dvs.len(), 6 * 7);
        let at = |v, p| {
            dvs.iter()
                .find(|d| {
                    d.key.mode == Mode::HeadOn
                        && d.key.vehicle == v
                        && d.key.partner == p
                        && d.key.speed_index == 6
                })
                .unwrap()
        };
        let car = at(VehicleClass::Car, Partner::Ltv);
        let ltv = at(VehicleClass::Ltv, Partner::Car);
        assert_eq!(car.impact_speed_kph, 78.0);
        assert!((car.delta_v_kph - 107.0).abs() < 1.0, "{}", car.delta_v_kph);
        assert!((ltv.delta_v_kph - 90.0).abs() < 1.0, "{}", ltv.delta_v_kph);
        // Momentum: the delta-V ratio is the inverse mass ratio.
        assert!((car.delta_v_kph / ltv.delta_v_kph - 1900.0 / 1600.0).abs() < 1e-12);
        let mut g5 = g.clone();
        g5.n_speeds = 5;
        let e = s
            .delta_vs(&g5, Severity::WithRebound, &paper)
            .unwrap_err()
            .to_string();
        assert!(e.contains("has 7 speeds"), "{e}");
        // Crash-phase severity: the barrier impact speed, and the change to the common
        // velocity in a head-on (2v · m_p / (m_s + m_p)), no restitution.
        let cp = s.delta_vs(&g, Severity::CrashPhase, &paper).unwrap();
        let car = cp
            .iter()
            .find(|d| {
                d.key.mode == Mode::HeadOn
                    && d.key.partner == Partner::Ltv
                    && d.key.vehicle == VehicleClass::Car
                    && d.key.speed_index == 6
            })
            .unwrap();
        assert!((car.delta_v_kph - 156.0 * 1900.0 / 3500.0).abs() < 1e-9);
        let barrier = cp.iter().find(|d| d.key.mode == Mode::Single).unwrap();
        assert_eq!(barrier.delta_v_kph, barrier.impact_speed_kph);
    }

    #[test]
    fn corrections_are_named_and_checked_against_the_severity() {
        let c = Corrections::embedded();
        assert_eq!(c.factor("none", Severity::CrashPhase).unwrap(), 1.0);
        assert_eq!(c.factor("none", Severity::WithRebound).unwrap(), 1.0);
        assert_eq!(
            c.factor("ng2006_total", Severity::WithRebound).unwrap(),
            0.77
        );
        let e = c
            .factor("ng2006_total", Severity::CrashPhase)
            .unwrap_err()
            .to_string();
        assert!(e.contains("crash_phase"), "{e}");
        let e = c
            .factor("nope", Severity::CrashPhase)
            .unwrap_err()
            .to_string();
        assert!(e.contains("nope") && e.contains("none"), "{e}");
        assert!(Corrections::parse(
            "[[correction]]\nname = \"a\"\nfactor = -1\napplies_to = \"any\"\nsource = \"\"\n",
            "t.toml"
        )
        .is_err());
    }

    #[test]
    fn bins_split_at_midpoints_from_zero_to_infinity() {
        let b = bins_around(&[30.0, 10.0, 20.0]).unwrap();
        assert_eq!(b, vec![(25.0, f64::INFINITY), (0.0, 15.0), (15.0, 25.0)]);
        assert!(bins_around(&[10.0, 10.0]).is_err());
    }

    #[test]
    fn pulse_features_must_cover_the_grid() {
        let g = GridLevels::default();
        let keys = g.crash_keys();
        let mk = |n: usize| {
            let k = &keys[..n];
            df!(
                "mode" => k.iter().map(|k| k.mode.as_str()).collect::<Vec<_>>(),
                "vehicle" => k.iter().map(|k| k.vehicle.as_str()).collect::<Vec<_>>(),
                "partner" => k.iter().map(|k| k.partner.as_str()).collect::<Vec<_>>(),
                "speed_index" => k.iter().map(|k| k.speed_index as i32).collect::<Vec<_>>(),
                "impact_speed_kph" => k.iter().map(|k| 10.0 + k.speed_index as f64).collect::<Vec<_>>(),
                "delta_v_kph" => k.iter().map(|k| 12.0 + k.speed_index as f64).collect::<Vec<_>>(),
                "crash_delta_v_kph" => k.iter().map(|k| 10.0 + k.speed_index as f64).collect::<Vec<_>>(),
            )
            .unwrap()
        };
        let n = keys.len();
        let last = g.n_speeds - 1;
        let all = from_pulse_features(&mk(n), &g, Severity::WithRebound).unwrap();
        assert_eq!(all.len(), n);
        assert_eq!(all[3].delta_v_kph, 15.0);
        let cp = from_pulse_features(&mk(n), &g, Severity::CrashPhase).unwrap();
        assert_eq!(cp[3].delta_v_kph, 13.0);
        let e = from_pulse_features(&mk(n - 1), &g, Severity::CrashPhase)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("pulse_features.parquet")
                && e.contains("crash_delta_v_kph")
                && e.contains(&format!("speed_index={last}")),
            "{e}"
        );
    }
}
