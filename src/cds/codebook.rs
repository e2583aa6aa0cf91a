//! The NASS CDS codes the model uses, decoded into typed values: one place for every code set,
//! the NASS variable it decodes, and the accident years it was checked for.
//!
//! Codes follow the NASS CDS SAS formats (`codebook-2015.csv` beside the data: format, code,
//! label) and were checked against the 2004–2011 tables; see [`CHECKED_YEARS`]. SAS missing
//! values (`.` not collected, `.U` unknown, `.N`, `.A`) all arrive as `NA` in the CSV exports, so
//! a missing value decodes to `Unknown`; `NotCollected` is used where the code itself says so
//! (e.g. BODYTYPE 98 "not applicable"). The subset rules pick codes from these sets; the rules
//! are settings (`SubsetSettings`), the sets here say which codes exist.

use std::ops::RangeInclusive;

/// Accident years the code sets were checked against (tables and 2015 SAS formats).
pub const CHECKED_YEARS: RangeInclusive<u16> = 2004..=2011;

/// From this accident year on, OA injury and occupant data (SEATPOS, HEIGHT, MAIS, …) were
/// collected only for vehicles up to 9 model years old; for the others they arrive as NA, so
/// unknown shares jump (e.g. OA.SEATPOS NA: under 1% in 2004–2008, 35–42% in 2009–2011).
pub(crate) const OA_DATA_LIMITED_FROM: u16 = 2009;

/// Tokens that mean "missing" in the CSV exports (SAS missing values are written as `NA`;
/// an empty field is also missing, e.g. GAD1 in a few rows).
pub(crate) const MISSING_TOKENS: &[&str] = &["NA", ""];

/// GV.BODYTYPE: passenger cars (format BODYTYPE 01–13 and 17 "3-door coupe").
pub const BODYTYPE_CAR: &[i32] = &[1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 17];
/// GV.BODYTYPE: light trucks and vans — utility vehicles (14–16, 19), vans and minivans
/// (20–22, 28, 29), light pickups (30–33, 39), other light trucks (40, 41, 45, 48, 49).
pub const BODYTYPE_LTV: &[i32] = &[
    14, 15, 16, 19, 20, 21, 22, 28, 29, 30, 31, 32, 33, 39, 40, 41, 45, 48, 49,
];
/// GV.BODYTYPE 98: not applicable.
pub const BODYTYPE_NOT_APPLICABLE: i32 = 98;

/// OA.SEATPOS: front left (driver) and front right.
pub const SEATPOS_FRONT_LEFT: i32 = 11;
pub const SEATPOS_FRONT_RIGHT: i32 = 13;

/// OA.MANUSE (manual belt use), every code of the format.
pub const MANUSE_CODES: &[i32] = &[0, 1, 2, 3, 4, 5, 8, 12, 13, 14, 15, 18];
/// OA.MANUSE codes with a belt in use: shoulder, lap, lap and shoulder, type unknown, other,
/// and the child-seat-with-belt codes 12–15, 18.
pub const MANUSE_BELTED: &[i32] = &[2, 3, 4, 5, 8, 12, 13, 14, 15, 18];
/// OA.MANUSE codes with no belt in use: none used/available, inoperative.
pub const MANUSE_UNBELTED: &[i32] = &[0, 1];

/// OA.BAGAVAIL, every code: 0 not equipped, 1 available, 2 disconnected, 3 not reinstalled.
pub const BAGAVAIL_CODES: &[i32] = &[0, 1, 2, 3];
pub const BAGAVAIL_AVAILABLE: &[i32] = &[1];
pub const BAGAVAIL_UNAVAILABLE: &[i32] = &[0, 2, 3];

/// OA.MAIS (format AIS): 0–6 severity, 7 and 9 "injured, unknown severity".
pub const MAIS_CODES: &[i32] = &[0, 1, 2, 3, 4, 5, 6, 7, 9];
/// The value written for "injured, severity unknown" in `occupants.mais`.
pub(crate) const MAIS_INJURED_UNKNOWN: i32 = 7;

/// OA.DEATH (format DEATH): 0 not fatal; 1–95 fatal, coded by the time from crash to death;
/// 96 death ruled disease; 99 unknown. A death ruled disease is not a crash death and 99 is not
/// known, so both leave `occupants.fatal` null (out of a death share's denominator).
pub(crate) const DEATH_NOT_FATAL: i32 = 0;
pub(crate) const DEATH_FATAL: RangeInclusive<i32> = 1..=95;

/// VE.EXTENT1 (format EXTENT): the CDC extent zone of the highest-severity impact, 1–9 (the
/// crush's depth in zones); `.` no CDC, `.U` unknown.
pub(crate) const EXTENT_ZONES: RangeInclusive<i32> = 1..=9;

/// OA.SEX: 1 male, 2 female (not pregnant), 3–6 female pregnant (trimester 1, 2, 3, unknown).
pub const SEX_CODES: &[i32] = &[1, 2, 3, 4, 5, 6];
pub(crate) const SEX_MALE: i32 = 1;

/// VE.DOF1 is a clock direction 1–12, 0 non-horizontal, with offsets 20/40/60/80 (format DOF);
/// 998 is also non-horizontal. `DOF1 mod 20` recovers the clock.
pub(crate) const DOF_OFFSET_MODULUS: i32 = 20;
pub(crate) const DOF_NON_HORIZONTAL: i32 = 998;

/// VE.OBJCONT1 (format OBJCONT) ranges: vehicle numbers, non-collision events, fixed objects,
/// non-fixed objects. 70 and 71 occur in 2004–2011 but not in the 2015 format: decoded as
/// non-fixed objects (not fixed, not a vehicle number), so the mode rules treat them correctly.
pub(crate) const OBJCONT_VEHICLE: RangeInclusive<i32> = 1..=30;
pub(crate) const OBJCONT_NONCOLLISION: RangeInclusive<i32> = 31..=39;
pub(crate) const OBJCONT_FIXED: RangeInclusive<i32> = 41..=69;
pub(crate) const OBJCONT_NONFIXED: RangeInclusive<i32> = 70..=89;

/// GV.DVEST (format DVEST): 0 delta-V coded (see DVTOTAL), 1–5 km/h bands, 6–8 damage words.
pub(crate) const DVEST_CODED: i32 = 0;
/// Every DVEST code.
pub const DVEST_CODES: &[i32] = &[0, 1, 2, 3, 4, 5, 6, 7, 8];
/// Lower bound (km/h) of DVEST bands 1–5: <10, 10–24, 25–39, 40–54, ≥55.
pub const DVEST_BAND_LOWER_KPH: [f64; 5] = [0.0, 10.0, 25.0, 40.0, 55.0];

/// Valid ranges of the numeric OA/GV variables (formats FAGE, FHEIGHT, FDVTOT).
pub(crate) const AGE_RANGE: RangeInclusive<i32> = 0..=97;
/// OA.HEIGHT in cm; 220 means 219.5 cm or taller and is kept as 220.
pub(crate) const HEIGHT_RANGE_CM: RangeInclusive<i32> = 30..=220;
/// GV.DVTOTAL in km/h; 160 means 160 km/h or more.
pub(crate) const DVTOTAL_RANGE_KPH: RangeInclusive<f64> = 0.0..=160.0;

/// A code the format does not define.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("{variable} code {code} is not defined in the NASS CDS codebook")]
pub struct UndefinedCode {
    pub(crate) variable: &'static str,
    pub(crate) code: i32,
}

/// A letter code the format does not define (GV.GAD1).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{variable} code `{code}` is not defined")]
pub struct UndefinedLetter {
    pub(crate) variable: &'static str,
    pub(crate) code: String,
}

/// Class of GV.BODYTYPE under the subset's code lists.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum BodyClass {
    Car,
    Ltv,
    /// A known body type outside both lists (buses, heavy trucks, motorcycles, …).
    OutOfScope,
    NotCollected,
    Unknown,
}

impl BodyClass {
    pub fn decode(code: Option<i32>, car: &[i32], ltv: &[i32]) -> Self {
        match code {
            None => BodyClass::Unknown,
            Some(c) if car.contains(&c) => BodyClass::Car,
            Some(c) if ltv.contains(&c) => BodyClass::Ltv,
            Some(BODYTYPE_NOT_APPLICABLE) => BodyClass::NotCollected,
            Some(_) => BodyClass::OutOfScope,
        }
    }
}

/// OA.SEATPOS under the subset's seat codes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SeatPosition {
    Driver,
    RightFront,
    Other,
    Unknown,
}

impl SeatPosition {
    pub fn decode(code: Option<i32>, driver: i32, right_front: i32) -> Self {
        match code {
            None => SeatPosition::Unknown,
            Some(c) if c == driver => SeatPosition::Driver,
            Some(c) if c == right_front => SeatPosition::RightFront,
            Some(_) => SeatPosition::Other,
        }
    }
}

/// OA.MANUSE as belt use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum BeltUse {
    Belted,
    Unbelted,
    /// A defined code in neither of the subset's lists.
    Unclassified,
    Unknown,
}

impl BeltUse {
    pub fn decode(
        code: Option<i32>,
        belted: &[i32],
        unbelted: &[i32],
    ) -> Result<Self, UndefinedCode> {
        match code {
            None => Ok(BeltUse::Unknown),
            Some(c) if !MANUSE_CODES.contains(&c) => Err(UndefinedCode {
                variable: "MANUSE",
                code: c,
            }),
            Some(c) if belted.contains(&c) => Ok(BeltUse::Belted),
            Some(c) if unbelted.contains(&c) => Ok(BeltUse::Unbelted),
            Some(_) => Ok(BeltUse::Unclassified),
        }
    }
}

/// OA.BAGAVAIL as frontal air bag availability.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum BagAvailability {
    Available,
    Unavailable,
    Unclassified,
    Unknown,
}

impl BagAvailability {
    pub fn decode(
        code: Option<i32>,
        available: &[i32],
        unavailable: &[i32],
    ) -> Result<Self, UndefinedCode> {
        match code {
            None => Ok(BagAvailability::Unknown),
            Some(c) if !BAGAVAIL_CODES.contains(&c) => Err(UndefinedCode {
                variable: "BAGAVAIL",
                code: c,
            }),
            Some(c) if available.contains(&c) => Ok(BagAvailability::Available),
            Some(c) if unavailable.contains(&c) => Ok(BagAvailability::Unavailable),
            Some(_) => Ok(BagAvailability::Unclassified),
        }
    }
}

/// OA.MAIS: maximum AIS of the occupant.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Mais {
    /// Known severity 0 (not injured) to 6 (maximum).
    Severity(u8),
    /// Injured, severity unknown (codes 7 and 9).
    InjuredUnknownSeverity,
    /// Unknown if injured (SAS `.U`, exported as NA).
    Unknown,
}

impl Mais {
    pub fn decode(code: Option<i32>) -> Result<Self, UndefinedCode> {
        match code {
            None => Ok(Mais::Unknown),
            Some(c @ 0..=6) => Ok(Mais::Severity(c as u8)),
            Some(7) | Some(9) => Ok(Mais::InjuredUnknownSeverity),
            Some(c) => Err(UndefinedCode {
                variable: "MAIS",
                code: c,
            }),
        }
    }

    /// The `occupants.mais` value: 0–6, 7 for injured-unknown-severity, null for unknown.
    pub fn output(self) -> Option<i32> {
        match self {
            Mais::Severity(s) => Some(i32::from(s)),
            Mais::InjuredUnknownSeverity => Some(MAIS_INJURED_UNKNOWN),
            Mais::Unknown => None,
        }
    }
}

/// OA.SEX.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Sex {
    Male,
    Female,
    Unknown,
}

impl Sex {
    pub fn decode(code: Option<i32>) -> Result<Self, UndefinedCode> {
        match code {
            None => Ok(Sex::Unknown),
            Some(SEX_MALE) => Ok(Sex::Male),
            Some(c) if SEX_CODES.contains(&c) => Ok(Sex::Female),
            Some(c) => Err(UndefinedCode {
                variable: "SEX",
                code: c,
            }),
        }
    }
}

/// VE.DOF1 reduced by `mod 20`: the principal direction of force as a clock direction.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ClockDirection {
    /// 1–12 o'clock.
    Clock(u8),
    /// Non-horizontal force (codes 0, 20, 40, 60, 80, 998).
    NonHorizontal,
    Unknown,
}

impl ClockDirection {
    pub fn decode(code: Option<i32>) -> Result<Self, UndefinedCode> {
        let undefined = |c| UndefinedCode {
            variable: "DOF1",
            code: c,
        };
        match code {
            None => Ok(ClockDirection::Unknown),
            Some(DOF_NON_HORIZONTAL) => Ok(ClockDirection::NonHorizontal),
            Some(c) if (0..100).contains(&c) => match c % DOF_OFFSET_MODULUS {
                0 => Ok(ClockDirection::NonHorizontal),
                h @ 1..=12 => Ok(ClockDirection::Clock(h as u8)),
                _ => Err(undefined(c)),
            },
            Some(c) => Err(undefined(c)),
        }
    }
}

/// VE.GAD1: general area of damage of the highest-severity CDC.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DamageArea {
    Front,
    LeftSide,
    RightSide,
    Back,
    Top,
    Undercarriage,
    /// C rear of cab, D back of tractor, V front of cargo area (trucks).
    TruckArea,
    Noncollision,
    NotMotorVehicle,
    Unknown,
}

impl DamageArea {
    pub fn decode(code: Option<&str>) -> Result<Self, UndefinedLetter> {
        Ok(match code.map(str::trim) {
            None | Some("") | Some("9") => DamageArea::Unknown,
            Some("F") => DamageArea::Front,
            Some("L") => DamageArea::LeftSide,
            Some("R") => DamageArea::RightSide,
            Some("B") => DamageArea::Back,
            Some("T") => DamageArea::Top,
            Some("U") => DamageArea::Undercarriage,
            Some("C") | Some("D") | Some("V") => DamageArea::TruckArea,
            Some("N") => DamageArea::Noncollision,
            Some("0") => DamageArea::NotMotorVehicle,
            Some(other) => {
                return Err(UndefinedLetter {
                    variable: "GAD1",
                    code: other.to_string(),
                })
            }
        })
    }
}

/// VE.OBJCONT1: the object contacted in the highest-severity event.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ObjectContacted {
    /// Another vehicle of the case, by VEHNO.
    Vehicle(u8),
    Noncollision,
    /// A fixed object (trees, poles, barriers, …), with its code.
    FixedObject(u8),
    NonFixedObject,
    OtherEvent,
    Unknown,
}

impl ObjectContacted {
    pub fn decode(code: Option<i32>) -> Result<Self, UndefinedCode> {
        match code {
            None => Ok(ObjectContacted::Unknown),
            Some(c) if OBJCONT_VEHICLE.contains(&c) => Ok(ObjectContacted::Vehicle(c as u8)),
            Some(c) if OBJCONT_NONCOLLISION.contains(&c) => Ok(ObjectContacted::Noncollision),
            Some(c) if OBJCONT_FIXED.contains(&c) => Ok(ObjectContacted::FixedObject(c as u8)),
            Some(c) if OBJCONT_NONFIXED.contains(&c) => Ok(ObjectContacted::NonFixedObject),
            Some(98) => Ok(ObjectContacted::OtherEvent),
            Some(c) => Err(UndefinedCode {
                variable: "OBJCONT1",
                code: c,
            }),
        }
    }
}

/// GV.DVEST: how the delta-V was coded when DVTOTAL is absent.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DvEstimate {
    /// 0: delta-V was computed (DVTOTAL holds it, or is unknown).
    DeltaVCoded,
    /// 1–5: estimated band (see [`DVEST_BAND_LOWER_KPH`]).
    Band(u8),
    /// 6–8: minor / moderate / severe damage, no speed band.
    DamageOnly,
    Unknown,
}

impl DvEstimate {
    pub fn decode(code: Option<i32>) -> Result<Self, UndefinedCode> {
        match code {
            None => Ok(DvEstimate::Unknown),
            Some(DVEST_CODED) => Ok(DvEstimate::DeltaVCoded),
            Some(c @ 1..=5) => Ok(DvEstimate::Band(c as u8)),
            Some(6..=8) => Ok(DvEstimate::DamageOnly),
            Some(c) => Err(UndefinedCode {
                variable: "DVEST",
                code: c,
            }),
        }
    }

    /// The `occupants.dv_est_band` value (1–5), null when the code is not a band.
    pub fn band(self) -> Option<i32> {
        match self {
            DvEstimate::Band(b) => Some(i32::from(b)),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dof_offsets_reduce_to_the_clock() {
        assert_eq!(
            ClockDirection::decode(Some(72)),
            Ok(ClockDirection::Clock(12))
        );
        assert_eq!(
            ClockDirection::decode(Some(81)),
            Ok(ClockDirection::Clock(1))
        );
        assert_eq!(
            ClockDirection::decode(Some(40)),
            Ok(ClockDirection::NonHorizontal)
        );
        assert_eq!(
            ClockDirection::decode(Some(998)),
            Ok(ClockDirection::NonHorizontal)
        );
        assert!(ClockDirection::decode(Some(15)).is_err());
        assert_eq!(ClockDirection::decode(None), Ok(ClockDirection::Unknown));
    }

    #[test]
    fn mais_seven_and_nine_are_injured_unknown() {
        assert_eq!(Mais::decode(Some(7)).unwrap().output(), Some(7));
        assert_eq!(Mais::decode(Some(9)).unwrap().output(), Some(7));
        assert_eq!(Mais::decode(Some(3)).unwrap().output(), Some(3));
        assert_eq!(Mais::decode(None).unwrap().output(), None);
        assert!(Mais::decode(Some(8)).is_err());
    }

    #[test]
    fn belt_and_bag_sets_cover_their_formats() {
        let mut all: Vec<i32> = MANUSE_BELTED
            .iter()
            .chain(MANUSE_UNBELTED)
            .copied()
            .collect();
        all.sort_unstable();
        assert_eq!(all, MANUSE_CODES);
        let mut all: Vec<i32> = BAGAVAIL_AVAILABLE
            .iter()
            .chain(BAGAVAIL_UNAVAILABLE)
            .copied()
            .collect();
        all.sort_unstable();
        assert_eq!(all, BAGAVAIL_CODES);
        assert!(BeltUse::decode(Some(7), MANUSE_BELTED, MANUSE_UNBELTED).is_err());
    }

    #[test]
    fn dvest_zero_is_coded_not_a_band() {
        assert_eq!(DvEstimate::decode(Some(0)).unwrap().band(), None);
        assert_eq!(DvEstimate::decode(Some(5)).unwrap().band(), Some(5));
        assert_eq!(DvEstimate::decode(Some(7)).unwrap().band(), None);
        assert!(DvEstimate::decode(Some(9)).is_err());
    }
}
