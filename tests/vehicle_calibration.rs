//! The shipped models against their calibration targets, and (ignored) the search that tuned them.
use crate::common;

use argmin::core::{CostFunction, Error, Executor, State};
use argmin::solver::neldermead::NelderMead;
use fsm::vehicle::calibration::{
    embedded_targets, evaluate, markdown_table, Achieved, Quantity, Target,
};
use fsm::vehicle::model::ModelSpec;
use fsm::vehicle::{SimOptions, VehicleModel};
use std::path::Path;

fn model(name: &str) -> VehicleModel {
    VehicleModel::load(common::project_path(&format!(
        "pipelines/vehicles/{name}.toml"
    )))
    .unwrap()
}

#[test]
fn shipped_models_meet_their_calibration_targets() {
    let rows = evaluate(
        &embedded_targets().unwrap(),
        &model("car"),
        &model("ltv"),
        &SimOptions::default(),
    )
    .unwrap();
    println!("{}", markdown_table(&rows));
    let missed: Vec<&Achieved> = rows
        .iter()
        .filter(|r| r.target.required && !r.met())
        .collect();
    assert!(missed.is_empty(), "targets missed: {missed:#?}");
    // The documented misses. The car peak against the ×0.85 LTV must still show the effect the
    // paper reports: a clearly lower car peak than the baseline, within a few g of the target.
    let base = rows
        .iter()
        .find(|r| r.target.label == "car vs LTV head-on 58 + 58 km/h: car peak")
        .unwrap();
    let softer: Vec<&Achieved> = rows
        .iter()
        .filter(|r| !r.target.required && r.target.partner_stiffness != 1.0)
        .collect();
    assert_eq!(softer.len(), 1);
    for r in softer {
        assert!(
            r.value < 0.9 * base.value,
            "{r:?} vs baseline {}",
            base.value
        );
        assert!(r.value < r.target.max + 1.0, "{r:?}");
    }
    // The paper's head-on delta-Vs include its models' rebound (restitution about 0.26): ours,
    // with the measured restitution the rebound targets hold, lie between the crash-phase
    // change to the common velocity and the paper's values.
    let headon_dv: Vec<&Achieved> = rows
        .iter()
        .filter(|r| {
            !r.target.required
                && r.target.partner.is_some()
                && r.target.quantity == Quantity::DeltaVKph
        })
        .collect();
    assert_eq!(headon_dv.len(), 2);
    for r in headon_dv {
        let (me, other) = match r.target.vehicle {
            fsm::domain::VehicleClass::Car => (model("car"), model("ltv")),
            fsm::domain::VehicleClass::Ltv => (model("ltv"), model("car")),
        };
        let (m, n) = (me.total_mass_kg(), other.total_mass_kg());
        let crash_phase = 2.0 * r.target.speed_kph * n / (m + n);
        assert!(
            crash_phase < r.value && r.value < r.target.nominal,
            "{}: {} not between {crash_phase} and {}",
            r.target.label,
            r.value,
            r.target.nominal
        );
    }
}

// ---- the search (run with `cargo test --test integration vehicle_calibration:: -- --ignored --nocapture`) ----

/// Breakpoints of the main rail spring (crush, m) and the parameter layout per vehicle:
/// 5 rail force increments, engine gap, 2 engine-stack forces, cross-member force, unload factor.
const RAIL_D: [f64; 6] = [0.0, 0.04, 0.25, 0.5, 0.65, 0.8];
const NP: usize = 12;

fn apply(spec: &ModelSpec, p: &[f64]) -> ModelSpec {
    let e: Vec<f64> = p.iter().map(|x| x.exp()).collect();
    let mut s = spec.clone();
    let unload = 1.0 + e[9];
    for sp in s.springs.iter_mut() {
        match sp.name.as_str() {
            "k1" => {
                let mut f = 0.0;
                sp.curve = vec![[0.0, 0.0]];
                for i in 1..RAIL_D.len() {
                    f += e[i - 1];
                    sp.curve.push([round3(RAIL_D[i] * e[10]), round(f)]);
                }
            }
            "k4" | "k5" => {
                let base = &spec
                    .springs
                    .iter()
                    .find(|o| o.name == sp.name)
                    .unwrap()
                    .curve;
                sp.curve = base.iter().map(|p| [p[0], round(p[1] * e[11])]).collect();
            }
            "k2" => {
                sp.gap_m = round3(e[5]);
                sp.curve = vec![[0.0, 0.0], [0.03, round(e[6])], [0.2, round(e[6] + e[7])]];
            }
            "k3" => {
                sp.curve = vec![[0.0, 0.0], [0.05, round(e[8])], [0.4, round(1.3 * e[8])]];
            }
            _ => {}
        }
        let steep = sp
            .curve
            .windows(2)
            .map(|w| (w[1][1] - w[0][1]) / (w[1][0] - w[0][0]))
            .fold(0.0, f64::max);
        sp.unload_kn_per_m = round((unload * steep).max(1000.0));
    }
    s
}

fn round(x: f64) -> f64 {
    (x * 10.0).round() / 10.0
}
fn round3(x: f64) -> f64 {
    (x * 1000.0).round() / 1000.0
}

fn start(spec: &ModelSpec) -> Vec<f64> {
    let mut p = vec![0.0; NP];
    for sp in &spec.springs {
        match sp.name.as_str() {
            "k1" => {
                p[10] = (sp.curve[sp.curve.len() - 1][0] / RAIL_D[5]).ln();
                for i in 1..sp.curve.len().min(6) {
                    p[i - 1] = (sp.curve[i][1] - sp.curve[i - 1][1]).max(1.0).ln();
                }
            }
            "k2" => {
                p[5] = sp.gap_m.max(0.01).ln();
                p[6] = sp.curve[1][1].max(1.0).ln();
                p[7] = (sp.curve[2][1] - sp.curve[1][1]).max(1.0).ln();
            }
            "k3" => p[8] = sp.curve[1][1].max(1.0).ln(),
            _ => {}
        }
    }
    let k1 = spec.springs.iter().find(|s| s.name == "k1").unwrap();
    let steep = k1
        .curve
        .windows(2)
        .map(|w| (w[1][1] - w[0][1]) / (w[1][0] - w[0][0]))
        .fold(0.0, f64::max);
    p[9] = (k1.unload_kn_per_m / steep - 1.0).max(0.05).ln();
    p[10] = 0.0;
    p[11] = 0.0;
    p
}

struct Problem {
    car: ModelSpec,
    ltv: ModelSpec,
    targets: Vec<Target>,
    opts: SimOptions,
}

impl Problem {
    fn models(&self, p: &[f64]) -> Option<(VehicleModel, VehicleModel)> {
        let c = VehicleModel::from_spec(apply(&self.car, &p[..NP]), Path::new("car")).ok()?;
        let l = VehicleModel::from_spec(apply(&self.ltv, &p[NP..]), Path::new("ltv")).ok()?;
        Some((c, l))
    }
}

impl CostFunction for Problem {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, p: &Vec<f64>) -> Result<f64, Error> {
        let Some((c, l)) = self.models(p) else {
            return Ok(1e9);
        };
        let Ok(rows) = evaluate(&self.targets, &c, &l, &self.opts) else {
            return Ok(1e9);
        };
        // The paper's head-on delta-Vs (its models' rebound) do not pull the search; the other
        // documented miss (the car peak against the softer LTV) still does.
        Ok(rows
            .iter()
            .filter(|r| r.target.required || r.target.quantity != Quantity::DeltaVKph)
            .map(|r| {
                let t = &r.target;
                let half = 0.5 * (t.max - t.min).max(1e-9);
                let z = (r.value - t.nominal) / half;
                let out = (r.value - t.max).max(t.min - r.value).max(0.0) / half;
                0.05 * z * z + 50.0 * out * out
            })
            .sum())
    }
}

#[test]
#[ignore]
fn search_calibration() {
    let from = |n: &str| match std::env::var("FSM_CAL_FROM") {
        Ok(dir) => {
            VehicleModel::load(Path::new(&dir).join(format!("{n}.toml")))
                .unwrap()
                .spec
        }
        Err(_) => model(n).spec,
    };
    let car = from("car");
    let ltv = from("ltv");
    let mut x0 = start(&car);
    x0.extend(start(&ltv));
    let problem = Problem {
        car,
        ltv,
        targets: embedded_targets().unwrap(),
        opts: SimOptions {
            step_s: 2e-5,
            output_step_s: 1e-4,
            end_time_s: 0.16,
        },
    };
    let mut simplex = vec![x0.clone()];
    for i in 0..x0.len() {
        let mut v = x0.clone();
        v[i] += 0.25;
        simplex.push(v);
    }
    let iters: u64 = std::env::var("FSM_CAL_ITERS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1500);
    let solver = NelderMead::new(simplex).with_sd_tolerance(1e-6).unwrap();
    let res = Executor::new(problem, solver)
        .configure(|s| s.max_iters(iters))
        .run()
        .unwrap();
    let best = res.state().get_best_param().unwrap().clone();
    println!("best cost {}", res.state().get_best_cost());
    let problem = res.problem.problem.as_ref().unwrap();
    let (c, l) = problem.models(&best).unwrap();
    std::fs::create_dir_all("/tmp/cal-out").unwrap();
    std::fs::write("/tmp/cal-out/car.toml", c.to_toml().unwrap()).unwrap();
    std::fs::write("/tmp/cal-out/ltv.toml", l.to_toml().unwrap()).unwrap();
    let rows = evaluate(&problem.targets, &c, &l, &SimOptions::default()).unwrap();
    println!("{}", markdown_table(&rows));
}
