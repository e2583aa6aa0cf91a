//! Synthetic stage tables in the fixed schemas of `case_weights`, `harm_vectors` and
//! `field_mais`, built from the case grid with seeded random factors, for the harm and report
//! tests. Case weights follow the paper's factorisation (eq. 3), so conditionals are known.
#![allow(dead_code, clippy::needless_range_loop)]

use fsm::domain::{Case, GridLevels, Label, Mode, Partner};
use polars::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::HashMap;

pub const N: f64 = 391_000.0;

/// Known factors of the fixture's case weights.
pub struct Fixture {
    pub cases: Vec<Case>,
    pub p: Vec<f64>,
    pub s: Vec<[f64; 7]>,
    /// p(belted | seat) used to build the weights.
    pub belt_rate: HashMap<&'static str, f64>,
}

fn dist(rng: &mut ChaCha8Rng, n: usize) -> Vec<f64> {
    let w: Vec<f64> = (0..n).map(|_| rng.random_range(0.2..1.0)).collect();
    let t: f64 = w.iter().sum();
    w.into_iter().map(|x| x / t).collect()
}

pub fn fixture(seed: u64) -> Fixture {
    let grid = GridLevels::default();
    let cases = grid.cases();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let p_mode = dist(&mut rng, 2);
    let p_single = dist(&mut rng, 2);
    let p_headon = dist(&mut rng, 4);
    let mut p_speed: HashMap<(usize, usize, usize), Vec<f64>> = HashMap::new();
    for m in 0..2 {
        for v in 0..2 {
            for w in 0..3 {
                p_speed.insert((m, v, w), dist(&mut rng, grid.n_speeds));
            }
        }
    }
    let p_seat: Vec<Vec<f64>> = (0..2).map(|_| dist(&mut rng, 2)).collect();
    let p_size: Vec<Vec<f64>> = (0..2).map(|_| dist(&mut rng, 3)).collect();
    let p_belt: Vec<f64> = (0..2).map(|_| rng.random_range(0.6..0.95)).collect();
    let p_bag: Vec<Vec<f64>> = (0..2)
        .map(|_| (0..2).map(|_| rng.random_range(0.5..0.95)).collect())
        .collect();
    let idx = |l: &str, all: &[&str]| all.iter().position(|x| *x == l).unwrap();
    let mut p = Vec::new();
    let mut s = Vec::new();
    for c in &cases {
        let m = idx(c.crash.mode.as_str(), &["single", "headon"]);
        let v = idx(c.crash.vehicle.as_str(), &["car", "ltv"]);
        let w = idx(c.crash.partner.as_str(), &["none", "car", "ltv"]);
        let pv = if c.crash.mode == Mode::Single {
            p_single[v]
        } else {
            p_headon[v * 2 + (w - 1)]
        };
        let seat = idx(c.seat.as_str(), &["driver", "right_front"]);
        let size = idx(c.size.as_str(), &["f05", "m50", "m95"]);
        let belt = if c.belt.as_str() == "belted" {
            p_belt[seat]
        } else {
            1.0 - p_belt[seat]
        };
        let bag = if c.airbag.as_str() == "available" {
            p_bag[seat][v]
        } else {
            1.0 - p_bag[seat][v]
        };
        p.push(
            p_mode[m]
                * pv
                * p_speed[&(m, v, w)][c.crash.speed_index]
                * p_seat[v][seat]
                * p_size[seat][size]
                * belt
                * bag,
        );
        // A harm vector that worsens with speed and for unbelted occupants.
        let sev = (c.crash.speed_index as f64 + 1.0) / 8.0
            + if c.belt.as_str() == "unbelted" {
                0.2
            } else {
                0.0
            }
            + rng.random_range(0.0..0.1);
        let raw: Vec<f64> = (0..7)
            .map(|k| (-(k as f64 - 6.0 * sev).powi(2) / 2.0).exp() + 1e-3)
            .collect();
        let t: f64 = raw.iter().sum();
        let mut sv = [0.0; 7];
        for k in 0..7 {
            sv[k] = raw[k] / t;
        }
        s.push(sv);
    }
    let sum: f64 = p.iter().sum();
    let p: Vec<f64> = p.into_iter().map(|x| x / sum).collect();
    Fixture {
        cases,
        p,
        s,
        belt_rate: [("driver", p_belt[0]), ("right_front", p_belt[1])]
            .into_iter()
            .collect(),
    }
}

fn key_columns(cases: &[Case]) -> Vec<Column> {
    let s = |f: &dyn Fn(&Case) -> &'static str| cases.iter().map(f).collect::<Vec<_>>();
    vec![
        Column::new(
            "case_id".into(),
            cases.iter().map(|c| c.case_id).collect::<Vec<_>>(),
        ),
        Column::new("mode".into(), s(&|c| c.crash.mode.as_str())),
        Column::new("vehicle".into(), s(&|c| c.crash.vehicle.as_str())),
        Column::new("partner".into(), s(&|c| c.crash.partner.as_str())),
        Column::new(
            "speed_index".into(),
            cases
                .iter()
                .map(|c| c.crash.speed_index as u32)
                .collect::<Vec<_>>(),
        ),
        Column::new("seat".into(), s(&|c| c.seat.as_str())),
        Column::new("size".into(), s(&|c| c.size.as_str())),
        Column::new("belt".into(), s(&|c| c.belt.as_str())),
        Column::new("airbag".into(), s(&|c| c.airbag.as_str())),
    ]
}

impl Fixture {
    pub fn case_weights(&self) -> DataFrame {
        let mut cols = key_columns(&self.cases);
        cols.push(Column::new(
            "impact_speed_kph".into(),
            self.cases
                .iter()
                .map(|c| 16.0 + 10.0 * c.crash.speed_index as f64)
                .collect::<Vec<_>>(),
        ));
        cols.push(Column::new(
            "delta_v_kph".into(),
            self.cases
                .iter()
                .map(|c| 14.0 + 9.0 * c.crash.speed_index as f64)
                .collect::<Vec<_>>(),
        ));
        cols.push(Column::new("p".into(), self.p.clone()));
        cols.push(Column::new(
            "annual_occupants".into(),
            self.p.iter().map(|p| p * N).collect::<Vec<_>>(),
        ));
        DataFrame::new_infer_height(cols).unwrap()
    }

    pub fn harm_vectors(&self) -> DataFrame {
        let mut cols = key_columns(&self.cases);
        for k in 0..7 {
            cols.push(Column::new(
                format!("s{k}").into(),
                self.s.iter().map(|s| s[k]).collect::<Vec<_>>(),
            ));
        }
        cols.push(Column::new(
            "governing".into(),
            self.cases.iter().map(|_| "head").collect::<Vec<_>>(),
        ));
        DataFrame::new_infer_height(cols).unwrap()
    }

    /// Expected occupants per AIS level of the cases `keep` selects, recomputed by plain loops.
    pub fn expected(&self, keep: impl Fn(&Case) -> bool) -> ([f64; 7], f64) {
        let mut out = [0.0; 7];
        let mut total = 0.0;
        for ((c, p), s) in self.cases.iter().zip(&self.p).zip(&self.s) {
            if keep(c) {
                total += p * N;
                for k in 0..7 {
                    out[k] += p * N * s[k];
                }
            }
        }
        (out, total)
    }

    /// A field table in the `field_mais` schema: the model's own shares perturbed, with SEs.
    pub fn field_mais(&self, seed: u64) -> DataFrame {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let groups: Vec<(&str, &str, &str)> = vec![
            ("all", "all", "all"),
            ("single", "all", "all"),
            ("headon", "all", "all"),
            ("all", "car", "all"),
            ("all", "ltv", "all"),
            ("single", "car", "all"),
            ("single", "ltv", "all"),
            ("headon", "car", "all"),
            ("headon", "ltv", "all"),
            ("headon", "car", "car"),
            ("headon", "car", "ltv"),
            ("headon", "ltv", "car"),
            ("headon", "ltv", "ltv"),
        ];
        let (mut m, mut v, mut w, mut mais) = (vec![], vec![], vec![], vec![]);
        let (mut share, mut se, mut lo, mut hi, mut occ, mut rows, mut unk) =
            (vec![], vec![], vec![], vec![], vec![], vec![], vec![]);
        let (mut ge_share, mut ge_se_v, mut ge_lo, mut ge_hi) = (vec![], vec![], vec![], vec![]);
        for (gm, gv, gw) in groups {
            let (e, t) = self.expected(|c| {
                (gm == "all" || c.crash.mode.as_str() == gm)
                    && (gv == "all" || c.crash.vehicle.as_str() == gv)
                    && (gw == "all" || c.crash.partner.as_str() == gw)
            });
            let noisy: Vec<f64> = e
                .iter()
                .map(|x| x / t * rng.random_range(0.7..1.3))
                .collect();
            let sum: f64 = noisy.iter().sum();
            for k in 0..7 {
                let ge = noisy[k..].iter().sum::<f64>() / sum;
                let ge_se = 0.1 * ge * (1.0 - ge) + 1e-4;
                ge_share.push(ge);
                ge_se_v.push(ge_se);
                ge_lo.push((ge - 2.0 * ge_se).max(0.0));
                ge_hi.push((ge + 2.0 * ge_se).min(1.0));
                let sh = noisy[k] / sum;
                let s_e = 0.15 * sh + 1e-4;
                m.push(gm);
                v.push(gv);
                w.push(gw);
                mais.push(k as i32);
                share.push(sh);
                se.push(s_e);
                lo.push((sh - 2.0 * s_e).max(0.0));
                hi.push(sh + 2.0 * s_e);
                occ.push(t * sh);
                rows.push(100i64);
                unk.push(0.03);
            }
        }
        df!("mode" => m, "vehicle" => v, "partner" => w, "mais" => mais, "share" => share,
            "share_se" => se, "ci_lo" => lo, "ci_hi" => hi, "annual_occupants" => occ,
            "rows" => rows, "unknown_share" => unk, "at_least_share" => ge_share,
            "at_least_se" => ge_se_v, "at_least_ci_lo" => ge_lo, "at_least_ci_hi" => ge_hi)
        .unwrap()
    }
}

/// Rows of a long harm-style table as a map (mode, vehicle, partner, mais) → (value, share).
/// (mode, vehicle, partner, mais) of a long table.
pub type GroupLevel = (String, String, String, i32);

pub fn harm_map(df: &DataFrame) -> HashMap<GroupLevel, (f64, Option<f64>, f64)> {
    let s = |c: &str| {
        df.column(c)
            .unwrap()
            .str()
            .unwrap()
            .iter()
            .map(|x| x.unwrap().to_string())
            .collect::<Vec<_>>()
    };
    let f = |c: &str| {
        df.column(c)
            .unwrap()
            .cast(&DataType::Float64)
            .unwrap()
            .f64()
            .unwrap()
            .iter()
            .collect::<Vec<_>>()
    };
    let (m, v, w) = (s("mode"), s("vehicle"), s("partner"));
    let mais: Vec<i32> = df
        .column("mais")
        .unwrap()
        .cast(&DataType::Int32)
        .unwrap()
        .i32()
        .unwrap()
        .iter()
        .map(|x| x.unwrap())
        .collect();
    let (e, sh, g) = (f("expected_occupants"), f("share"), f("group_occupants"));
    (0..df.height())
        .map(|i| {
            (
                (m[i].clone(), v[i].clone(), w[i].clone(), mais[i]),
                (e[i].unwrap(), sh[i], g[i].unwrap()),
            )
        })
        .collect()
}

pub fn partner_of(c: &Case) -> &'static str {
    match c.crash.partner {
        Partner::None => "all",
        p => p.as_str(),
    }
}
