//! Calibration of the surrogate to the published dummy responses
//! (shared/reference/occupant-surrogate.md) and the plausibility table that reports
//! surrogate against target for every check of issue 7:
//!
//! - 56 km/h car barrier, belted 50th male driver with air bag: HIC36 660–690 (MY1996–97 NCAP),
//!   chest about 50 g, deflection 25–45 mm;
//! - the same without air bag: HIC36 950–1100, chest about 52 g (MY1987–89 NCAP);
//! - 5th female chest g 20–25 % above the 50th male's (belted, 48 km/h);
//! - unbelted without air bag at 48 km/h: HIC36 above 1000;
//! - belt and air bag each lower HIC and chest g; responses rise with crash severity.
//!
//! [`calibrate`] tunes a few [R] parameters by Nelder–Mead on log multipliers, minimising the
//! squared log errors against the point targets plus a weak pull toward the starting values.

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

/// Every plausibility check with the given parameters.
pub fn checks(
    p: &SurrogateParams,
    d: &DummyTable,
    pulses: &CalibrationPulses,
) -> Result<Vec<Check>, OccupantError> {
    use Airbag::{Available as Bag, Unavailable as NoBag};
    use Belt::{Belted, Unbelted};
    let bb = sim(p, d, cfg(Size::M50, Belted, Bag), &pulses.barrier_56)?;
    let bn = sim(p, d, cfg(Size::M50, Belted, NoBag), &pulses.barrier_56)?;
    let ub = sim(p, d, cfg(Size::M50, Unbelted, Bag), &pulses.barrier_56)?;
    let un = sim(p, d, cfg(Size::M50, Unbelted, NoBag), &pulses.barrier_56)?;
    let un48 = sim(p, d, cfg(Size::M50, Unbelted, NoBag), &pulses.barrier_48)?;
    let f48 = sim(p, d, cfg(Size::F05, Belted, Bag), &pulses.barrier_48)?;
    let m48 = sim(p, d, cfg(Size::M50, Belted, Bag), &pulses.barrier_48)?;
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
    };
    let inf = f64::INFINITY;
    let c56 = "car barrier 56 km/h, m50 driver";
    let p56 = "car barrier 56 km/h, m50 right front";
    let mut out = vec![
        row(
            "hic36",
            &format!("{c56}, belted, air bag"),
            bb.hic36.value,
            660.0,
            690.0,
            "NCAP MY1996-97 [V-2nd]",
        ),
        row(
            "chest_g",
            &format!("{c56}, belted, air bag"),
            bb.chest_g,
            47.5,
            52.5,
            "NCAP MY1996-97 about 50 g [V-2nd]",
        ),
        row(
            "chest_d_mm",
            &format!("{c56}, belted, air bag"),
            bb.chest_d_mm,
            25.0,
            45.0,
            "typical with belt and bag [R]",
        ),
        row(
            "hic36",
            &format!("{c56}, belted, no air bag"),
            bn.hic36.value,
            950.0,
            1100.0,
            "NCAP MY1987-89 [V-2nd]",
        ),
        row(
            "chest_g",
            &format!("{c56}, belted, no air bag"),
            bn.chest_g,
            49.5,
            54.5,
            "NCAP MY1987-89 about 52 g [V-2nd]",
        ),
        row(
            "hic36",
            &format!("{p56}, belted, air bag"),
            pb.hic36.value,
            592.0,
            649.0,
            "NCAP MY1996-97 passenger [V-2nd]",
        ),
        row(
            "chest_g",
            &format!("{p56}, belted, air bag"),
            pb.chest_g,
            48.5,
            53.5,
            "NCAP MY1996-97 passenger 49.8-52.3 g [V-2nd]",
        ),
        row(
            "hic36",
            &format!("{p56}, belted, no air bag"),
            pn.hic36.value,
            739.0,
            908.0,
            "NCAP MY1987-89 passenger [V-2nd]",
        ),
        row(
            "chest_g",
            &format!("{p56}, belted, no air bag"),
            pn.chest_g,
            42.9,
            46.3,
            "NCAP MY1987-89 passenger [V-2nd]",
        ),
        row(
            "chest_g ratio f05/m50",
            "car barrier 48 km/h, driver, belted, air bag",
            f48.chest_g / m48.chest_g,
            1.20,
            1.25,
            "Summers et al. about +23 % [V]",
        ),
        row(
            "hic36",
            "car barrier 48 km/h, m50 driver, unbelted, no air bag",
            un48.hic36.value,
            1000.0,
            inf,
            "issue 7 plausibility",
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
    // Severity: every response of the belted, bagged m50 driver rises from pulse to pulse.
    let mut prev: Option<Response> = None;
    let mut rising = true;
    for (_, pulse) in pulses.severity.iter().chain(
        [
            (48.0, pulses.barrier_48.clone()),
            (56.0, pulses.barrier_56.clone()),
        ]
        .iter(),
    ) {
        let r = sim(p, d, cfg(Size::M50, Belted, Bag), pulse)?;
        if let Some(q) = &prev {
            rising &= r.hic36.value > q.hic36.value
                && r.chest_g > q.chest_g
                && r.chest_d_mm > q.chest_d_mm;
        }
        prev = Some(r);
    }
    out.push(row(
        "responses rise with speed (1 = yes)",
        "car barrier, m50 driver, belted, air bag",
        if rising { 1.0 } else { 0.0 },
        1.0,
        1.0,
        "issue 7 plausibility",
    ));
    Ok(out)
}

/// A parameter calibration may move: its dotted path in the parameter file, accessor and the
/// range it is held to (the reference ranges of occupant-surrogate.md where there is one).
pub struct Knob {
    pub path: &'static str,
    pub get: fn(&mut SurrogateParams) -> &mut f64,
    pub low: f64,
    pub high: f64,
}

macro_rules! knob {
    ($path:literal, $($field:ident).+, $lo:expr, $hi:expr) => {
        Knob { path: $path, get: |p| &mut p.$($field).+, low: $lo, high: $hi }
    };
}

pub const KNOBS: &[Knob] = &[
    // shoulder belt 60-100 kN/m, slack 25-75 mm [R]
    knob!("belt.stiffness", belt.stiffness, 60e3, 100e3),
    knob!("belt.slack_m", belt.slack_m, 0.025, 0.075),
    // webbing and Hybrid III chest hysteresis (69-85 % [V]) as a viscous term [R]
    knob!("belt.damping", belt.damping, 200.0, 3000.0),
    // Neck: the head's forward travel relative to the upper torso stands for neck flexion and
    // torso pitch. About 80 N·m/rad [R] over a 0.1-0.2 m lever is a few kN/m, stiffening
    // toward chin-chest contact after 0.08-0.20 m; the rubber neck is heavily damped [R].
    knob!("neck.stiffness", neck.stiffness, 3e3, 1.5e5),
    knob!("neck.travel_m", neck.travel_m, 0.08, 0.20),
    knob!("neck.stop_stiffness", neck.stop_stiffness, 2e4, 3e5),
    knob!("neck.damping", neck.damping, 100.0, 1000.0),
    knob!("chest.belt_share", chest.belt_share, 0.15, 0.6),
    knob!("chest.bag_share", chest.bag_share, 0.15, 0.6),
    knob!("spine.stiffness", spine.stiffness, 1e4, 1e5),
    // driver: bag head 10-20 kN/m, torso plateau 2.5-4.5 kN [R]; rim 3-8 kN [R] reached by a
    // belted head without air bag (belt-only heads strike the wheel [V-2nd])
    knob!(
        "seat.driver.bag_head_stiffness",
        seat.driver.bag_head_stiffness,
        10e3,
        20e3
    ),
    knob!(
        "seat.driver.bag_torso_plateau_n",
        seat.driver.bag_torso_plateau_n,
        2500.0,
        4500.0
    ),
    knob!(
        "seat.driver.head_plateau_n",
        seat.driver.head_plateau_n,
        3000.0,
        8000.0
    ),
    knob!("seat.driver.head_gap_m", seat.driver.head_gap_m, 0.22, 0.45),
    // collapsible column 4-7 kN [R], stroke 50-150 mm [R]
    knob!(
        "seat.driver.torso_plateau_n",
        seat.driver.torso_plateau_n,
        4000.0,
        7000.0
    ),
    knob!(
        "seat.driver.torso_stroke_m",
        seat.driver.torso_stroke_m,
        0.05,
        0.15
    ),
    knob!(
        "seat.driver.torso_gap_m",
        seat.driver.torso_gap_m,
        0.12,
        0.35
    ),
    knob!(
        "seat.driver.bag_head_plateau_n",
        seat.driver.bag_head_plateau_n,
        1500.0,
        4000.0
    ),
    knob!(
        "seat.driver.bag_head_gap_m",
        seat.driver.bag_head_gap_m,
        0.10,
        0.25
    ),
    // residual bag thickness once bottomed out [R]
    knob!(
        "seat.driver.bag_residual_m",
        seat.driver.bag_residual_m,
        0.0,
        0.10
    ),
    knob!(
        "seat.right_front.bag_residual_m",
        seat.right_front.bag_residual_m,
        0.0,
        0.10
    ),
    // right front: the same reference ranges; windshield/header 4-10 kN, panel gap [R]
    knob!(
        "seat.right_front.bag_head_stiffness",
        seat.right_front.bag_head_stiffness,
        10e3,
        20e3
    ),
    knob!(
        "seat.right_front.bag_torso_plateau_n",
        seat.right_front.bag_torso_plateau_n,
        2500.0,
        4500.0
    ),
    knob!(
        "seat.right_front.head_plateau_n",
        seat.right_front.head_plateau_n,
        4000.0,
        10000.0
    ),
    knob!(
        "seat.right_front.bag_head_plateau_n",
        seat.right_front.bag_head_plateau_n,
        1500.0,
        4000.0
    ),
    knob!(
        "seat.right_front.bag_head_gap_m",
        seat.right_front.bag_head_gap_m,
        0.10,
        0.30
    ),
    knob!(
        "seat.right_front.head_gap_m",
        seat.right_front.head_gap_m,
        0.45,
        0.70
    ),
    // smaller occupants sit closer to the wheel and panel [R]
    knob!("size_gap_scale.f05", size_gap_scale.f05, 0.6, 0.95),
];

fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

/// The unconstrained coordinate of a value inside a knob's range.
fn logit(k: &Knob, v: f64) -> f64 {
    let u = ((v - k.low) / (k.high - k.low)).clamp(1e-4, 1.0 - 1e-4);
    (u / (1.0 - u)).ln()
}

fn with_coordinates(base: &SurrogateParams, x: &[f64]) -> SurrogateParams {
    let mut p = base.clone();
    for (k, xi) in KNOBS.iter().zip(x) {
        *(k.get)(&mut p) = k.low + (k.high - k.low) * sigmoid(*xi);
    }
    p
}

/// Every knob's value in `p`, in [`KNOBS`] order.
pub fn knob_values(p: &SurrogateParams) -> Vec<(&'static str, f64)> {
    let mut q = p.clone();
    KNOBS.iter().map(|k| (k.path, *(k.get)(&mut q))).collect()
}

/// The squared log error of a point check against its band's centre (open bands only
/// penalise falling short), or a fixed penalty for a failed ordering check.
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
    let (e, open) = if r.target_high.is_finite() {
        (
            (r.surrogate.max(1e-9) / (0.5 * (r.target_low + r.target_high))).ln(),
            false,
        )
    } else {
        ((r.surrogate.max(1e-9) / (1.1 * r.target_low)).ln(), true)
    };
    let e = if open { e.min(0.0) } else { e };
    // inside the band counts a quarter: the centre is preferred, not required
    if r.pass {
        0.25 * e * e
    } else {
        e * e
    }
}

struct Objective<'a> {
    base: &'a SurrogateParams,
    dummies: &'a DummyTable,
    pulses: &'a CalibrationPulses,
}

impl CostFunction for Objective<'_> {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, x: &Self::Param) -> Result<f64, ArgminError> {
        let p = with_coordinates(self.base, x);
        let Ok(c) = checks(&p, self.dummies, self.pulses) else {
            return Ok(1e6);
        };
        Ok(c.iter().map(check_cost).sum())
    }
}

/// Tune [`KNOBS`] inside their ranges from `base` by Nelder–Mead on logit coordinates;
/// returns the calibrated parameters and the final cost.
pub fn calibrate(
    base: &SurrogateParams,
    dummies: &DummyTable,
    pulses: &CalibrationPulses,
    max_iters: u64,
) -> Result<(SurrogateParams, f64), OccupantError> {
    let mut q = base.clone();
    let x0: Vec<f64> = KNOBS.iter().map(|k| logit(k, *(k.get)(&mut q))).collect();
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
    Ok((with_coordinates(base, &best), res.state.best_cost))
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
    fn shipped_table_lies_inside_every_knob_range_and_round_trips() {
        let p = SurrogateParams::embedded();
        for (path, v) in knob_values(&p) {
            let k = KNOBS.iter().find(|k| k.path == path).unwrap();
            assert!(
                v >= k.low && v <= k.high,
                "{path} = {v} outside [{}, {}]",
                k.low,
                k.high
            );
        }
        let text = include_str!("../../pipelines/tables/occupant_surrogate.toml");
        let again =
            SurrogateParams::parse(&rewrite_values(text, &knob_values(&p)).unwrap(), "x").unwrap();
        for ((_, a), (_, b)) in knob_values(&p).iter().zip(knob_values(&again)) {
            assert!((a - b).abs() <= 1e-4 * a.abs());
        }
    }
}
