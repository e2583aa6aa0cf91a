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
/// The fixture's accident years (inside the embedded calibration table's fit years).
pub const YEARS: &str = "2005-2006";
/// The dose-response bands of the default `[validation]` settings.
pub const BANDS: [&str; 4] = ["0-24", "25-39", "40-54", "55+"];

/// Every stage table the harm stage reads.
pub struct Tables {
    pub case_weights: DataFrame,
    pub harm_vectors: DataFrame,
    pub field_mais: DataFrame,
    pub field_dose: DataFrame,
    pub case_bands: DataFrame,
}

impl Tables {
    pub fn inputs<'a>(
        &'a self,
        calibration: &'a fsm::field_fit::FieldCalibration,
    ) -> fsm::harm::HarmInputs<'a> {
        fsm::harm::HarmInputs {
            case_weights: &self.case_weights,
            harm_vectors: &self.harm_vectors,
            field_mais: &self.field_mais,
            field_dose: &self.field_dose,
            case_bands: &self.case_bands,
            calibration,
        }
    }
}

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
    let p_age = dist(&mut rng, 3);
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
        let age = idx(c.age.as_str(), &["13-34", "35-59", "60+"]);
        p.push(
            p_mode[m]
                * pv
                * p_speed[&(m, v, w)][c.crash.speed_index]
                * p_seat[v][seat]
                * p_size[seat][size]
                * belt
                * bag
                * p_age[age],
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
        Column::new("age".into(), s(&|c| c.age.as_str())),
    ]
}

impl Fixture {
    /// Every input table, the field tables drawn with `seed`.
    pub fn tables(&self, seed: u64) -> Tables {
        Tables {
            case_weights: self.case_weights(),
            harm_vectors: self.harm_vectors(),
            field_mais: self.field_mais(seed),
            field_dose: self.field_dose(),
            case_bands: self.case_bands(),
        }
    }

    /// A case's band fractions: speed index i sits mostly in band ⌊i/3⌋, a third of it in the
    /// next band up (the top band keeps all).
    pub fn band_fractions(&self, c: &Case) -> [f64; 4] {
        let b = (c.crash.speed_index / 3).min(3);
        let mut f = [0.0; 4];
        if b == 3 {
            f[3] = 1.0;
        } else {
            f[b] = 2.0 / 3.0;
            f[b + 1] = 1.0 / 3.0;
        }
        f
    }

    /// `case_bands` of one sample `all`.
    pub fn case_bands(&self) -> DataFrame {
        let (mut id, mut band, mut p, mut frac, mut pb) = (vec![], vec![], vec![], vec![], vec![]);
        for (c, pi) in self.cases.iter().zip(&self.p) {
            for (b, fb) in self.band_fractions(c).iter().enumerate() {
                id.push(c.case_id as i32);
                band.push(BANDS[b]);
                p.push(*pi);
                frac.push(*fb);
                pb.push(pi * fb);
            }
        }
        let n = id.len();
        df!(
            "sample" => vec!["all"; n],
            "years" => vec![YEARS; n],
            "case_id" => id,
            "band" => band,
            "p" => p,
            "environment_occupants" => vec![N; n],
            "fraction" => frac,
            "p_band" => pb,
        )
        .unwrap()
    }

    /// `field_dose` rows of every band (and `all`) × belt (and `all`), both air bag states and
    /// vehicles marginalised, for MAIS 1+, MAIS 3+ and death: share 5% ± 2%.
    pub fn field_dose(&self) -> DataFrame {
        let mut rows: Vec<(String, &str, &str)> = Vec::new();
        for b in BANDS.iter().copied().chain(["all"]) {
            for belt in ["belted", "unbelted", "all"] {
                for outcome in ["mais1plus", "mais3plus", "death"] {
                    rows.push((b.to_string(), belt, outcome));
                }
            }
        }
        let n = rows.len();
        df!(
            "sample" => vec!["all"; n],
            "years" => vec![YEARS; n],
            "band" => rows.iter().map(|r| r.0.clone()).collect::<Vec<_>>(),
            "band_lo_kph" => vec![None::<f64>; n],
            "band_hi_kph" => vec![None::<f64>; n],
            "belt" => rows.iter().map(|r| r.1).collect::<Vec<_>>(),
            "airbag" => vec!["all"; n],
            "vehicle" => vec!["all"; n],
            "outcome" => rows.iter().map(|r| r.2).collect::<Vec<_>>(),
            "share" => vec![0.05; n],
            "se" => vec![0.01; n],
            "ci_lo" => vec![0.03; n],
            "ci_hi" => vec![0.07; n],
            "rows" => vec![500i64; n],
            "events" => vec![25i64; n],
            "annual_occupants" => vec![1000.0; n],
            "unknown_share" => vec![0.0; n],
        )
        .unwrap()
    }

    /// The field's unbelted/belted ratios as the stats stage writes them (`field_belt_ratio`):
    /// every band and `all`, MAIS 3+ and death, the shares' ratio 1 with a wide interval.
    pub fn field_belt_ratio(&self) -> DataFrame {
        let mut rows: Vec<(String, &str)> = Vec::new();
        for b in BANDS.iter().copied().chain(["all"]) {
            for outcome in ["mais3plus", "death"] {
                rows.push((b.to_string(), outcome));
            }
        }
        let n = rows.len();
        df!(
            "sample" => vec!["all"; n],
            "years" => vec![YEARS; n],
            "band" => rows.iter().map(|r| r.0.clone()).collect::<Vec<_>>(),
            "outcome" => rows.iter().map(|r| r.1).collect::<Vec<_>>(),
            "ratio" => vec![Some(1.0); n],
            "se_log" => vec![Some(0.3); n],
            "ci_lo" => vec![Some(0.55); n],
            "ci_hi" => vec![Some(1.8); n],
            "rows_unbelted" => vec![500i64; n],
            "rows_belted" => vec![500i64; n],
        )
        .unwrap()
    }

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
        let n = m.len();
        df!("sample" => vec!["all"; n], "years" => vec![YEARS; n],
            "mode" => m, "vehicle" => v, "partner" => w, "mais" => mais, "share" => share,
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
