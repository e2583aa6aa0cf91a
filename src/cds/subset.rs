//! The subset environment (`[subset]` in the pipeline file): which crashes, vehicles and
//! occupants are in scope, and how the case variables are classified. Defaults are the
//! project's definition of the paper's subset environment (its sections 2 and 6), built from
//! the code sets of [`super::codebook`].
//!
//! Each rule becomes a Polars expression here; the codebook's typed decoders say the same thing
//! value by value, and the tests hold the two to each other.

use polars::prelude::*;
use serde::{Deserialize, Serialize};

use super::codebook as cb;
use super::CdsError;
use crate::domain::{Label, Mode};

/// Vehicle rules of the subset environment (each a ledger row), in the order they are tried (the first that fails names the exclusion).
/// They exclude the GV row, its VE row and its OA rows.
pub(crate) const VEHICLE_RULES: &[(&str, &str)] = &[
    ("body_type", "GV.BODYTYPE is in neither `car_body_types` nor `ltv_body_types` (or unknown)"),
    ("no_exterior", "the vehicle has no VE row, so its impact is unknown"),
    ("not_frontal", "VE.GAD1 not in `frontal_gad1` or VE.DOF1 mod 20 not in `frontal_clock`"),
    ("vehicle_count", "the case has neither 1 vehicle (single mode) nor 2 (head-on mode), or that mode is not in `modes`"),
    ("not_fixed_object", "single vehicle: VE.OBJCONT1 outside `fixed_object_min`..`fixed_object_max`"),
    ("partner_unusable", "head-on: the other vehicle's GV row is quarantined"),
    ("not_head_on", "head-on: VE.OBJCONT1 is not the other vehicle's VEHNO (`headon_contact_partner`)"),
    ("partner_body_type", "head-on: the other vehicle is neither car nor LTV"),
    ("partner_not_frontal", "head-on: the other vehicle's impact is not frontal (`headon_partner_frontal`)"),
];

/// Occupant rules, tried after the vehicle rules.
pub(crate) const OA_RULES: &[(&str, &str)] = &[
    (
        "seat",
        "OA.SEATPOS is neither `seat_driver` nor `seat_right_front` (or unknown)",
    ),
    ("age", "OA.AGE below `min_age` (unknown age stays)"),
];

/// Subset-environment rules.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SubsetSettings {
    /// Crash modes in scope.
    pub modes: Vec<Mode>,
    /// GV.BODYTYPE codes of passenger cars.
    pub car_body_types: Vec<i32>,
    /// GV.BODYTYPE codes of light trucks and vans (LTVs).
    pub ltv_body_types: Vec<i32>,
    /// VE.GAD1 codes of a frontal impact.
    pub frontal_gad1: Vec<String>,
    /// Clock directions (VE.DOF1 mod 20) of a frontal impact.
    pub frontal_clock: Vec<i32>,
    /// VE.OBJCONT1 range (inclusive) of fixed objects for single-vehicle crashes.
    pub fixed_object_min: i32,
    pub fixed_object_max: i32,
    /// Head-on: the subject's VE.OBJCONT1 must be the other vehicle's VEHNO.
    pub headon_contact_partner: bool,
    /// Head-on: the partner must be frontal too.
    pub headon_partner_frontal: bool,
    /// OA.SEATPOS of the driver and of the right-front passenger.
    pub seat_driver: i32,
    pub seat_right_front: i32,
    /// Occupants younger than this (OA.AGE, years) are out of scope; unknown age stays.
    pub min_age: i32,
    /// OA.MANUSE codes for belted / unbelted; other codes and NA are unknown.
    pub belted_manuse: Vec<i32>,
    pub unbelted_manuse: Vec<i32>,
    /// OA.BAGAVAIL codes for air bag available / not available; NA is unknown.
    pub airbag_available: Vec<i32>,
    pub airbag_unavailable: Vec<i32>,
    /// Table of SAS missing codes per variable (`*_missing` columns); default the embedded
    /// `pipelines/tables/sas_missing.toml` (see `cds::sas::missing`).
    pub sas_missing_file: Option<std::path::PathBuf>,
}

impl Default for SubsetSettings {
    fn default() -> Self {
        SubsetSettings {
            modes: Mode::ALL.to_vec(),
            car_body_types: cb::BODYTYPE_CAR.to_vec(),
            ltv_body_types: cb::BODYTYPE_LTV.to_vec(),
            frontal_gad1: vec!["F".into()],
            frontal_clock: vec![11, 12, 1],
            fixed_object_min: *cb::OBJCONT_FIXED.start(),
            fixed_object_max: *cb::OBJCONT_FIXED.end(),
            headon_contact_partner: true,
            headon_partner_frontal: true,
            seat_driver: cb::SEATPOS_FRONT_LEFT,
            seat_right_front: cb::SEATPOS_FRONT_RIGHT,
            min_age: 13,
            belted_manuse: cb::MANUSE_BELTED.to_vec(),
            unbelted_manuse: cb::MANUSE_UNBELTED.to_vec(),
            airbag_available: cb::BAGAVAIL_AVAILABLE.to_vec(),
            airbag_unavailable: cb::BAGAVAIL_UNAVAILABLE.to_vec(),
            sas_missing_file: None,
        }
    }
}

fn overlap(a: &[i32], b: &[i32]) -> Vec<i32> {
    a.iter().copied().filter(|x| b.contains(x)).collect()
}

impl SubsetSettings {
    /// Reject settings that cannot mean what they say.
    pub(crate) fn validate(&self) -> Result<(), CdsError> {
        let err = |m: String| Err(CdsError::Settings(m));
        if self.modes.is_empty() {
            return err("`modes` is empty: no crash is in scope".into());
        }
        let both = overlap(&self.car_body_types, &self.ltv_body_types);
        if !both.is_empty() {
            return err(format!("BODYTYPE codes {both:?} are both car and LTV"));
        }
        let both = overlap(&self.belted_manuse, &self.unbelted_manuse);
        if !both.is_empty() {
            return err(format!(
                "MANUSE codes {both:?} are both belted and unbelted"
            ));
        }
        let both = overlap(&self.airbag_available, &self.airbag_unavailable);
        if !both.is_empty() {
            return err(format!(
                "BAGAVAIL codes {both:?} are both available and unavailable"
            ));
        }
        for (name, set, codes) in [
            ("belted_manuse", &self.belted_manuse, cb::MANUSE_CODES),
            ("unbelted_manuse", &self.unbelted_manuse, cb::MANUSE_CODES),
            (
                "airbag_available",
                &self.airbag_available,
                cb::BAGAVAIL_CODES,
            ),
            (
                "airbag_unavailable",
                &self.airbag_unavailable,
                cb::BAGAVAIL_CODES,
            ),
        ] {
            if let Some(c) = set.iter().find(|c| !codes.contains(c)) {
                return err(format!("`{name}`: {c} is not a code of the variable"));
            }
        }
        if let Some(c) = self.frontal_clock.iter().find(|c| !(1..=12).contains(*c)) {
            return err(format!(
                "`frontal_clock`: {c} is not a clock direction 1-12"
            ));
        }
        if self.fixed_object_min > self.fixed_object_max {
            return err("`fixed_object_min` is above `fixed_object_max`".into());
        }
        if self.seat_driver == self.seat_right_front {
            return err("`seat_driver` and `seat_right_front` are the same code".into());
        }
        Ok(())
    }

    pub(crate) fn has_mode(&self, m: Mode) -> bool {
        self.modes.contains(&m)
    }
}

/// `e ∈ codes` (false for null).
pub(crate) fn in_codes(e: Expr, codes: &[i32]) -> Expr {
    e.is_in(lit(Series::new("".into(), codes)).implode(true), false)
        .fill_null(lit(false))
}

fn in_text(e: Expr, codes: &[String]) -> Expr {
    let codes: Vec<&str> = codes.iter().map(String::as_str).collect();
    e.is_in(lit(Series::new("".into(), codes)).implode(true), false)
        .fill_null(lit(false))
}

/// Vehicle class label (`car` / `ltv`) from BODYTYPE, null when out of scope or unknown.
pub(crate) fn class_expr(bodytype: Expr, s: &SubsetSettings) -> Expr {
    when(in_codes(bodytype.clone(), &s.car_body_types))
        .then(lit("car"))
        .when(in_codes(bodytype, &s.ltv_body_types))
        .then(lit("ltv"))
        .otherwise(lit(NULL).cast(DataType::String))
}

/// Frontal impact: GAD1 in the frontal set and DOF1 mod 20 in the clock set.
pub(crate) fn frontal_expr(gad1: Expr, dof1: Expr, s: &SubsetSettings) -> Expr {
    let clock = dof1.clone() % lit(cb::DOF_OFFSET_MODULUS);
    let clock_ok = in_codes(clock, &s.frontal_clock)
        .and(dof1.clone().lt(lit(100)))
        .and(dof1.gt_eq(lit(0)))
        .fill_null(lit(false));
    in_text(gad1, &s.frontal_gad1).and(clock_ok)
}

/// Fixed object struck (single-vehicle mode).
pub(crate) fn fixed_object_expr(objcont1: Expr, s: &SubsetSettings) -> Expr {
    objcont1
        .clone()
        .gt_eq(lit(s.fixed_object_min))
        .and(objcont1.lt_eq(lit(s.fixed_object_max)))
        .fill_null(lit(false))
}

/// Seat label from SEATPOS, null for any other seat.
pub(crate) fn seat_expr(seatpos: Expr, s: &SubsetSettings) -> Expr {
    when(seatpos.clone().eq(lit(s.seat_driver)).fill_null(lit(false)))
        .then(lit("driver"))
        .when(seatpos.eq(lit(s.seat_right_front)).fill_null(lit(false)))
        .then(lit("right_front"))
        .otherwise(lit(NULL).cast(DataType::String))
}

/// Belt label from MANUSE, null for unknown.
pub(crate) fn belt_expr(manuse: Expr, s: &SubsetSettings) -> Expr {
    when(in_codes(manuse.clone(), &s.belted_manuse))
        .then(lit("belted"))
        .when(in_codes(manuse, &s.unbelted_manuse))
        .then(lit("unbelted"))
        .otherwise(lit(NULL).cast(DataType::String))
}

/// Air bag label from BAGAVAIL, null for unknown.
pub(crate) fn airbag_expr(bagavail: Expr, s: &SubsetSettings) -> Expr {
    when(in_codes(bagavail.clone(), &s.airbag_available))
        .then(lit("available"))
        .when(in_codes(bagavail, &s.airbag_unavailable))
        .then(lit("unavailable"))
        .otherwise(lit(NULL).cast(DataType::String))
}

/// Sex label from SEX.
pub(crate) fn sex_expr(sex: Expr) -> Expr {
    let female: Vec<i32> = cb::SEX_CODES
        .iter()
        .copied()
        .filter(|c| *c != cb::SEX_MALE)
        .collect();
    when(sex.clone().eq(lit(cb::SEX_MALE)).fill_null(lit(false)))
        .then(lit("male"))
        .when(in_codes(sex, &female))
        .then(lit("female"))
        .otherwise(lit(NULL).cast(DataType::String))
}

/// `occupants.mais`: 0–6, 7 for injured-unknown-severity (codes 7 and 9), null unknown.
pub(crate) fn mais_expr(mais: Expr) -> Expr {
    when(mais.clone().lt_eq(lit(6)).and(mais.clone().gt_eq(lit(0))))
        .then(mais.clone())
        .when(in_codes(mais, &[7, 9]))
        .then(lit(cb::MAIS_INJURED_UNKNOWN))
        .otherwise(lit(NULL).cast(DataType::Int32))
}

/// `occupants.fatal`: OA.DEATH 1–95 true, 0 false, null otherwise (96 ruled disease, 99
/// unknown, not collected).
pub(crate) fn fatal_expr(death: Expr) -> Expr {
    when(death.clone().eq(lit(cb::DEATH_NOT_FATAL)))
        .then(lit(false))
        .when(
            death
                .clone()
                .gt_eq(lit(*cb::DEATH_FATAL.start()))
                .and(death.lt_eq(lit(*cb::DEATH_FATAL.end()))),
        )
        .then(lit(true))
        .otherwise(lit(NULL).cast(DataType::Boolean))
}

/// `occupants.crush_extent`: VE.EXTENT1, the CDC extent zone 1–9 of the highest-severity impact
/// (how deep the crush reaches), null otherwise (no CDC, unknown).
pub(crate) fn extent_expr(extent: Expr) -> Expr {
    when(
        extent
            .clone()
            .gt_eq(lit(*cb::EXTENT_ZONES.start()))
            .and(extent.clone().lt_eq(lit(*cb::EXTENT_ZONES.end()))),
    )
    .then(extent)
    .otherwise(lit(NULL).cast(DataType::Int32))
}

/// `occupants.dv_est_band`: DVEST 1–5, null otherwise.
pub(crate) fn dv_band_expr(dvest: Expr) -> Expr {
    when(dvest.clone().gt_eq(lit(1)).and(dvest.clone().lt_eq(lit(5))))
        .then(dvest)
        .otherwise(lit(NULL).cast(DataType::Int32))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cds::codebook::*;

    fn eval(codes: &[Option<i32>], e: Expr) -> Vec<Option<String>> {
        let df = df!("x" => codes).unwrap();
        let out = df
            .lazy()
            .select([e.cast(DataType::String).alias("y")])
            .collect()
            .unwrap();
        out.column("y")
            .unwrap()
            .str()
            .unwrap()
            .iter()
            .map(|v| v.map(str::to_string))
            .collect()
    }

    #[test]
    fn death_codes_decode_to_fatal() {
        let zones = eval(
            &[Some(0), Some(1), Some(9), Some(10), None],
            extent_expr(col("x")),
        );
        assert_eq!(
            zones,
            [None, Some("1".into()), Some("9".into()), None, None]
        );
        let codes = [
            Some(0),
            Some(1),
            Some(60),
            Some(95),
            Some(96),
            Some(99),
            None,
        ];
        let got = eval(&codes, fatal_expr(col("x")));
        let want = ["false", "true", "true", "true"].map(|s| Some(s.to_string()));
        assert_eq!(&got[..4], &want);
        assert_eq!(&got[4..], &[None, None, None]);
    }

    fn codes() -> Vec<Option<i32>> {
        std::iter::once(None)
            .chain((-3..=100).map(Some))
            .chain([Some(998)])
            .collect()
    }

    #[test]
    fn expressions_agree_with_the_typed_decoders() {
        let s = SubsetSettings::default();
        let cs = codes();
        let class = eval(&cs, class_expr(col("x"), &s));
        let seat = eval(&cs, seat_expr(col("x"), &s));
        let belt = eval(&cs, belt_expr(col("x"), &s));
        let bag = eval(&cs, airbag_expr(col("x"), &s));
        let mais = eval(&cs, mais_expr(col("x")));
        let sex = eval(&cs, sex_expr(col("x")));
        let band = eval(&cs, dv_band_expr(col("x")));
        let fixed = eval(&cs, fixed_object_expr(col("x"), &s));
        for (i, &c) in cs.iter().enumerate() {
            let want = match BodyClass::decode(c, &s.car_body_types, &s.ltv_body_types) {
                BodyClass::Car => Some("car"),
                BodyClass::Ltv => Some("ltv"),
                _ => None,
            };
            assert_eq!(class[i].as_deref(), want, "BODYTYPE {c:?}");
            let want = match SeatPosition::decode(c, s.seat_driver, s.seat_right_front) {
                SeatPosition::Driver => Some("driver"),
                SeatPosition::RightFront => Some("right_front"),
                _ => None,
            };
            assert_eq!(seat[i].as_deref(), want, "SEATPOS {c:?}");
            if let Ok(b) = BeltUse::decode(c, &s.belted_manuse, &s.unbelted_manuse) {
                let want = match b {
                    BeltUse::Belted => Some("belted"),
                    BeltUse::Unbelted => Some("unbelted"),
                    _ => None,
                };
                assert_eq!(belt[i].as_deref(), want, "MANUSE {c:?}");
            }
            if let Ok(b) = BagAvailability::decode(c, &s.airbag_available, &s.airbag_unavailable) {
                let want = match b {
                    BagAvailability::Available => Some("available"),
                    BagAvailability::Unavailable => Some("unavailable"),
                    _ => None,
                };
                assert_eq!(bag[i].as_deref(), want, "BAGAVAIL {c:?}");
            }
            if let Ok(m) = Mais::decode(c) {
                assert_eq!(
                    mais[i].clone(),
                    m.output().map(|v| v.to_string()),
                    "MAIS {c:?}"
                );
            }
            if let Ok(x) = Sex::decode(c) {
                let want = match x {
                    Sex::Male => Some("male"),
                    Sex::Female => Some("female"),
                    Sex::Unknown => None,
                };
                assert_eq!(sex[i].as_deref(), want, "SEX {c:?}");
            }
            if let Ok(d) = DvEstimate::decode(c) {
                assert_eq!(
                    band[i].clone(),
                    d.band().map(|v| v.to_string()),
                    "DVEST {c:?}"
                );
            }
            if let Ok(o) = ObjectContacted::decode(c) {
                let want = matches!(o, ObjectContacted::FixedObject(_));
                assert_eq!(
                    fixed[i].as_deref(),
                    Some(if want { "true" } else { "false" })
                );
            }
        }
    }

    #[test]
    fn frontal_expression_agrees_with_the_decoders() {
        let s = SubsetSettings::default();
        let cs = codes();
        for gad in ["F", "L", "9"] {
            let df = df!("d" => &cs).unwrap();
            let out = df
                .lazy()
                .select([frontal_expr(lit(gad), col("d"), &s).alias("f")])
                .collect()
                .unwrap();
            let got: Vec<Option<bool>> = out.column("f").unwrap().bool().unwrap().iter().collect();
            for (i, &c) in cs.iter().enumerate() {
                let want = DamageArea::decode(Some(gad)) == Ok(DamageArea::Front)
                    && matches!(
                        ClockDirection::decode(c),
                        Ok(ClockDirection::Clock(h)) if s.frontal_clock.contains(&i32::from(h))
                    );
                assert_eq!(got[i], Some(want), "GAD1 {gad} DOF1 {c:?}");
            }
        }
    }

    #[test]
    fn settings_validation_names_the_problem() {
        let s = SubsetSettings {
            ltv_body_types: vec![4, 14],
            ..SubsetSettings::default()
        };
        let e = s.validate().unwrap_err().to_string();
        assert!(e.contains("[4]") && e.contains("car and LTV"), "{e}");
        let s = SubsetSettings {
            belted_manuse: vec![7],
            ..SubsetSettings::default()
        };
        assert!(s.validate().is_err());
        SubsetSettings::default().validate().unwrap();
    }
}
