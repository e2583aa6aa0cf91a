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

use serde::Serialize;

use super::params::SurrogateParams;
use super::surrogate::{CompartmentPulse, Model, OccupantConfig, Response};
use super::OccupantError;
use crate::domain::{Airbag, Belt, Seat, Size, VehicleClass};
use crate::dummy::DummyTable;

/// The compartment pulses the checks run on (car rigid barrier).
#[derive(Debug, Clone)]
pub struct CalibrationPulses {
    pub(crate) barrier_56: CompartmentPulse,
    pub(crate) barrier_48: CompartmentPulse,
    /// Lower-severity pulses for the rising-with-severity check, mildest first.
    pub(crate) severity: Vec<(f64, CompartmentPulse)>,
}

/// One row of the surrogate-vs-target table.
#[derive(Debug, Clone, Serialize)]
pub struct Check {
    pub check: String,
    pub condition: String,
    pub surrogate: f64,
    pub target_low: f64,
    pub target_high: f64,
    pub(crate) source: String,
    pub pass: bool,
    /// A miss the calibration table declares it cannot close, with the reason (`known_miss` of
    /// the target's band): reported as such, never counted as met.
    pub known_miss: Option<String>,
    /// What calibration grades: the surrogate value, except for a chest deflection capped at
    /// the chest's depth, where it is the uncapped load over the stiffness, so the search
    /// still sees which way is down.
    #[serde(skip)]
    pub(crate) graded: f64,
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

/// Every plausibility check with the given parameters, against the shipped bands.
pub fn checks(
    p: &SurrogateParams,
    d: &DummyTable,
    pulses: &CalibrationPulses,
) -> Result<Vec<Check>, OccupantError> {
    checks_against(p, d, pulses, CalibrationTable::embedded())
}

/// One occupant's runs (or any per-run value) on one pulse, in the four restraint states.
struct Restraints<T> {
    belted_bag: T,
    belted_nobag: T,
    unbelted_bag: T,
    unbelted_nobag: T,
}

impl<T> Restraints<T> {
    /// Each state's value, built in the order belted/bag, belted/no bag, unbelted/bag,
    /// unbelted/no bag.
    fn try_new<E>(mut f: impl FnMut(Belt, Airbag) -> Result<T, E>) -> Result<Self, E> {
        Ok(Restraints {
            belted_bag: f(Belt::Belted, Airbag::Available)?,
            belted_nobag: f(Belt::Belted, Airbag::Unavailable)?,
            unbelted_bag: f(Belt::Unbelted, Airbag::Available)?,
            unbelted_nobag: f(Belt::Unbelted, Airbag::Unavailable)?,
        })
    }

    fn get(&self, belt: Belt, bag: Airbag) -> &T {
        match (belt, bag) {
            (Belt::Belted, Airbag::Available) => &self.belted_bag,
            (Belt::Belted, Airbag::Unavailable) => &self.belted_nobag,
            (Belt::Unbelted, Airbag::Available) => &self.unbelted_bag,
            (Belt::Unbelted, Airbag::Unavailable) => &self.unbelted_nobag,
        }
    }
}

/// The run a check reads.
#[derive(Debug, Clone, Copy)]
enum Run {
    /// The 50th male driver on the 56 km/h barrier pulse.
    Driver56(Belt, Airbag),
    /// The 50th male driver on the 48 km/h barrier pulse.
    Driver48(Belt, Airbag),
    /// The belted 50th male right-front passenger on the 56 km/h barrier pulse.
    Passenger56(Airbag),
    /// The belted 5th female driver with air bag on the 48 km/h barrier pulse.
    F05Driver48,
}

#[derive(Debug, Clone, Copy)]
enum Quantity {
    Hic36,
    ChestG,
    /// Chest deflection (mm); a 50th male's point check grades it uncapped (see [`Check`]).
    ChestD,
}

/// What a check row reports.
#[derive(Debug, Clone, Copy)]
enum Measure {
    Value(Run, Quantity),
    /// The first run's quantity over the second's.
    Ratio(Run, Run, Quantity),
    /// The largest over the severity ladder of the 50th male driver's P(AIS 3+) in the first
    /// restraint state over that in the second.
    LargestRiskRatio((Belt, Airbag), (Belt, Airbag)),
    /// 1 when every response of the belted, bagged 50th male driver rises from each pulse of
    /// the ladder to the next.
    Rising,
}

/// Where a check row's band comes from.
#[derive(Debug, Clone, Copy)]
enum Target {
    /// A point check's band and source in the calibration table, by id.
    Table(&'static str),
    /// An ordering check's ratio, which field effectiveness puts below 1.
    BelowOne,
    /// A yes/no plausibility check (1 = yes).
    Yes,
}

/// A check row's condition.
#[derive(Debug, Clone, Copy)]
enum Condition {
    Fixed(&'static str),
    /// The severity ladder's pulses (which say whether they follow pre-crash braking), then
    /// this restraint state.
    Ladder(&'static str),
}

/// One row of the plausibility table.
struct CheckSpec {
    check: &'static str,
    condition: Condition,
    measure: Measure,
    target: Target,
}

const fn spec(
    check: &'static str,
    condition: Condition,
    measure: Measure,
    target: Target,
) -> CheckSpec {
    CheckSpec {
        check,
        condition,
        measure,
        target,
    }
}

/// The plausibility table's rows, in order: the point checks of the calibration table, the
/// ordering checks at 56 km/h, then the severity-wide checks. The severity-wide risk checks
/// are only the 50th male driver's, the NCAP dummy: other sizes and the right front seat do
/// not keep the order at low speeds (docs/models.md, "Occupant and injury models": the unbelted passenger
/// without air bag strikes nothing at 24 km/h, the belted chest reads high there).
#[rustfmt::skip]
const CHECK_SPECS: &[CheckSpec] = {
    use Airbag::{Available as Bag, Unavailable as NoBag};
    use Belt::{Belted, Unbelted};
    use Condition::{Fixed, Ladder};
    use Measure::{LargestRiskRatio, Ratio, Value};
    use Quantity::{ChestD, ChestG, Hic36};
    use Run::{Driver48, Driver56, F05Driver48, Passenger56};
    use Target::{BelowOne, Table};
    &[
    spec("hic36", Fixed("car barrier 56 km/h, m50 driver, belted, air bag"), Value(Driver56(Belted, Bag), Hic36), Table("driver_bag_hic36")),
    spec("chest_g", Fixed("car barrier 56 km/h, m50 driver, belted, air bag"), Value(Driver56(Belted, Bag), ChestG), Table("driver_bag_chest_g")),
    spec("chest_d_mm", Fixed("car barrier 56 km/h, m50 driver, belted, air bag"), Value(Driver56(Belted, Bag), ChestD), Table("driver_bag_chest_d_mm")),
    spec("hic36", Fixed("car barrier 56 km/h, m50 driver, belted, no air bag"), Value(Driver56(Belted, NoBag), Hic36), Table("driver_nobag_hic36")),
    spec("chest_g", Fixed("car barrier 56 km/h, m50 driver, belted, no air bag"), Value(Driver56(Belted, NoBag), ChestG), Table("driver_nobag_chest_g")),
    spec("hic36", Fixed("car barrier 56 km/h, m50 right front, belted, air bag"), Value(Passenger56(Bag), Hic36), Table("passenger_bag_hic36")),
    spec("chest_g", Fixed("car barrier 56 km/h, m50 right front, belted, air bag"), Value(Passenger56(Bag), ChestG), Table("passenger_bag_chest_g")),
    spec("hic36", Fixed("car barrier 56 km/h, m50 right front, belted, no air bag"), Value(Passenger56(NoBag), Hic36), Table("passenger_nobag_hic36")),
    spec("chest_g", Fixed("car barrier 56 km/h, m50 right front, belted, no air bag"), Value(Passenger56(NoBag), ChestG), Table("passenger_nobag_chest_g")),
    spec("chest_g ratio f05/m50", Fixed("car barrier 48 km/h, driver, belted, air bag"), Ratio(F05Driver48, Driver48(Belted, Bag), ChestG), Table("f05_m50_chest_g_ratio")),
    spec("hic36", Fixed("car barrier 48 km/h, m50 driver, unbelted, no air bag"), Value(Driver48(Unbelted, NoBag), Hic36), Table("unbelted_48_hic36")),
    spec("hic36", Fixed("car barrier 48 km/h, m50 driver, unbelted, air bag"), Value(Driver48(Unbelted, Bag), Hic36), Table("fmvss208_unbelted_bag_hic36")),
    spec("chest_g", Fixed("car barrier 48 km/h, m50 driver, unbelted, air bag"), Value(Driver48(Unbelted, Bag), ChestG), Table("fmvss208_unbelted_bag_chest_g")),
    spec("chest_d_mm", Fixed("car barrier 48 km/h, m50 driver, unbelted, air bag"), Value(Driver48(Unbelted, Bag), ChestD), Table("fmvss208_unbelted_bag_chest_d_mm")),
    spec("air bag lowers hic36 (ratio)", Fixed("car barrier 56 km/h, m50 driver, belted"), Ratio(Driver56(Belted, Bag), Driver56(Belted, NoBag), Hic36), BelowOne),
    spec("air bag lowers chest_g (ratio)", Fixed("car barrier 56 km/h, m50 driver, belted"), Ratio(Driver56(Belted, Bag), Driver56(Belted, NoBag), ChestG), BelowOne),
    spec("air bag lowers hic36 (ratio)", Fixed("car barrier 56 km/h, m50 driver, unbelted"), Ratio(Driver56(Unbelted, Bag), Driver56(Unbelted, NoBag), Hic36), BelowOne),
    spec("air bag lowers hic36 (ratio)", Fixed("car barrier 56 km/h, m50 right front, belted"), Ratio(Passenger56(Bag), Passenger56(NoBag), Hic36), BelowOne),
    spec("belt lowers hic36 (ratio)", Fixed("car barrier 56 km/h, m50 driver, no air bag"), Ratio(Driver56(Belted, NoBag), Driver56(Unbelted, NoBag), Hic36), BelowOne),
    spec("belt lowers hic36 (ratio)", Fixed("car barrier 56 km/h, m50 driver, air bag"), Ratio(Driver56(Belted, Bag), Driver56(Unbelted, Bag), Hic36), BelowOne),
    spec("belt lowers chest_g (ratio)", Fixed("car barrier 56 km/h, m50 driver, no air bag"), Ratio(Driver56(Belted, NoBag), Driver56(Unbelted, NoBag), ChestG), BelowOne),
    spec("belt lowers chest_g (ratio)", Fixed("car barrier 56 km/h, m50 driver, air bag"), Ratio(Driver56(Belted, Bag), Driver56(Unbelted, Bag), ChestG), BelowOne),
    spec("belt lowers P(AIS 3+) at every speed (largest ratio)", Ladder("air bag"), LargestRiskRatio((Belted, Bag), (Unbelted, Bag)), BelowOne),
    spec("belt lowers P(AIS 3+) at every speed (largest ratio)", Ladder("no air bag"), LargestRiskRatio((Belted, NoBag), (Unbelted, NoBag)), BelowOne),
    spec("air bag lowers P(AIS 3+) at every speed (largest ratio)", Ladder("unbelted"), LargestRiskRatio((Unbelted, Bag), (Unbelted, NoBag)), BelowOne),
    spec("responses rise with speed (1 = yes)", Fixed("car barrier, m50 driver, belted, air bag"), Measure::Rising, Target::Yes),
    ]
};

/// The source an ordering check cites.
const FIELD_EFFECTIVENESS: &str = "field effectiveness [V]";

/// Every plausibility check with the given parameters, against the bands of `table`.
pub(crate) fn checks_against(
    p: &SurrogateParams,
    d: &DummyTable,
    pulses: &CalibrationPulses,
    table: &CalibrationTable,
) -> Result<Vec<Check>, OccupantError> {
    let runs = CheckRuns::simulate(p, d, pulses)?;
    let speeds = if p.precrash.is_some() {
        "car barrier 24-56 km/h after pre-crash braking, m50 driver"
    } else {
        "car barrier 24-56 km/h, m50 driver"
    };
    // Read through the risk curves only once a row needs them.
    let mut risks: Option<Vec<Restraints<f64>>> = None;
    let mut out = Vec::with_capacity(CHECK_SPECS.len());
    for s in CHECK_SPECS {
        let v = match s.measure {
            Measure::Value(run, q) => runs.value(run, q),
            Measure::Ratio(a, b, q) => runs.value(a, q) / runs.value(b, q),
            Measure::LargestRiskRatio((a_belt, a_bag), (b_belt, b_bag)) => {
                let risks = match &mut risks {
                    Some(r) => r,
                    none => none.insert(runs.ladder_risks()?),
                };
                risks.iter().fold(0.0f64, |m, r| {
                    m.max(r.get(a_belt, a_bag) / r.get(b_belt, b_bag).max(1e-12))
                })
            }
            Measure::Rising => {
                if runs.rising() {
                    1.0
                } else {
                    0.0
                }
            }
        };
        let (lo, hi, source, known_miss) = match s.target {
            Target::Table(id) => {
                let b = table.target(id)?;
                (b.low, b.high, b.source.as_str(), b.known_miss.clone())
            }
            Target::BelowOne => (0.0, 1.0, FIELD_EFFECTIVENESS, None),
            Target::Yes => (1.0, 1.0, "plausibility (fsm)", None),
        };
        let graded = match (s.target, s.measure) {
            (Target::Table(_), Measure::Value(run, Quantity::ChestD))
                if run.size() == Size::M50 =>
            {
                1000.0 * runs.response(run).chest_load_n / p.chest.stiffness.m50
            }
            _ => v,
        };
        out.push(Check {
            check: s.check.into(),
            condition: match s.condition {
                Condition::Fixed(c) => c.into(),
                Condition::Ladder(state) => format!("{speeds}, {state}"),
            },
            surrogate: v,
            target_low: lo,
            target_high: hi,
            source: source.into(),
            pass: v >= lo && v <= hi,
            known_miss,
            graded,
        });
    }
    Ok(out)
}

impl Run {
    fn size(self) -> Size {
        match self {
            Run::F05Driver48 => Size::F05,
            _ => Size::M50,
        }
    }
}

/// The runs the checks read, each simulated once.
struct CheckRuns {
    /// The 50th male driver in all four restraint states on every pulse of the severity ladder
    /// (24, 32, 40, 48, 56 km/h): the 48 and 56 km/h point checks and the ordering checks
    /// read these.
    ladder: Vec<Restraints<Response>>,
    /// The ladder again after the parameter table's pre-crash braking, when it has one: the
    /// every-speed ordering checks stand for the field, whose crashes start after it (the
    /// point checks are barrier tests and keep the runs from rest).
    field: Option<Vec<Restraints<Response>>>,
    f05_48: Response,
    passenger_bag: Response,
    passenger_nobag: Response,
}

impl CheckRuns {
    fn simulate(
        p: &SurrogateParams,
        d: &DummyTable,
        pulses: &CalibrationPulses,
    ) -> Result<Self, OccupantError> {
        let pulses_up: Vec<&CompartmentPulse> = pulses
            .severity
            .iter()
            .map(|(_, pulse)| pulse)
            .chain([&pulses.barrier_48, &pulses.barrier_56])
            .collect();
        let mut ladder = Vec::with_capacity(pulses_up.len());
        for pulse in &pulses_up {
            ladder.push(Restraints::try_new(|belt, bag| {
                sim(p, d, cfg(Size::M50, belt, bag), pulse)
            })?);
        }
        let field = match &p.precrash {
            None => None,
            Some(braking) => {
                let models = Restraints::try_new(|belt, bag| {
                    let c = cfg(Size::M50, belt, bag);
                    Ok::<_, OccupantError>(Model::new(p, d.get(c.size), &c).after_precrash(braking))
                })?;
                let mut out = Vec::with_capacity(pulses_up.len());
                for pulse in &pulses_up {
                    out.push(Restraints::try_new(|belt, bag| {
                        models.get(belt, bag).run(pulse)
                    })?);
                }
                Some(out)
            }
        };
        let right_front = |bag| {
            sim(
                p,
                d,
                seat_cfg(Seat::RightFront, Size::M50, Belt::Belted, bag),
                &pulses.barrier_56,
            )
        };
        Ok(CheckRuns {
            f05_48: sim(
                p,
                d,
                cfg(Size::F05, Belt::Belted, Airbag::Available),
                &pulses.barrier_48,
            )?,
            passenger_bag: right_front(Airbag::Available)?,
            passenger_nobag: right_front(Airbag::Unavailable)?,
            ladder,
            field,
        })
    }

    fn response(&self, run: Run) -> &Response {
        let n = self.ladder.len();
        match run {
            Run::Driver56(belt, bag) => self.ladder[n - 1].get(belt, bag),
            Run::Driver48(belt, bag) => self.ladder[n - 2].get(belt, bag),
            Run::Passenger56(Airbag::Available) => &self.passenger_bag,
            Run::Passenger56(Airbag::Unavailable) => &self.passenger_nobag,
            Run::F05Driver48 => &self.f05_48,
        }
    }

    fn value(&self, run: Run, q: Quantity) -> f64 {
        let r = self.response(run);
        match q {
            Quantity::Hic36 => r.hic36.value,
            Quantity::ChestG => r.chest_g,
            Quantity::ChestD => r.chest_d_mm,
        }
    }

    /// P(AIS 3+) (the larger of head and chest, through the shipped risk curves) of each
    /// restraint state at every speed of the ladder, after pre-crash braking where the
    /// parameters have it: field effectiveness holds over the whole crash population, not only
    /// at the NCAP speed, and most field exposure lies well below it.
    fn ladder_risks(&self) -> Result<Vec<Restraints<f64>>, OccupantError> {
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
                .map_err(OccupantError::CalibrationRisk)?;
            let at_least_3 = |v: &[f64]| v[3..].iter().sum::<f64>();
            Ok(at_least_3(&h.head).max(at_least_3(&h.chest)))
        };
        self.field
            .as_ref()
            .unwrap_or(&self.ladder)
            .iter()
            .map(|r| Restraints::try_new(|belt, bag| p3(r.get(belt, bag))))
            .collect()
    }

    /// Every response of the belted, bagged driver rises from pulse to pulse of the ladder.
    fn rising(&self) -> bool {
        self.ladder.windows(2).all(|w| {
            let (q, r) = (&w[0].belted_bag, &w[1].belted_bag);
            r.hic36.value > q.hic36.value && r.chest_g > q.chest_g && r.chest_d_mm > q.chest_d_mm
        })
    }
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

/// A parameter calibration may move: its dotted path in the parameter file and its accessor.
/// Its range (the reference range of occupant-surrogate.md where there is one) is data, in the
/// calibration table's `[knobs]`.
pub(crate) struct KnobAccess {
    pub(crate) path: &'static str,
    pub(crate) get: fn(&mut SurrogateParams) -> &mut f64,
}

/// A knob with the range calibration holds it to.
pub(crate) struct Knob {
    pub(crate) path: &'static str,
    pub(crate) get: fn(&mut SurrogateParams) -> &mut f64,
    pub(crate) low: f64,
    pub(crate) high: f64,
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
pub(crate) const KNOBS: &[KnobAccess] = &[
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
pub(crate) fn knobs(table: &CalibrationTable) -> Result<Vec<Knob>, OccupantError> {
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
pub(crate) const CALIBRATION_PATH: &str = "pipelines/tables/occupant_calibration.toml";
const CALIBRATION: &str = include_str!("../../pipelines/tables/occupant_calibration.toml");

/// A point check's band and its source.
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Band {
    pub low: f64,
    pub(crate) high: f64,
    pub(crate) source: String,
    /// Set when the surrogate is known not to meet the band, with the reason.
    #[serde(default)]
    pub(crate) known_miss: Option<String>,
}

/// A knob's range and its basis.
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct Range {
    pub(crate) low: f64,
    pub(crate) high: f64,
    pub(crate) basis: String,
}

/// `occupant_calibration.toml`: point-check bands by id and knob ranges by parameter path.
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrationTable {
    pub targets: std::collections::BTreeMap<String, Band>,
    pub(crate) knobs: std::collections::BTreeMap<String, Range>,
}

impl CalibrationTable {
    pub(crate) fn parse(text: &str, path: &str) -> Result<Self, OccupantError> {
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
    pub(crate) fn target(&self, id: &str) -> Result<&Band, OccupantError> {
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
pub(crate) fn knob_values(p: &SurrogateParams, knobs: &[Knob]) -> Vec<(&'static str, f64)> {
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

/// The calibration cost at logit coordinates `x`; a parameter set the checks cannot run is a
/// bad point for the simplex.
fn objective(
    knobs: &[Knob],
    table: &CalibrationTable,
    base: &SurrogateParams,
    dummies: &DummyTable,
    pulses: &CalibrationPulses,
    x: &[f64],
) -> f64 {
    let p = with_coordinates(knobs, base, x);
    let Ok(c) = checks_against(&p, dummies, pulses, table) else {
        return 1e6;
    };
    c.iter().map(check_cost).sum()
}

/// Tune the knobs `table` gives a range (see [`knobs`]) inside those ranges from `base` by
/// Nelder–Mead on logit coordinates; returns the calibrated parameters and the final cost.
pub(crate) fn calibrate(
    base: &SurrogateParams,
    dummies: &DummyTable,
    pulses: &CalibrationPulses,
    table: &CalibrationTable,
    max_iters: u64,
) -> Result<(SurrogateParams, f64), OccupantError> {
    let knobs = knobs(table)?;
    let mut q = base.clone();
    let x0: Vec<f64> = knobs.iter().map(|k| logit(k, *(k.get)(&mut q))).collect();
    let setup = crate::optim::NelderMeadSetup {
        steps: x0
            .iter()
            .map(|&v| if v > 0.0 { -0.6 } else { 0.6 })
            .collect(),
        start: x0,
        sd_tolerance: 1e-7,
        max_iters,
    };
    let best = crate::optim::nelder_mead(
        |x| objective(&knobs, table, base, dummies, pulses, x),
        &setup,
    )
    .map_err(|e| OccupantError::CalibrationSolver(e.into()))?;
    Ok((with_coordinates(&knobs, base, &best.point), best.cost))
}

/// `text` (a parameter file) with the value of each `section.key` replaced (written `{:.4e}`),
/// comments and layout kept: a trailing comment stays at the table's comment column (26) or one
/// space after the new value. Errors when a key is not in the file.
pub(crate) fn rewrite_values(text: &str, values: &[(&str, f64)]) -> Result<String, OccupantError> {
    let bad = |message: String| OccupantError::Calibration(message);
    let mut doc: toml_edit::DocumentMut = text
        .parse()
        .map_err(|e| bad(format!("the parameter table: {e}")))?;
    for &(path, v) in values {
        let missing = || bad(format!("parameter {path} not found in the table"));
        let (section, key) = path.rsplit_once('.').ok_or_else(missing)?;
        let table = section
            .split('.')
            .try_fold(doc.as_table_mut(), |t, part| {
                t.get_mut(part)?.as_table_mut()
            })
            .ok_or_else(missing)?;
        // the width of the key's line up to and including `=` (the key's prefix holds the
        // comment lines above it too)
        let lead = table.key(key).map_or(0, |k| {
            let d = k.leaf_decor();
            fn raw(r: Option<&toml_edit::RawString>) -> &str {
                r.and_then(|r| r.as_str()).unwrap_or("")
            }
            let indent = raw(d.prefix()).rsplit('\n').next().unwrap_or("");
            indent.chars().count()
                + k.display_repr().chars().count()
                + raw(d.suffix()).chars().count()
                + 1
        });
        let old = table
            .get_mut(key)
            .and_then(toml_edit::Item::as_value_mut)
            .ok_or_else(missing)?;
        let repr = format!("{v:.4e}");
        let mut new: toml_edit::Value = repr
            .parse()
            .map_err(|e| bad(format!("parameter {path} = {repr}: {e}")))?;
        let comment = old
            .decor()
            .suffix()
            .and_then(|s| s.as_str())
            .and_then(|s| s.find('#').map(|c| s[c..].trim_end().to_string()));
        let body = lead + 1 + repr.chars().count();
        new.decor_mut().set_prefix(" ");
        new.decor_mut().set_suffix(match comment {
            Some(c) => format!("{}{c}", " ".repeat(26usize.saturating_sub(body).max(1))),
            None => String::new(),
        });
        *old = new;
    }
    Ok(doc.to_string())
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
        assert!(rewrite_values(text, &[("nowhere.slack_m", 1.0)]).is_err());
    }

    #[test]
    fn rewrite_keeps_comment_lines_untouched_values_and_the_comment_column() {
        let text = "# a file comment\n[belt]\n# why the slack\nslack_m = 0.05            # [R, calibrated]\n\
                    stiffness = 8e4 # [V]\n\n[neck]\ntravel_m = 0.02\n";
        let out = rewrite_values(text, &[("belt.slack_m", 0.031234567)]).unwrap();
        assert_eq!(
            out,
            "# a file comment\n[belt]\n# why the slack\nslack_m = 3.1235e-2       # [R, calibrated]\n\
             stiffness = 8e4 # [V]\n\n[neck]\ntravel_m = 0.02\n"
        );
        // a comment moves to the comment column, or one space past a value that reaches it
        let out = rewrite_values(text, &[("belt.stiffness", 1.0)]).unwrap();
        assert!(out.contains("\nstiffness = 1.0000e0      # [V]\n"), "{out}");
        let long = "[seat.driver]\nbag_torso_plateau_n = 1e3 # [R]\n";
        let out = rewrite_values(long, &[("seat.driver.bag_torso_plateau_n", 2.5e3)]).unwrap();
        assert_eq!(out, "[seat.driver]\nbag_torso_plateau_n = 2.5000e3 # [R]\n");
        // a value without a comment gets none
        let out = rewrite_values(text, &[("neck.travel_m", 0.5)]).unwrap();
        assert!(out.ends_with("[neck]\ntravel_m = 5.0000e-1\n"), "{out}");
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
