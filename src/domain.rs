//! Case variables shared by every stage: the levels of the paper's eq. (2) and the case grid.
//!
//! Every stage names categories by the same lowercase strings (they are the Parquet values, so
//! BI tools group on them directly). The grid of cases follows from the level lists, which are
//! pipeline settings; the methodology's grid of 1,008 cases has 7 speeds and no age bands, the
//! default 10 speeds and 3 age bands (4,320 cases).

use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// A category whose levels are spelled the same way in pipeline files, Parquet tables and reports.
pub trait Label: Copy + Eq + Sized + 'static {
    /// Every level, in the canonical order used for grids and tables.
    const ALL: &'static [Self];
    /// The variable name (the Parquet column), used in error messages.
    const VARIABLE: &'static str;
    fn as_str(self) -> &'static str;
    fn parse_label(s: &str) -> Option<Self> {
        Self::ALL.iter().copied().find(|l| l.as_str() == s)
    }
}

/// A string that names no level of a category.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("`{value}` is not a level of `{variable}`: expected one of {expected}")]
pub struct UnknownLevel {
    pub(crate) variable: &'static str,
    pub(crate) value: String,
    pub(crate) expected: String,
}

macro_rules! label_enum {
    ($(#[$meta:meta])* $name:ident, $var:literal { $($(#[$vmeta:meta])* $variant:ident => $text:literal),+ $(,)? }) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
        pub enum $name {
            $($(#[$vmeta])* #[serde(rename = $text)] $variant),+
        }
        impl Label for $name {
            const ALL: &'static [Self] = &[$($name::$variant),+];
            const VARIABLE: &'static str = $var;
            fn as_str(self) -> &'static str {
                match self { $($name::$variant => $text),+ }
            }
        }
        impl fmt::Display for $name {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(self.as_str())
            }
        }
        impl FromStr for $name {
            type Err = UnknownLevel;
            fn from_str(s: &str) -> Result<Self, Self::Err> {
                Self::parse_label(s).ok_or_else(|| UnknownLevel {
                    variable: $var,
                    value: s.to_string(),
                    expected: [$($text),+].join(", "),
                })
            }
        }
    };
}

label_enum!(
    /// Crash mode of the subset environment.
    Mode, "mode" {
        /// Single-vehicle fixed-object frontal crash.
        Single => "single",
        /// Two-vehicle head-on crash.
        HeadOn => "headon",
    }
);
label_enum!(
    /// Vehicle class of the subject (occupant's) vehicle.
    VehicleClass, "vehicle" {
        Car => "car",
        /// Light trucks and vans: pickups, SUVs, vans, minivans.
        Ltv => "ltv",
    }
);
label_enum!(
    /// The other vehicle of a head-on crash; `none` for single-vehicle crashes.
    Partner, "partner" {
        None => "none",
        Car => "car",
        Ltv => "ltv",
    }
);
label_enum!(
    /// Front outboard seat.
    Seat, "seat" {
        Driver => "driver",
        RightFront => "right_front",
    }
);
label_enum!(
    /// Occupant size, represented by a Hybrid III dummy.
    Size, "size" {
        /// 5th percentile female.
        F05 => "f05",
        /// 50th percentile male.
        M50 => "m50",
        /// 95th percentile male.
        M95 => "m95",
    }
);
label_enum!(
    /// Lap/shoulder belt use.
    Belt, "belt" {
        Belted => "belted",
        Unbelted => "unbelted",
    }
);
label_enum!(
    /// Frontal air bag availability at the seat.
    Airbag, "airbag" {
        Available => "available",
        Unavailable => "unavailable",
    }
);

label_enum!(
    /// Occupant age band (OA.AGE; the subset keeps occupants 13 and older).
    AgeBand, "age" {
        Young => "13-34",
        Middle => "35-59",
        Older => "60+",
    }
);

impl AgeBand {
    /// Lower ages of the bands after the first, years: a band runs to the next one's start.
    pub(crate) const STARTS: [u8; 2] = [35, 60];

    /// The band of an age in years.
    pub fn of_years(age: u8) -> AgeBand {
        if age < Self::STARTS[0] {
            AgeBand::Young
        } else if age < Self::STARTS[1] {
            AgeBand::Middle
        } else {
            AgeBand::Older
        }
    }
}

impl Partner {
    /// The partner as a vehicle class, `None` for single-vehicle crashes.
    pub(crate) fn class(self) -> Option<VehicleClass> {
        match self {
            Partner::None => None,
            Partner::Car => Some(VehicleClass::Car),
            Partner::Ltv => Some(VehicleClass::Ltv),
        }
    }
}

impl From<VehicleClass> for Partner {
    fn from(v: VehicleClass) -> Self {
        match v {
            VehicleClass::Car => Partner::Car,
            VehicleClass::Ltv => Partner::Ltv,
        }
    }
}

/// One simulated crash seen from one subject vehicle: the join key between the vehicle,
/// statistics and injury stages.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct CrashKey {
    pub mode: Mode,
    pub vehicle: VehicleClass,
    pub partner: Partner,
    /// Index into the speed list of the mode (0-based).
    pub speed_index: usize,
}

/// The columns that name a case in every per-case table (with `case_id` beside them).
pub const CASE_KEY_COLUMNS: [&str; 9] = [
    "mode",
    "vehicle",
    "partner",
    "speed_index",
    "seat",
    "size",
    "belt",
    "airbag",
    "age",
];

/// One case `i` of the governing equation Harm = Σ p_i s_i.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Case {
    pub case_id: u32,
    pub crash: CrashKey,
    pub seat: Seat,
    pub size: Size,
    pub belt: Belt,
    pub airbag: Airbag,
    pub age: AgeBand,
}

/// The level lists from which the case grid follows (pipeline settings).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GridLevels {
    pub(crate) modes: Vec<Mode>,
    pub(crate) vehicles: Vec<VehicleClass>,
    pub(crate) seats: Vec<Seat>,
    pub(crate) sizes: Vec<Size>,
    pub(crate) belts: Vec<Belt>,
    pub(crate) airbags: Vec<Airbag>,
    pub(crate) ages: Vec<AgeBand>,
    /// Number of simulated impact speeds per mode (the speed lists live in the vehicle settings).
    pub n_speeds: usize,
}

impl Default for GridLevels {
    fn default() -> Self {
        GridLevels {
            modes: Mode::ALL.to_vec(),
            vehicles: VehicleClass::ALL.to_vec(),
            seats: Seat::ALL.to_vec(),
            sizes: Size::ALL.to_vec(),
            belts: Belt::ALL.to_vec(),
            airbags: Airbag::ALL.to_vec(),
            ages: AgeBand::ALL.to_vec(),
            n_speeds: 10,
        }
    }
}

impl GridLevels {
    /// (mode, vehicle, partner) combinations: single-vehicle crashes have partner `none`,
    /// head-on crashes pair every vehicle class with every vehicle class.
    pub(crate) fn crash_configs(&self) -> Vec<(Mode, VehicleClass, Partner)> {
        let mut out = Vec::new();
        for &mode in &self.modes {
            for &vehicle in &self.vehicles {
                match mode {
                    Mode::Single => out.push((mode, vehicle, Partner::None)),
                    Mode::HeadOn => {
                        for &p in &self.vehicles {
                            out.push((mode, vehicle, Partner::from(p)));
                        }
                    }
                }
            }
        }
        out
    }

    /// Every simulated crash key, in grid order.
    pub fn crash_keys(&self) -> Vec<CrashKey> {
        let mut out = Vec::new();
        for (mode, vehicle, partner) in self.crash_configs() {
            for speed_index in 0..self.n_speeds {
                out.push(CrashKey {
                    mode,
                    vehicle,
                    partner,
                    speed_index,
                });
            }
        }
        out
    }

    /// The full case grid; `case_id` numbers cases from 1 in grid order.
    pub fn cases(&self) -> Vec<Case> {
        let mut out = Vec::new();
        for crash in self.crash_keys() {
            for &seat in &self.seats {
                for &size in &self.sizes {
                    for &belt in &self.belts {
                        for &airbag in &self.airbags {
                            for &age in &self.ages {
                                out.push(Case {
                                    case_id: out.len() as u32 + 1,
                                    crash,
                                    seat,
                                    size,
                                    belt,
                                    airbag,
                                    age,
                                });
                            }
                        }
                    }
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_methodologys_grid_has_1008_cases() {
        let g = GridLevels {
            n_speeds: 7,
            ages: vec![AgeBand::Young],
            ..GridLevels::default()
        };
        // 2 single configs + 4 head-on pairs = 6 crash configurations.
        assert_eq!(g.crash_configs().len(), 6);
        let cases = g.cases();
        assert_eq!(cases.len(), 1008);
        assert_eq!(
            GridLevels::default().cases().len(),
            6 * 10 * 2 * 3 * 2 * 2 * 3
        );
        assert_eq!(AgeBand::of_years(34), AgeBand::Young);
        assert_eq!(AgeBand::of_years(35), AgeBand::Middle);
        assert_eq!(AgeBand::of_years(97), AgeBand::Older);
        let mut ids: Vec<u32> = cases.iter().map(|c| c.case_id).collect();
        ids.dedup();
        assert_eq!(ids.len(), cases.len());
        assert!(cases
            .iter()
            .filter(|c| c.crash.mode == Mode::Single)
            .all(|c| c.crash.partner == Partner::None));
    }

    #[test]
    fn labels_round_trip() {
        for m in Size::ALL {
            assert_eq!(m.as_str().parse::<Size>().unwrap(), *m);
        }
        let err = "x".parse::<Seat>().unwrap_err();
        assert!(err.to_string().contains("driver, right_front"));
    }
}
