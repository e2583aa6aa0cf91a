//! Calibration of the surrogate to the published dummy responses (the sources of each band are
//! in the calibration table) and the plausibility table that reports surrogate against target
//! for every check (the bands below as this project reads them; the exact ones are in the
//! calibration table):
//!
//! - 56 km/h car barrier, belted 50th male driver with air bag: HIC36 660–690 (MY1996–97 NCAP),
//!   chest about 50 g, deflection 25–45 mm;
//! - the same without air bag: HIC36 950–1100, chest about 52 g (MY1987–89 NCAP); the right
//!   front passenger's NCAP averages likewise;
//! - 5th female chest g 20–25 % above the 50th male's (belted, 48 km/h);
//! - unbelted without air bag at 48 km/h: HIC36 above 1000; unbelted with air bag at 48 km/h:
//!   within FMVSS 208's injury criteria, which the air-bag cars of the time were certified to;
//! - belt and air bag each lower HIC and chest g at 56 km/h, and lower P(AIS 3+) at every speed
//!   of the ladder 24–56 km/h; responses rise with crash severity.
//!
//! The point targets' bands, and the knobs calibration moves with their ranges, are data:
//! `pipelines/tables/occupant_calibration.toml` ([`CalibrationTable`]; [`KNOBS`] lists every
//! parameter that may be a knob). [`calibrate`] tunes the table's knobs inside their ranges by
//! Nelder–Mead on logit coordinates, minimising the squared log distance of each point check
//! from its band (zero well inside it) and a penalty for every failed ordering check.

use argmin::core::{CostFunction, Error as ArgminError, Executor};
use argmin::solver::neldermead::NelderMead;
use serde::Serialize;

use super::params::SurrogateParams;
use super::surrogate::{CompartmentPulse, Model, OccupantConfig, Response};
use super::OccupantError;
use crate::domain::{Airbag, Belt, Seat, Size, VehicleClass};
use crate::dummy::DummyTable;

/// The compartment pulses the checks run on (car rigid barrier).
#[derive(Debug, Clone)]
pub struct CalibrationPulses {
    pub barrier_56: CompartmentPulse,
    pub barrier_48: CompartmentPulse,
    /// Lower-severity pulses for the rising-with-severity check, mildest first.
    pub severity: Vec<(f64, CompartmentPulse)>,
}

/// One row of the surrogate-vs-target table.
#[derive(Debug, Clone, Serialize)]
pub struct Check {
    pub check: String,
    pub condition: String,
    pub surrogate: f64,
    pub target_low: f64,
    pub target_high: f64,
    pub source: String,
    pub pass: bool,
    /// A miss the calibration table declares it cannot close, with the reason (`known_miss` of
    /// the target's band): reported as such, never counted as met.
    pub known_miss: Option<String>,
    /// What calibration grades: the surrogate value, except for a chest deflection capped at
    /// the chest's depth, where it is the uncapped load over the stiffness, so the search
    /// still sees which way is down.
    #[serde(skip)]
    pub graded: f64,
}

fn cfg(size: Size, belt: Belt, airbag: Airbag) -> OccupantConfig {
    seat_cfg(Seat::Driver, size, belt, airbag)
}

fn seat_cfg(seat: Seat, size: Size, belt: Belt, airbag: Airbag) -> OccupantConfig {
    OccupantConfig {
        vehicle: VehicleClass::Car,
        size,
        seat,
        belt,
        airbag,
    }
}

fn sim(
    p: &SurrogateParams,
    d: &DummyTable,
    c: OccupantConfig,
    pulse: &CompartmentPulse,
) -> Result<Response, OccupantError> {
    Model::new(p, d.get(c.size), &c).run(pulse)
}

/// One occupant's runs on one pulse, in the four restraint states.
struct Restraints {
    belted_bag: Response,
    belted_nobag: Response,
    unbelted_bag: Response,
    unbelted_nobag: Response,
}

/// Every plausibility check with the given parameters, against the shipped bands.
pub fn checks(
    p: &SurrogateParams,
    d: &DummyTable,
    pulses: &CalibrationPulses,
) -> Result<Vec<Check>, OccupantError> {
    checks_against(p, d, pulses, CalibrationTable::embedded())
}

/// Every plausibility check with the given parameters, against the bands of `table`.
pub fn checks_against(
    p: &SurrogateParams,
    d: &DummyTable,
    pulses: &CalibrationPulses,
    table: &CalibrationTable,
) -> Result<Vec<Check>, OccupantError> {
    use Airbag::{Available as Bag, Unavailable as NoBag};
    use Belt::{Belted, Unbelted};
    // The 50th male driver in all four restraint states on every pulse of the severity ladder
    // (24, 32, 40, 48, 56 km/h): the 48 and 56 km/h point checks and the ordering checks read
    // these runs, so each is simulated once.
    let ladder: Vec<&CompartmentPulse> = pulses
        .severity
        .iter()
        .map(|(_, pulse)| pulse)
        .chain([&pulses.barrier_48, &pulses.barrier_56])
        .collect();
    let mut runs = Vec::with_capacity(ladder.len());
    for pulse in &ladder {
        let run = |belt, bag| sim(p, d, cfg(Size::M50, belt, bag), pulse);
        runs.push(Restraints {
            belted_bag: run(Belted, Bag)?,
            belted_nobag: run(Belted, NoBag)?,
            unbelted_bag: run(Unbelted, Bag)?,
            unbelted_nobag: run(Unbelted, NoBag)?,
        });
    }
    // The every-speed ordering checks stand for the field, whose crashes start after the
    // parameter table's pre-crash braking: with one, the ladder is run again from there (the
    // point checks are barrier tests and keep the runs from rest).
    let field_runs = match &p.precrash {
        None => None,
        Some(braking) => {
            let models: Vec<Model> = [
                (Belted, Bag),
                (Belted, NoBag),
                (Unbelted, Bag),
                (Unbelted, NoBag),
            ]
            .iter()
            .map(|&(belt, bag)| {
                let c = cfg(Size::M50, belt, bag);
                Model::new(p, d.get(c.size), &c).after_precrash(braking)
            })
            .collect();
            let mut out = Vec::with_capacity(ladder.len());
            for pulse in &ladder {
                out.push(Restraints {
                    belted_bag: models[0].run(pulse)?,
                    belted_nobag: models[1].run(pulse)?,
                    unbelted_bag: models[2].run(pulse)?,
                    unbelted_nobag: models[3].run(pulse)?,
                });
            }
            Some(out)
        }
    };
    let (at48, at56) = (&runs[runs.len() - 2], &runs[runs.len() - 1]);
    let (bb, bn, ub, un) = (
        &at56.belted_bag,
        &at56.belted_nobag,
        &at56.unbelted_bag,
        &at56.unbelted_nobag,
    );
    let (m48, ub48, un48) = (&at48.belted_bag, &at48.unbelted_bag, &at48.unbelted_nobag);
    let f48 = sim(p, d, cfg(Size::F05, Belted, Bag), &pulses.barrier_48)?;
    let pb = sim(
        p,
        d,
        seat_cfg(Seat::RightFront, Size::M50, Belted, Bag),
        &pulses.barrier_56,
    )?;
    let pn = sim(
        p,
        d,
        seat_cfg(Seat::RightFront, Size::M50, Belted, NoBag),
        &pulses.barrier_56,
    )?;

    let row = |check: &str, condition: &str, v: f64, lo: f64, hi: f64, source: &str| Check {
        check: check.into(),
        condition: condition.into(),
        surrogate: v,
        target_low: lo,
        target_high: hi,
        source: source.into(),
        pass: v >= lo && v <= hi,
        known_miss: None,
        graded: v,
    };
    // a point check: its band and source from the calibration table
    let point = |check: &str, condition: &str, v: f64, id: &str| {
        let b = table.target(id)?;
        Ok::<_, OccupantError>(Check {
            known_miss: b.known_miss.clone(),
            ..row(check, condition, v, b.low, b.high, &b.source)
        })
    };
    let c56 = "car barrier 56 km/h, m50 driver";
    let p56 = "car barrier 56 km/h, m50 right front";
    let mut out = vec![
        point(
            "hic36",
            &format!("{c56}, belted, air bag"),
            bb.hic36.value,
            "driver_bag_hic36",
        )?,
        point(
            "chest_g",
            &format!("{c56}, belted, air bag"),
            bb.chest_g,
            "driver_bag_chest_g",
        )?,
        graded(
            point(
                "chest_d_mm",
                &format!("{c56}, belted, air bag"),
                bb.chest_d_mm,
                "driver_bag_chest_d_mm",
            )?,
            bb,
            p,
        ),
        point(
            "hic36",
            &format!("{c56}, belted, no air bag"),
            bn.hic36.value,
            "driver_nobag_hic36",
        )?,
        point(
            "chest_g",
            &format!("{c56}, belted, no air bag"),
            bn.chest_g,
            "driver_nobag_chest_g",
        )?,
        point(
            "hic36",
            &format!("{p56}, belted, air bag"),
            pb.hic36.value,
            "passenger_bag_hic36",
        )?,
        point(
            "chest_g",
            &format!("{p56}, belted, air bag"),
            pb.chest_g,
            "passenger_bag_chest_g",
        )?,
        point(
            "hic36",
            &format!("{p56}, belted, no air bag"),
            pn.hic36.value,
            "passenger_nobag_hic36",
        )?,
        point(
            "chest_g",
            &format!("{p56}, belted, no air bag"),
            pn.chest_g,
            "passenger_nobag_chest_g",
        )?,
        point(
            "chest_g ratio f05/m50",
            "car barrier 48 km/h, driver, belted, air bag",
            f48.chest_g / m48.chest_g,
            "f05_m50_chest_g_ratio",
        )?,
        point(
            "hic36",
            "car barrier 48 km/h, m50 driver, unbelted, no air bag",
            un48.hic36.value,
            "unbelted_48_hic36",
        )?,
        point(
            "hic36",
            "car barrier 48 km/h, m50 driver, unbelted, air bag",
            ub48.hic36.value,
            "fmvss208_unbelted_bag_hic36",
        )?,
        point(
            "chest_g",
            "car barrier 48 km/h, m50 driver, unbelted, air bag",
            ub48.chest_g,
            "fmvss208_unbelted_bag_chest_g",
        )?,
        graded(
            point(
                "chest_d_mm",
                "car barrier 48 km/h, m50 driver, unbelted, air bag",
                ub48.chest_d_mm,
                "fmvss208_unbelted_bag_chest_d_mm",
            )?,
            ub48,
            p,
        ),
        row(
            "air bag lowers hic36 (ratio)",
            &format!("{c56}, belted"),
            bb.hic36.value / bn.hic36.value,
            0.0,
            1.0,
            "field effectiveness [V]",
        ),
        row(
            "air bag lowers chest_g (ratio)",
            &format!("{c56}, belted"),
            bb.chest_g / bn.chest_g,
            0.0,
            1.0,
            "field effectiveness [V]",
        ),
        row(
            "air bag lowers hic36 (ratio)",
            &format!("{c56}, unbelted"),
            ub.hic36.value / un.hic36.value,
            0.0,
            1.0,
            "field effectiveness [V]",
        ),
        row(
            "air bag lowers hic36 (ratio)",
            &format!("{p56}, belted"),
            pb.hic36.value / pn.hic36.value,
            0.0,
            1.0,
            "field effectiveness [V]",
        ),
        row(
            "belt lowers hic36 (ratio)",
            &format!("{c56}, no air bag"),
            bn.hic36.value / un.hic36.value,
            0.0,
            1.0,
            "field effectiveness [V]",
        ),
        row(
            "belt lowers hic36 (ratio)",
            &format!("{c56}, air bag"),
            bb.hic36.value / ub.hic36.value,
            0.0,
            1.0,
            "field effectiveness [V]",
        ),
        row(
            "belt lowers chest_g (ratio)",
            &format!("{c56}, no air bag"),
            bn.chest_g / un.chest_g,
            0.0,
            1.0,
            "field effectiveness [V]",
        ),
        row(
            "belt lowers chest_g (ratio)",
            &format!("{c56}, air bag"),
            bb.chest_g / ub.chest_g,
            0.0,
            1.0,
            "field effectiveness [V]",
        ),
    ];
    // Severity: every response of the belted, bagged m50 driver rises from pulse to pulse; and
    // at every speed the belt, and for the unbelted the air bag, lowers the risk of AIS 3+ (the
    // larger of head and chest, through the shipped risk curves): field effectiveness holds over
    // the whole crash population, not only at the NCAP speed, and most field exposure lies
    // well below it.
    let risk = injury_model()?;
    let p3 = |r: &Response| -> Result<f64, OccupantError> {
        let h = risk
            .case(
                Size::M50,
                None,
                r.hic15.value,
                r.hic36.value,
                r.chest_g,
                r.chest_d_mm,
                r.femur_kn,
            )
            .map_err(|e| OccupantError::Calibration(e.to_string()))?;
        let at_least_3 = |v: &[f64]| v[3..].iter().sum::<f64>();
        Ok(at_least_3(&h.head).max(at_least_3(&h.chest)))
    };
    // the largest ratio over the speeds: belted/unbelted with and without bag, bag/no bag
    // unbelted. Only the 50th male driver, the NCAP dummy: other sizes and the right front seat
    // do not keep the order at low speeds (docs/models.md, "Occupant and injury models": the unbelted
    // passenger without air bag strikes nothing at 24 km/h, the belted chest reads high there).
    let (mut belt_bag, mut belt_nobag, mut bag_unbelted) = (0.0f64, 0.0f64, 0.0f64);
    for r in field_runs.as_ref().unwrap_or(&runs) {
        let (pr, prn) = (p3(&r.belted_bag)?, p3(&r.belted_nobag)?);
        let (pu, pun) = (p3(&r.unbelted_bag)?, p3(&r.unbelted_nobag)?);
        belt_bag = belt_bag.max(pr / pu.max(1e-12));
        belt_nobag = belt_nobag.max(prn / pun.max(1e-12));
        bag_unbelted = bag_unbelted.max(pu / pun.max(1e-12));
    }
    let rising = runs.windows(2).all(|w| {
        let (q, r) = (&w[0].belted_bag, &w[1].belted_bag);
        r.hic36.value > q.hic36.value && r.chest_g > q.chest_g && r.chest_d_mm > q.chest_d_mm
    });
    let speeds = if p.precrash.is_some() {
        "car barrier 24-56 km/h after pre-crash braking, m50 driver"
    } else {
        "car barrier 24-56 km/h, m50 driver"
    };
    out.extend([
        row(
            "belt lowers P(AIS 3+) at every speed (largest ratio)",
            &format!("{speeds}, air bag"),
            belt_bag,
            0.0,
            1.0,
            "field effectiveness [V]",
        ),
        row(
            "belt lowers P(AIS 3+) at every speed (largest ratio)",
            &format!("{speeds}, no air bag"),
            belt_nobag,
            0.0,
            1.0,
            "field effectiveness [V]",
        ),
        row(
            "air bag lowers P(AIS 3+) at every speed (largest ratio)",
            &format!("{speeds}, unbelted"),
            bag_unbelted,
            0.0,
            1.0,
            "field effectiveness [V]",
        ),
        row(
            "responses rise with speed (1 = yes)",
            "car barrier, m50 driver, belted, air bag",
            if rising { 1.0 } else { 0.0 },
            1.0,
            1.0,
            "issue 7 plausibility",
        ),
    ]);
    Ok(out)
}

/// The shipped risk curves and harm weights (the pipeline's defaults), loaded once: the
/// severity-wide ordering checks read P(AIS 3+) through them.
fn injury_model() -> Result<&'static crate::injury::HarmModel, OccupantError> {
    static MODEL: std::sync::OnceLock<Result<crate::injury::HarmModel, String>> =
        std::sync::OnceLock::new();
    MODEL
        .get_or_init(|| {
            crate::injury::HarmModel::load(&crate::injury::InjurySettings::default())
                .map_err(|e| e.to_string())
        })
        .as_ref()
        .map_err(|e| OccupantError::Calibration(format!("risk curves: {e}")))
}

/// A 50th male's deflection check, graded on the uncapped deflection.
fn graded(mut c: Check, r: &Response, p: &SurrogateParams) -> Check {
    c.graded = 1000.0 * r.chest_load_n / p.chest.stiffness.m50;
    c
}

/// A parameter calibration may move: its dotted path in the parameter file and its accessor.
/// Its range (the reference range of occupant-surrogate.md where there is one) is data, in the
/// calibration table's `[knobs]`.
pub struct KnobAccess {
    pub path: &'static str,
    pub get: fn(&mut SurrogateParams) -> &mut f64,
}

/// A knob with the range calibration holds it to.
pub struct Knob {
    pub path: &'static str,
    pub get: fn(&mut SurrogateParams) -> &mut f64,
    pub low: f64,
    pub high: f64,
}

/// A knob from its field path: the dotted path in the parameter file is the same path, so it is
/// written once.
macro_rules! knob {
    ($first:ident $(. $rest:ident)+) => {
        KnobAccess {
            path: concat!(stringify!($first) $(, ".", stringify!($rest))+),
            get: |p| &mut p.$first $(. $rest)+,
        }
    };
}

/// The knobs, in calibration order.
pub const KNOBS: &[KnobAccess] = &[
    knob!(belt.stiffness),
    knob!(belt.slack_m),
    knob!(belt.damping),
    knob!(neck.stiffness),
    knob!(neck.travel_m),
    knob!(neck.stop_stiffness),
    knob!(neck.damping),
    knob!(chest.belt_share),
    knob!(chest.bag_share),
    knob!(chest.structure_share),
    knob!(spine.stiffness),
    knob!(spine.flexion_stiffness),
    knob!(spine.flexion_travel_m),
    knob!(spine.seat_friction),
    knob!(seat.driver.bag_head_stiffness),
    knob!(seat.driver.bag_torso_plateau_n),
    knob!(seat.driver.head_plateau_n),
    knob!(seat.driver.head_gap_m),
    knob!(seat.driver.torso_plateau_n),
    knob!(seat.driver.torso_stroke_m),
    knob!(seat.driver.torso_gap_m),
    knob!(seat.driver.bag_head_plateau_n),
    knob!(seat.driver.bag_head_gap_m),
    knob!(seat.driver.bag_residual_m),
    knob!(seat.right_front.bag_residual_m),
    knob!(seat.right_front.bag_head_stiffness),
    knob!(seat.right_front.bag_torso_plateau_n),
    knob!(seat.right_front.head_plateau_n),
    knob!(seat.right_front.bag_head_plateau_n),
    knob!(seat.right_front.bag_head_gap_m),
    knob!(seat.right_front.head_gap_m),
    knob!(size_gap_scale.f05),
    knob!(chest.stiffness.f05),
    knob!(chest.stiffness.m50),
    knob!(belt.lap_stiffness),
    knob!(knee.gap_m),
    knob!(knee.plateau_n),
    knob!(airbag.inflate_s),
    knob!(seat.driver.bag_torso_stiffness),
    knob!(seat.right_front.bag_torso_stiffness),
    knob!(seat.right_front.bag_torso_gap_m),
];

/// The knobs `table` gives a range, in [`KNOBS`] order: calibration moves those and leaves
/// every other parameter at its value in the parameter table. A range for a parameter that is
/// not in [`KNOBS`] is an error.
pub fn knobs(table: &CalibrationTable) -> Result<Vec<Knob>, OccupantError> {
    if let Some(extra) = table
        .knobs
        .keys()
        .find(|k| !KNOBS.iter().any(|a| a.path == k.as_str()))
    {
        return Err(OccupantError::Calibration(format!(
            "range for `{extra}`, which is not a knob (occupant::calibrate::KNOBS)"
        )));
    }
    Ok(KNOBS
        .iter()
        .filter_map(|a| {
            table.knobs.get(a.path).map(|r| Knob {
                path: a.path,
                get: a.get,
                low: r.low,
                high: r.high,
            })
        })
        .collect())
}

/// Where the calibration table is embedded from.
pub const CALIBRATION_PATH: &str = "pipelines/tables/occupant_calibration.toml";
const CALIBRATION: &str = include_str!("../../pipelines/tables/occupant_calibration.toml");

/// A point check's band and its source.
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Band {
    pub low: f64,
    pub high: f64,
    pub source: String,
    /// Set when the surrogate is known not to meet the band, with the reason.
    #[serde(default)]
    pub known_miss: Option<String>,
}

/// A knob's range and its basis.
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Range {
    pub low: f64,
    pub high: f64,
    pub basis: String,
}

/// `occupant_calibration.toml`: point-check bands by id and knob ranges by parameter path.
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrationTable {
    pub targets: std::collections::BTreeMap<String, Band>,
    pub knobs: std::collections::BTreeMap<String, Range>,
}

impl CalibrationTable {
    pub fn parse(text: &str, path: &str) -> Result<Self, OccupantError> {
        let t: CalibrationTable = toml::from_str(text).map_err(|e| OccupantError::Table {
            path: path.to_string(),
            message: e.to_string(),
        })?;
        let bad = t
            .targets
            .iter()
            .map(|(k, b)| (k, b.low, b.high))
            .chain(t.knobs.iter().map(|(k, r)| (k, r.low, r.high)))
            .find(|(_, lo, hi)| lo.partial_cmp(hi) != Some(std::cmp::Ordering::Less));
        if let Some((k, lo, hi)) = bad {
            return Err(OccupantError::Table {
                path: path.to_string(),
                message: format!("`{k}`: need low < high, got {lo} and {hi}"),
            });
        }
        Ok(t)
    }

    /// The shipped table, parsed once (the calibration loop reads it at every evaluation).
    pub fn embedded() -> &'static Self {
        static TABLE: std::sync::OnceLock<CalibrationTable> = std::sync::OnceLock::new();
        // Checked by a unit test: the shipped table is valid.
        TABLE.get_or_init(|| {
            Self::parse(CALIBRATION, CALIBRATION_PATH).expect("embedded occupant_calibration.toml")
        })
    }

    /// The band of point check `id`.
    pub fn target(&self, id: &str) -> Result<&Band, OccupantError> {
        self.targets.get(id).ok_or_else(|| {
            OccupantError::Calibration(format!("{CALIBRATION_PATH}: no target `{id}`"))
        })
    }
}

fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

/// The unconstrained coordinate of a value inside a knob's range.
fn logit(k: &Knob, v: f64) -> f64 {
    let u = ((v - k.low) / (k.high - k.low)).clamp(1e-4, 1.0 - 1e-4);
    (u / (1.0 - u)).ln()
}

fn with_coordinates(knobs: &[Knob], base: &SurrogateParams, x: &[f64]) -> SurrogateParams {
    let mut p = base.clone();
    for (k, xi) in knobs.iter().zip(x) {
        *(k.get)(&mut p) = k.low + (k.high - k.low) * sigmoid(*xi);
    }
    p
}

/// The value in `p` of each of `knobs`.
pub fn knob_values(p: &SurrogateParams, knobs: &[Knob]) -> Vec<(&'static str, f64)> {
    let mut q = p.clone();
    knobs.iter().map(|k| (k.path, *(k.get)(&mut q))).collect()
}

/// The squared log distance of a point check from the inner part of its band (zero inside
/// it); for a failed ordering check a step plus a slope in its ratio.
fn check_cost(r: &Check) -> f64 {
    if r.check.contains("rise") {
        return if r.pass { 0.0 } else { 0.5 };
    }
    if r.check.contains("lowers") {
        // a ratio that must stay below 1: a step plus a slope toward it, so the search sees
        // which way to go
        let e = r.surrogate.max(1e-9).ln().max(0.0);
        return if r.pass { 0.0 } else { 0.2 + 4.0 * e * e };
    }
    // Point checks: zero cost inside the inner part of the band (2 % of its width in from each
    // edge, so a calibrated value does not sit exactly on an edge), the squared log distance to
    // that inner band outside it. Pulling every value to its band's centre would trade one
    // band's miss for another's centring.
    let (lo, hi) = if !r.target_high.is_finite() {
        (1.05 * r.target_low, f64::INFINITY)
    } else if r.target_low <= 0.0 {
        // an upper limit (a regulation's): 5 % below it
        (0.0, 0.95 * r.target_high)
    } else {
        let m = 0.02 * (r.target_high - r.target_low);
        (r.target_low + m, r.target_high - m)
    };
    let v = r.graded.max(1e-9);
    let e = if v < lo {
        (v / lo).ln()
    } else if v > hi {
        (v / hi).ln()
    } else {
        0.0
    };
    e * e
}

struct Objective<'a> {
    knobs: &'a [Knob],
    table: &'a CalibrationTable,
    base: &'a SurrogateParams,
    dummies: &'a DummyTable,
    pulses: &'a CalibrationPulses,
}

impl CostFunction for Objective<'_> {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, x: &Self::Param) -> Result<f64, ArgminError> {
        let p = with_coordinates(self.knobs, self.base, x);
        let Ok(c) = checks_against(&p, self.dummies, self.pulses, self.table) else {
            return Ok(1e6);
        };
        Ok(c.iter().map(check_cost).sum())
    }
}

/// Tune the knobs `table` gives a range (see [`knobs`]) inside those ranges from `base` by
/// Nelder–Mead on logit coordinates; returns the calibrated parameters and the final cost.
pub fn calibrate(
    base: &SurrogateParams,
    dummies: &DummyTable,
    pulses: &CalibrationPulses,
    table: &CalibrationTable,
    max_iters: u64,
) -> Result<(SurrogateParams, f64), OccupantError> {
    let knobs = knobs(table)?;
    let mut q = base.clone();
    let x0: Vec<f64> = knobs.iter().map(|k| logit(k, *(k.get)(&mut q))).collect();
    let mut simplex = vec![x0.clone()];
    for i in 0..x0.len() {
        let mut v = x0.clone();
        v[i] += if v[i] > 0.0 { -0.6 } else { 0.6 };
        simplex.push(v);
    }
    let solver = NelderMead::new(simplex)
        .with_sd_tolerance(1e-7)
        .map_err(|e| OccupantError::Calibration(e.to_string()))?;
    let problem = Objective {
        knobs: &knobs,
        table,
        base,
        dummies,
        pulses,
    };
    let res = Executor::new(problem, solver)
        .configure(|s| s.max_iters(max_iters))
        .run()
        .map_err(|e| OccupantError::Calibration(e.to_string()))?;
    let best = res
        .state
        .best_param
        .clone()
        .ok_or_else(|| OccupantError::Calibration("no best parameter".into()))?;
    Ok((with_coordinates(&knobs, base, &best), res.state.best_cost))
}

/// `text` (a parameter file) with the value of each `section.key` replaced, comments and
/// layout kept. Errors when a key is not found once.
pub fn rewrite_values(text: &str, values: &[(&str, f64)]) -> Result<String, OccupantError> {
    let mut found = vec![0usize; values.len()];
    let mut section = String::new();
    let mut out = String::with_capacity(text.len());
    for line in text.split_inclusive('\n') {
        let trimmed = line.trim_start();
        if let Some(rest) = trimmed.strip_prefix('[') {
            section = rest.split(']').next().unwrap_or("").trim().to_string();
            out.push_str(line);
            continue;
        }
        let key = trimmed.split('=').next().unwrap_or("").trim();
        let hit = values.iter().position(|(path, _)| {
            path.rsplit_once('.')
                .is_some_and(|(s, k)| s == section && k == key)
        });
        match (hit, line.find('=')) {
            (Some(i), Some(eq)) => {
                found[i] += 1;
                let after = &line[eq + 1..];
                let comment = after.find('#').map(|c| &after[c..]).unwrap_or("");
                let newline = if line.ends_with('\n') { "\n" } else { "" };
                let value = format!("{:.4e}", values[i].1);
                let body = format!("{} {value}", &line[..=eq]);
                if comment.is_empty() {
                    out.push_str(&body);
                    out.push_str(newline);
                } else {
                    let pad = 26usize.saturating_sub(body.chars().count()).max(1);
                    out.push_str(&format!(
                        "{body}{}{}{newline}",
                        " ".repeat(pad),
                        comment.trim_end()
                    ));
                }
            }
            _ => out.push_str(line),
        }
    }
    if let Some(i) = found.iter().position(|n| *n != 1) {
        return Err(OccupantError::Calibration(format!(
            "parameter {} found {} times in the table",
            values[i].0, found[i]
        )));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rewrite_keeps_comments_and_changes_only_the_named_values() {
        let text =
            "[belt]\nslack_m = 0.05   # [R]\nstiffness = 8e4\n[seat.driver]\nslack_m = 1.0\n";
        let out = rewrite_values(
            text,
            &[("belt.slack_m", 0.03), ("seat.driver.slack_m", 2.0)],
        )
        .unwrap();
        let p: toml::Table = toml::from_str(&out).unwrap();
        assert_eq!(p["belt"]["slack_m"].as_float(), Some(0.03));
        assert_eq!(p["belt"]["stiffness"].as_float(), Some(8e4));
        assert_eq!(p["seat"]["driver"]["slack_m"].as_float(), Some(2.0));
        assert!(out.contains("# [R]"));
        assert!(rewrite_values(text, &[("belt.none", 1.0)]).is_err());
    }

    #[test]
    fn calibration_table_needs_ordered_bands_and_known_knobs() {
        let t = CalibrationTable::embedded();
        assert!(t.target("driver_bag_hic36").is_ok() && t.target("nope").is_err());
        let e = CalibrationTable::parse(
            "[targets.a]\nlow = 2.0\nhigh = 1.0\nsource = \"s\"\n[knobs]\n",
            "x.toml",
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("x.toml") && e.contains("`a`"), "{e}");
        // a parameter without a range is not calibrated
        let mut short = t.clone();
        short.knobs.remove("belt.stiffness");
        let k = knobs(&short).unwrap();
        assert_eq!(k.len(), t.knobs.len() - 1);
        assert!(k.iter().all(|k| k.path != "belt.stiffness"));
        let mut extra = t.clone();
        let r = extra.knobs["belt.slack_m"].clone();
        extra.knobs.insert("belt.nothing".into(), r);
        assert!(knobs(&extra).is_err());
    }

    fn point(v: f64, lo: f64, hi: f64) -> Check {
        Check {
            check: "chest_g".into(),
            condition: "c".into(),
            surrogate: v,
            target_low: lo,
            target_high: hi,
            source: "s".into(),
            pass: v >= lo && v <= hi,
            known_miss: None,
            graded: v,
        }
    }

    #[test]
    fn point_cost_is_zero_inside_the_inner_band_and_log_distance_outside() {
        // band 40-50: inner band 40.2-49.8
        assert_eq!(check_cost(&point(45.0, 40.0, 50.0)), 0.0);
        assert_eq!(check_cost(&point(40.2, 40.0, 50.0)), 0.0);
        assert!(check_cost(&point(40.1, 40.0, 50.0)) > 0.0);
        let below = check_cost(&point(38.0, 40.0, 50.0));
        assert!((below - (38.0f64 / 40.2).ln().powi(2)).abs() < 1e-15);
        let above = check_cost(&point(52.0, 40.0, 50.0));
        assert!((above - (52.0f64 / 49.8).ln().powi(2)).abs() < 1e-15);
        // an upper limit (low 0): no cost up to 95 % of it
        assert_eq!(check_cost(&point(10.0, 0.0, 60.0)), 0.0);
        let over = check_cost(&point(66.0, 0.0, 60.0));
        assert!((over - (66.0f64 / 57.0).ln().powi(2)).abs() < 1e-15);
        // an open band: no cost from 105 % of its low end up
        assert_eq!(check_cost(&point(2000.0, 1000.0, f64::INFINITY)), 0.0);
        assert!(check_cost(&point(1000.0, 1000.0, f64::INFINITY)) > 0.0);
        // a capped value is graded on what it would have been
        let mut capped = point(100.0, 0.0, 76.2);
        capped.graded = 130.0;
        assert!(check_cost(&capped) > check_cost(&point(100.0, 0.0, 76.2)));
    }

    #[test]
    fn the_parameter_table_marks_exactly_the_calibrated_knobs() {
        let knobs = knobs(CalibrationTable::embedded()).unwrap();
        let text = include_str!("../../pipelines/tables/occupant_surrogate.toml");
        let mut section = String::new();
        let mut marked = Vec::new();
        for line in text.lines() {
            let t = line.trim_start();
            if let Some(rest) = t.strip_prefix('[') {
                section = rest.split(']').next().unwrap().to_string();
            } else if !t.starts_with('#') && t.contains('=') && t.contains("calibrated") {
                marked.push(format!("{section}.{}", t.split('=').next().unwrap().trim()));
            }
        }
        let mut expected: Vec<String> = knobs.iter().map(|k| k.path.to_string()).collect();
        marked.sort();
        expected.sort();
        assert_eq!(marked, expected);
    }

    #[test]
    fn shipped_table_lies_inside_every_knob_range_and_round_trips() {
        let p = SurrogateParams::embedded();
        let knobs = knobs(CalibrationTable::embedded()).unwrap();
        assert!(!knobs.is_empty());
        for (path, v) in knob_values(&p, &knobs) {
            let k = knobs.iter().find(|k| k.path == path).unwrap();
            assert!(
                v >= k.low && v <= k.high,
                "{path} = {v} outside [{}, {}]",
                k.low,
                k.high
            );
        }
        let text = include_str!("../../pipelines/tables/occupant_surrogate.toml");
        let again = SurrogateParams::parse(
            &rewrite_values(text, &knob_values(&p, &knobs)).unwrap(),
            "x",
        )
        .unwrap();
        for ((_, a), (_, b)) in knob_values(&p, &knobs)
            .iter()
            .zip(knob_values(&again, &knobs))
        {
            assert!((a - b).abs() <= 1e-4 * a.abs());
        }
    }
}
