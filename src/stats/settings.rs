//! `[stats]` settings: the conditioning set of every factor of eq. (3), small-cell and fit
//! thresholds, the candidate families, the delta-V source and the data tables used.

use serde::{Deserialize, Serialize};
use std::path::PathBuf;

use super::family::Family;
use super::input::Occ;
use super::StatsError;
use crate::domain::{Case, Label};

/// A case variable a factor may be conditioned on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Var {
    Mode,
    Vehicle,
    Partner,
    Seat,
    Belt,
    Airbag,
}

impl Var {
    pub fn as_str(self) -> &'static str {
        match self {
            Var::Mode => "mode",
            Var::Vehicle => "vehicle",
            Var::Partner => "partner",
            Var::Seat => "seat",
            Var::Belt => "belt",
            Var::Airbag => "airbag",
        }
    }

    /// Position of the factor that draws this variable in the chain of eq. (3).
    fn rank(self) -> usize {
        match self {
            Var::Mode => Factor::Mode.rank(),
            Var::Vehicle | Var::Partner => Factor::VehiclePartner.rank(),
            Var::Seat => Factor::Seat.rank(),
            Var::Belt => Factor::Belt.rank(),
            Var::Airbag => Factor::Airbag.rank(),
        }
    }

    pub(crate) fn of_case(self, c: &Case) -> &'static str {
        match self {
            Var::Mode => c.crash.mode.as_str(),
            Var::Vehicle => c.crash.vehicle.as_str(),
            Var::Partner => c.crash.partner.as_str(),
            Var::Seat => c.seat.as_str(),
            Var::Belt => c.belt.as_str(),
            Var::Airbag => c.airbag.as_str(),
        }
    }

    /// The occupant's value; `None` when unknown.
    pub(crate) fn of_occ(self, o: &Occ) -> Option<&'static str> {
        match self {
            Var::Mode => Some(o.mode.as_str()),
            Var::Vehicle => Some(o.vehicle.as_str()),
            Var::Partner => Some(o.partner.as_str()),
            Var::Seat => Some(o.seat.as_str()),
            Var::Belt => o.belt.map(|b| b.as_str()),
            Var::Airbag => o.airbag.map(|b| b.as_str()),
        }
    }
}

/// A factor of eq. (3), in the chain's order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Factor {
    Mode,
    VehiclePartner,
    Speed,
    Seat,
    Size,
    Belt,
    Airbag,
    /// Occupant age band: the chest's tolerance falls with age (the injury stage).
    Age,
}

impl Factor {
    pub(crate) const ALL: [Factor; 8] = [
        Factor::Mode,
        Factor::VehiclePartner,
        Factor::Speed,
        Factor::Seat,
        Factor::Size,
        Factor::Belt,
        Factor::Airbag,
        Factor::Age,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            Factor::Mode => "mode",
            Factor::VehiclePartner => "vehicle_partner",
            Factor::Speed => "speed",
            Factor::Seat => "seat",
            Factor::Size => "size",
            Factor::Belt => "belt",
            Factor::Airbag => "airbag",
            Factor::Age => "age",
        }
    }

    fn rank(self) -> usize {
        self as usize
    }

    /// The level of this factor in a case (the `level` column of `cpt.parquet`).
    pub(crate) fn level_of_case(self, c: &Case) -> String {
        match self {
            Factor::Mode => c.crash.mode.as_str().into(),
            Factor::VehiclePartner => format!("{},{}", c.crash.vehicle, c.crash.partner),
            Factor::Speed => c.crash.speed_index.to_string(),
            Factor::Seat => c.seat.as_str().into(),
            Factor::Size => c.size.as_str().into(),
            Factor::Belt => c.belt.as_str().into(),
            Factor::Airbag => c.airbag.as_str().into(),
            Factor::Age => c.age.as_str().into(),
        }
    }
}

/// The conditioning set of each factor. A factor may be conditioned only on variables drawn
/// before it in the chain mode → (vehicle, partner) → speed → seat → size → belt → air bag → age, so
/// that the product of eq. (3) is a distribution over the grid (Σ p = 1). When a cell has too
/// few rows, the last variable of the list is dropped first.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Conditioning {
    pub(crate) vehicle_partner: Vec<Var>,
    /// Groups of the delta-V PDF fits (the speed bins always follow the crash configuration).
    pub(crate) speed: Vec<Var>,
    pub(crate) seat: Vec<Var>,
    /// Groups of the stature PDF fits.
    pub(crate) size: Vec<Var>,
    pub belt: Vec<Var>,
    pub(crate) airbag: Vec<Var>,
    /// Unbelted occupants are younger (field, 2005–2009): age is conditioned on seat and belt.
    pub(crate) age: Vec<Var>,
}

impl Default for Conditioning {
    /// The paper's Figure 2 hierarchy.
    fn default() -> Self {
        Conditioning {
            vehicle_partner: vec![Var::Mode],
            speed: vec![Var::Mode, Var::Vehicle],
            seat: vec![Var::Vehicle],
            size: vec![Var::Seat],
            belt: vec![Var::Seat],
            airbag: vec![Var::Seat, Var::Vehicle],
            age: vec![Var::Seat, Var::Belt],
        }
    }
}

impl Conditioning {
    pub(crate) fn of(&self, f: Factor) -> &[Var] {
        match f {
            Factor::Mode => &[],
            Factor::VehiclePartner => &self.vehicle_partner,
            Factor::Speed => &self.speed,
            Factor::Seat => &self.seat,
            Factor::Size => &self.size,
            Factor::Belt => &self.belt,
            Factor::Airbag => &self.airbag,
            Factor::Age => &self.age,
        }
    }

    pub(crate) fn validate(&self) -> Result<(), StatsError> {
        for f in Factor::ALL {
            let vars = self.of(f);
            for (i, v) in vars.iter().enumerate() {
                if v.rank() >= f.rank() {
                    return Err(StatsError::Settings(format!(
                        "stats.conditioning.{}: `{}` is drawn at or after `{}` in the chain of eq. (3), so it cannot condition it",
                        f.as_str(),
                        v.as_str(),
                        f.as_str()
                    )));
                }
                if matches!(f, Factor::Speed | Factor::Size) && matches!(v, Var::Belt | Var::Airbag)
                {
                    return Err(StatsError::Settings(format!(
                        "stats.conditioning.{}: `{}` cannot condition a fitted PDF",
                        f.as_str(),
                        v.as_str()
                    )));
                }
                if vars[..i].contains(v) {
                    return Err(StatsError::Settings(format!(
                        "stats.conditioning.{}: `{}` is listed twice",
                        f.as_str(),
                        v.as_str()
                    )));
                }
            }
        }
        Ok(())
    }
}

/// Where the subject delta-V of each simulated crash comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DeltaVSource {
    /// `pulse_features.parquet` when the run has it, else the momentum stand-in.
    Auto,
    /// The vehicle stage's simulated delta-V (an error if absent).
    PulseFeatures,
    /// The momentum/restitution approximation of `delta_v_standin.toml`.
    Momentum,
}

/// Which velocity change of a simulated crash places it on the field's delta-V scale.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Severity {
    /// Velocity change to the common velocity, without rebound: what GV.DVTOTAL (WinSMASH /
    /// CRASH3) reconstructs — the impact speed in a rigid-barrier crash, V·m₂/(m₁ + m₂) for
    /// vehicle 1 in a head-on at closing speed V.
    #[default]
    CrashPhase,
    /// The pulse's whole velocity change including rebound (the approximating functions' first
    /// feature; the paper's severity scale).
    WithRebound,
}

impl Severity {
    pub fn as_str(self) -> &'static str {
        match self {
            Severity::CrashPhase => "crash_phase",
            Severity::WithRebound => "with_rebound",
        }
    }
}

/// How the crashes without a field delta-V enter the case weights.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum UnknownDeltaVUse {
    /// Their share of each fit group takes the group's delta-V PDF on the field calibration's
    /// fitted severity scale (`unknown_delta_v.scale`; 1 where the table has none).
    #[default]
    FieldScaled,
    /// Distributed like the crashes with a delta-V (the fit's own missing-data assumption).
    AsKnown,
}

/// `[stats]` settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StatsSettings {
    pub conditioning: Conditioning,
    /// A CPT cell with fewer rows of known level falls back to its parent margin.
    pub min_cell_rows: usize,
    /// A PDF group with fewer usable rows falls back to its parent group.
    pub min_fit_rows: usize,
    /// Candidate delta-V families; the lowest AIC is used.
    pub delta_v_families: Vec<Family>,
    /// Candidate stature models; the lowest AIC is used.
    pub stature_families: Vec<Family>,
    /// OA.HEIGHT values outside [lo, hi] cm are implausible for the in-scope occupants (age ≥ 13
    /// or unknown) and are left out of the stature fits like unknowns (counted in
    /// `pdf_fits.excluded_rows`). 220 is the OA.HEIGHT top code (≥ 219.5 cm).
    pub stature_range_cm: [f64; 2],
    pub delta_v_source: DeltaVSource,
    /// Which simulated velocity change is a case's severity on the field's delta-V scale.
    pub severity: Severity,
    /// How the rows without a delta-V enter the delta-V fits.
    pub delta_v_missing: super::fit::DeltaVMissing,
    /// The severity of the crashes without a delta-V in the case weights: the field
    /// calibration's fitted scale (`field_scaled`) or alike those with one (`as_known`).
    pub unknown_delta_v: UnknownDeltaVUse,
    /// A named correction of the field delta-V (e.g. WinSMASH against event-data-recorder
    /// delta-V) from the correction table; `none` by default.
    pub delta_v_correction: String,
    /// Table of delta-V corrections; default: embedded
    /// `pipelines/tables/delta_v_corrections.toml`.
    pub corrections_file: Option<PathBuf>,
    /// Momentum stand-in table (impact speeds, masses, restitution); default: embedded
    /// `pipelines/tables/delta_v_standin.toml`.
    pub standin_file: Option<PathBuf>,
    /// GV.DVEST band edges; default: embedded `pipelines/tables/dvest_bands.toml`.
    pub dvest_bands_file: Option<PathBuf>,
    /// Dummy statures; default: embedded `pipelines/tables/dummies.toml`.
    pub dummies_file: Option<PathBuf>,
    /// Confidence level of the field-table t intervals.
    pub confidence: f64,
    /// Largest allowed |quadrature − CDF difference| of a bin.
    pub quadrature_check: f64,
    /// Histogram bin widths of the fit charts.
    pub histogram_bin_kph: f64,
    pub histogram_bin_cm: f64,
}

impl Default for StatsSettings {
    fn default() -> Self {
        StatsSettings {
            conditioning: Conditioning::default(),
            min_cell_rows: 30,
            min_fit_rows: 50,
            delta_v_families: vec![Family::Lognormal, Family::Weibull, Family::Gamma],
            stature_families: vec![Family::Normal, Family::SexMixture, Family::NormalMixture],
            stature_range_cm: [120.0, 220.0],
            delta_v_source: DeltaVSource::Auto,
            severity: Severity::CrashPhase,
            delta_v_missing: super::fit::DeltaVMissing::MarGivenExtent,
            unknown_delta_v: UnknownDeltaVUse::FieldScaled,
            delta_v_correction: "none".into(),
            corrections_file: None,
            standin_file: None,
            dvest_bands_file: None,
            dummies_file: None,
            confidence: 0.95,
            quadrature_check: 1e-9,
            histogram_bin_kph: 5.0,
            histogram_bin_cm: 2.5,
        }
    }
}

impl StatsSettings {
    pub(crate) fn validate(&self) -> Result<(), StatsError> {
        self.conditioning.validate()?;
        if self.delta_v_families.is_empty()
            || self
                .delta_v_families
                .iter()
                .any(|f| !matches!(f, Family::Lognormal | Family::Weibull | Family::Gamma))
        {
            return Err(StatsError::Settings(
                "stats.delta_v_families: one or more of lognormal, weibull, gamma".into(),
            ));
        }
        if self.stature_families.is_empty()
            || self.stature_families.iter().any(|f| {
                !matches!(
                    f,
                    Family::Normal | Family::SexMixture | Family::NormalMixture
                )
            })
        {
            return Err(StatsError::Settings(
                "stats.stature_families: one or more of normal, sex_mixture, normal_mixture".into(),
            ));
        }
        if !(self.confidence > 0.0 && self.confidence < 1.0) {
            return Err(StatsError::Settings(format!(
                "stats.confidence = {} is not in (0, 1)",
                self.confidence
            )));
        }
        let [lo, hi] = self.stature_range_cm;
        if lo.partial_cmp(&hi) != Some(std::cmp::Ordering::Less) {
            return Err(StatsError::Settings(
                "stats.stature_range_cm must be [low, high] with low < high".into(),
            ));
        }
        if self.min_cell_rows == 0 || self.min_fit_rows < 3 {
            return Err(StatsError::Settings(
                "stats.min_cell_rows must be ≥ 1 and stats.min_fit_rows ≥ 3".into(),
            ));
        }
        if !(self.histogram_bin_kph > 0.0 && self.histogram_bin_cm > 0.0) {
            return Err(StatsError::Settings(
                "stats.histogram_bin_kph and histogram_bin_cm must be positive".into(),
            ));
        }
        if self.quadrature_check.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
            return Err(StatsError::Settings(
                "stats.quadrature_check must be positive".into(),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn conditioning_must_follow_the_chain() {
        assert!(Conditioning::default().validate().is_ok());
        let mut c = Conditioning {
            belt: vec![Var::Seat, Var::Vehicle],
            ..Default::default()
        };
        assert!(c.validate().is_ok());
        c.seat = vec![Var::Belt];
        let e = c.validate().unwrap_err().to_string();
        assert!(
            e.contains("stats.conditioning.seat") && e.contains("`belt`"),
            "{e}"
        );
        let c = Conditioning {
            airbag: vec![Var::Seat, Var::Seat],
            ..Default::default()
        };
        assert!(c.validate().unwrap_err().to_string().contains("twice"));
        let s: StatsSettings =
            toml::from_str("[conditioning]\nbelt = [\"seat\", \"vehicle\"]\n").unwrap();
        assert_eq!(s.conditioning.belt, vec![Var::Seat, Var::Vehicle]);
        assert_eq!(s.conditioning.seat, vec![Var::Vehicle]);
        assert!(toml::from_str::<StatsSettings>("min_cel_rows = 3\n").is_err());
    }
}
