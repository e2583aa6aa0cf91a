//! The statistics stage end to end on a planted design: a synthetic occupant table in the ingest
//! schema, drawn from known distributions, run through `stats::run`; every output is checked
//! against an independent recomputation (Polars group-bys on the input, statrs CDFs on the
//! published parameters) or against the planted truth.

use crate::common::columns::{f64s, strs};

use fsm::domain::{GridLevels, Label};
use fsm::stats::{self, DeltaVSource, StatsSettings};
use indicatif::ProgressBar;
use polars::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use statrs::distribution::{ContinuousCDF, Gamma, LogNormal, Normal, Weibull};
use std::collections::HashMap;

/// Planted truth of the synthetic design.
const P_HEADON: f64 = 0.35;
const P_LTV: f64 = 0.4;

fn planted(n_clusters: usize, seed: u64) -> DataFrame {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut c: HashMap<&str, Vec<Option<String>>> = HashMap::new();
    let (mut year, mut psu, mut caseno, mut ratwgt) = (vec![], vec![], vec![], vec![]);
    let (mut dv, mut band, mut height, mut mais) = (vec![], vec![], vec![], vec![]);
    let u = |rng: &mut ChaCha8Rng| rng.random_range(1e-9..1.0 - 1e-9);
    let dv_single_car = LogNormal::new(3.0, 0.5).unwrap();
    let dv_single_ltv = Weibull::new(2.2, 32.0).unwrap();
    let dv_headon = Gamma::new(4.0, 1.0 / 9.0).unwrap();
    let h_f = Normal::new(163.0, 6.5).unwrap();
    let h_m = Normal::new(177.5, 7.5).unwrap();
    for cl in 0..n_clusters {
        // Cluster effects: weights and injury risk vary between PSUs (intra-cluster correlation).
        let base_w = 20.0 * (rng.random::<f64>() * 3.0).exp();
        let risk = rng.random_range(0.0..0.4);
        for k in 0..rng.random_range(20..60) {
            year.push(2005 + (cl % 2) as i32);
            psu.push((cl / 2) as i32);
            caseno.push(k);
            ratwgt.push(base_w * (0.5 + rng.random::<f64>()));
            let headon = rng.random::<f64>() < P_HEADON;
            let ltv = rng.random::<f64>() < P_LTV;
            let partner = if headon {
                if rng.random::<f64>() < 0.5 {
                    "ltv"
                } else {
                    "car"
                }
            } else {
                "none"
            };
            let seat = if rng.random::<f64>() < if ltv { 0.7 } else { 0.8 } {
                "driver"
            } else {
                "right_front"
            };
            let belt = match rng.random::<f64>() {
                x if x < 0.1 => None,
                x if x < if seat == "driver" { 0.8 } else { 0.7 } => Some("belted"),
                _ => Some("unbelted"),
            };
            let airbag = match rng.random::<f64>() {
                x if x < 0.05 => None,
                x if x < if ltv { 0.6 } else { 0.85 } => Some("available"),
                _ => Some("unavailable"),
            };
            let female = rng.random::<f64>() < if seat == "driver" { 0.4 } else { 0.6 };
            let sex = match rng.random::<f64>() {
                x if x < 0.05 => None,
                _ => Some(if female { "female" } else { "male" }),
            };
            let stature = if female {
                h_f.inverse_cdf(u(&mut rng))
            } else {
                h_m.inverse_cdf(u(&mut rng))
            };
            height.push((rng.random::<f64>() > 0.3).then_some(stature.round()));
            let x = match (headon, ltv) {
                (false, false) => dv_single_car.inverse_cdf(u(&mut rng)),
                (false, true) => dv_single_ltv.inverse_cdf(u(&mut rng)),
                _ => dv_headon.inverse_cdf(u(&mut rng)),
            };
            // 60% exact, 25% only the DVEST band, 15% unknown.
            let r: f64 = rng.random();
            let b = match x {
                x if x < 10.0 => 1,
                x if x < 25.0 => 2,
                x if x < 40.0 => 3,
                x if x < 55.0 => 4,
                _ => 5,
            };
            dv.push((r < 0.6).then_some(x));
            band.push((0.6..0.85).contains(&r).then_some(b));
            let m = match rng.random::<f64>() {
                y if y < 0.04 => None,
                y if y < 0.06 => Some(7),
                y if y < 0.06 + risk => Some(rng.random_range(2..=6)),
                y if y < 0.5 => Some(1),
                _ => Some(0),
            };
            mais.push(m);
            for (name, v) in [
                ("mode", Some(if headon { "headon" } else { "single" })),
                ("vehicle", Some(if ltv { "ltv" } else { "car" })),
                ("partner", Some(partner)),
                ("seat", Some(seat)),
                ("belt", belt),
                ("airbag", airbag),
                ("sex", sex),
            ] {
                c.entry(name).or_default().push(v.map(str::to_string));
            }
        }
    }
    let n = year.len();
    let s = |name: &str| Column::new(name.into(), c[name].clone());
    DataFrame::new(
        n,
        vec![
            Column::new("year".into(), year),
            Column::new("psu".into(), psu),
            Column::new("caseno".into(), caseno),
            Column::new("vehno".into(), vec![1i32; n]),
            Column::new("occno".into(), vec![1i32; n]),
            Column::new("ratwgt".into(), ratwgt),
            s("mode"),
            s("vehicle"),
            s("partner"),
            s("seat"),
            s("belt"),
            s("airbag"),
            Column::new("delta_v_kph".into(), dv),
            Column::new("dv_est_band".into(), band),
            Column::new("height_cm".into(), height),
            s("sex"),
            // every age band occurs
            Column::new(
                "age".into(),
                (0..n)
                    .map(|i| Some(13 + (i * 17 % 70) as i32))
                    .collect::<Vec<_>>(),
            ),
            Column::new("mais".into(), mais),
            Column::new("fatal".into(), vec![Some(false); n]),
            Column::new("crush_extent".into(), vec![Some(2i32); n]),
            // No case stratum: each year's rows are one stratum (`unknown`), clusters (year, PSU).
            Column::new("stratif".into(), vec![None::<&str>; n]),
        ],
    )
    .unwrap()
}

fn try_run(
    df: &DataFrame,
    s: &StatsSettings,
    pf: Option<&DataFrame>,
) -> Result<stats::StatsTables, stats::StatsError> {
    let v = fsm::vehicle::VehicleSettings::default();
    let speeds = stats::speed::Speeds {
        single: v.barrier_speeds_kph.clone(),
        headon: v.headon_speeds_kph.clone(),
    };
    let years: fsm::years::Years = "2005-2006".parse().unwrap();
    let validation = stats::ValidationSettings::default();
    let inputs = stats::StatsInputs {
        occupants: df,
        pulse_features: pf,
        years: &years,
        validation: &validation,
        impact_speeds: &speeds,
        unknown_delta_v_scale: 1.0,
    };
    stats::run(s, &GridLevels::default(), &inputs, &ProgressBar::hidden())
}

fn run(df: &DataFrame, s: &StatsSettings, pf: Option<&DataFrame>) -> stats::StatsTables {
    try_run(df, s, pf).unwrap()
}

#[test]
fn case_weights_cover_the_grid_summing_to_one_and_equal_the_product_of_the_cpt() {
    let df = planted(60, 1);
    let t = run(&df, &StatsSettings::default(), None);
    let w = &t.case_weights;
    assert_eq!(w.height(), GridLevels::default().cases().len());
    let names: Vec<&str> = w.get_column_names().iter().map(|s| s.as_str()).collect();
    assert_eq!(
        names,
        [
            "case_id",
            "mode",
            "vehicle",
            "partner",
            "speed_index",
            "impact_speed_kph",
            "delta_v_kph",
            "severity_lo_kph",
            "severity_hi_kph",
            "seat",
            "size",
            "belt",
            "airbag",
            "age",
            "p",
            "annual_occupants"
        ]
    );
    let p: Vec<f64> = f64s(w, "p").into_iter().map(Option::unwrap).collect();
    assert!(p.iter().all(|&x| x >= 0.0));
    assert!((p.iter().sum::<f64>() - 1.0).abs() <= 1e-12);
    // annual_occupants = p · Σ RATWGT / years.
    let n = df.column("ratwgt").unwrap().f64().unwrap().sum().unwrap() / 2.0;
    let ann = f64s(w, "annual_occupants");
    assert!(p
        .iter()
        .zip(&ann)
        .all(|(p, a)| (p * n - a.unwrap()).abs() <= 1e-9 * n));

    // p_i = product of the seven factors read back from cpt.parquet.
    let cpt = &t.cpt;
    let (f, g, l) = (strs(cpt, "factor"), strs(cpt, "given"), strs(cpt, "level"));
    let prob = f64s(cpt, "probability");
    let lookup: HashMap<(String, String, String), f64> = (0..cpt.height())
        .map(|i| ((f[i].clone(), g[i].clone(), l[i].clone()), prob[i].unwrap()))
        .collect();
    let cases = GridLevels::default().cases();
    let ids: Vec<Option<f64>> = f64s(w, "case_id");
    for (i, c) in cases.iter().enumerate() {
        assert_eq!(ids[i], Some(c.case_id as f64));
        let (m, v, pa) = (
            c.crash.mode.as_str(),
            c.crash.vehicle.as_str(),
            c.crash.partner.as_str(),
        );
        let get = |f: &str, g: String, l: String| lookup[&(f.to_string(), g, l)];
        let expect = get("mode", String::new(), m.into())
            * get("vehicle_partner", format!("mode={m}"), format!("{v},{pa}"))
            * get(
                "speed",
                format!("mode={m},vehicle={v},partner={pa}"),
                c.crash.speed_index.to_string(),
            )
            * get("seat", format!("vehicle={v}"), c.seat.as_str().into())
            * get("size", format!("seat={}", c.seat), c.size.as_str().into())
            * get("belt", format!("seat={}", c.seat), c.belt.as_str().into())
            * get(
                "airbag",
                format!("seat={},vehicle={v}", c.seat),
                c.airbag.as_str().into(),
            )
            * get(
                "age",
                format!("seat={},belt={}", c.seat, c.belt),
                c.age.as_str().into(),
            );
        assert!((expect - p[i]).abs() <= 1e-15, "case {}", c.case_id);
    }
}

/// Weighted shares recomputed with Polars group-bys, independently of the stage's code.
fn direct_shares(
    df: &DataFrame,
    by: &[&str],
    target: &str,
) -> HashMap<(String, String), (f64, f64)> {
    // A constant key stands in for "no conditioning".
    let df = &df
        .clone()
        .lazy()
        .with_column(lit("").alias("one"))
        .collect()
        .unwrap();
    let grp: Vec<&str> = if by.is_empty() {
        vec!["one"]
    } else {
        by.to_vec()
    };
    let mut keys: Vec<Expr> = grp.iter().map(|c| col(*c)).collect();
    keys.push(col(target));
    let cell = df
        .clone()
        .lazy()
        .group_by(grp.iter().map(|c| col(*c)).collect::<Vec<_>>())
        .agg([
            col("ratwgt")
                .filter(col(target).is_not_null())
                .sum()
                .alias("known"),
            col("ratwgt").sum().alias("all"),
        ]);
    let lvl = df
        .clone()
        .lazy()
        .filter(col(target).is_not_null())
        .group_by(keys)
        .agg([col("ratwgt").sum().alias("w")]);
    let on: Vec<Expr> = grp.iter().map(|c| col(*c)).collect();
    let j = lvl
        .join(cell, on.clone(), on, JoinArgs::new(JoinType::Left))
        .collect()
        .unwrap();
    let mut out = HashMap::new();
    let lv = strs(&j, target);
    let (w, known, all) = (f64s(&j, "w"), f64s(&j, "known"), f64s(&j, "all"));
    let by_vals: Vec<Vec<String>> = by.iter().map(|c| strs(&j, c)).collect();
    for i in 0..j.height() {
        let given = by
            .iter()
            .zip(&by_vals)
            .map(|(c, v)| format!("{c}={}", v[i]))
            .collect::<Vec<_>>()
            .join(",");
        out.insert(
            (given, lv[i].clone()),
            (
                w[i].unwrap() / known[i].unwrap(),
                1.0 - known[i].unwrap() / all[i].unwrap(),
            ),
        );
    }
    out
}

#[test]
fn every_discrete_factor_reproduces_a_direct_weighted_recomputation() {
    let df = planted(60, 2);
    let mut s = StatsSettings::default();
    // A richer conditioning set than the paper's, as a setting.
    s.conditioning.belt = vec![stats::Var::Seat, stats::Var::Vehicle];
    let t = run(&df, &s, None);
    let cpt = &t.cpt;
    let (f, g, l) = (strs(cpt, "factor"), strs(cpt, "given"), strs(cpt, "level"));
    let (p, unk) = (f64s(cpt, "probability"), f64s(cpt, "unknown_share"));
    let fallback: Vec<bool> = cpt
        .column("fallback")
        .unwrap()
        .bool()
        .unwrap()
        .iter()
        .map(|v| v.unwrap())
        .collect();
    let mut vp = df.clone();
    let joined: Vec<String> = strs(&df, "vehicle")
        .iter()
        .zip(strs(&df, "partner"))
        .map(|(v, p)| format!("{v},{p}"))
        .collect();
    vp.with_column(Column::new("vehicle_partner".into(), joined))
        .unwrap();
    let mut ab = df.clone();
    let bands: Vec<Option<&str>> = df
        .column("age")
        .unwrap()
        .i32()
        .unwrap()
        .iter()
        .map(|a| a.map(|a| fsm::domain::AgeBand::of_years(a as u8).as_str()))
        .collect();
    ab.with_column(Column::new("age".into(), bands)).unwrap();
    // age is conditioned on belt: rows of unknown belt are in no cell of it
    let ab = ab
        .lazy()
        .filter(col("belt").is_not_null())
        .collect()
        .unwrap();
    let mut checked = 0;
    for (factor, by, target, frame) in [
        ("mode", vec![], "mode", &df),
        ("vehicle_partner", vec!["mode"], "vehicle_partner", &vp),
        ("seat", vec!["vehicle"], "seat", &df),
        ("belt", vec!["seat", "vehicle"], "belt", &df),
        ("airbag", vec!["seat", "vehicle"], "airbag", &df),
        ("age", vec!["seat", "belt"], "age", &ab),
    ] {
        let direct = direct_shares(frame, &by, target);
        let rows: Vec<usize> = (0..cpt.height()).filter(|&i| f[i] == factor).collect();
        assert!(!rows.is_empty());
        let mut sums: HashMap<&str, f64> = HashMap::new();
        for i in rows {
            assert!(!fallback[i], "{factor} {} fell back", g[i]);
            let (dp, du) = direct[&(g[i].clone(), l[i].clone())];
            assert!(
                (p[i].unwrap() - dp).abs() < 1e-12,
                "{factor} {} {}",
                g[i],
                l[i]
            );
            assert!(
                (unk[i].unwrap() - du).abs() < 1e-12,
                "{factor} {} unknown share",
                g[i]
            );
            *sums.entry(&g[i]).or_default() += p[i].unwrap();
            checked += 1;
        }
        assert!(sums.values().all(|s| (s - 1.0).abs() < 1e-12));
    }
    // mode 2 + vehicle_partner 6 + seat 4 + belt 8 + airbag 8 + age 12.
    assert_eq!(checked, 40);
}

fn parse_params(s: &str) -> Vec<f64> {
    s.split(',')
        .map(|kv| kv.split('=').nth(1).unwrap().parse().unwrap())
        .collect()
}

#[test]
fn fitted_factors_are_cdf_differences_of_the_chosen_fits_over_midpoint_bins() {
    let df = planted(80, 3);
    let t = run(&df, &StatsSettings::default(), None);
    let fits = &t.pdf_fits;
    let chosen: Vec<bool> = fits
        .column("chosen")
        .unwrap()
        .bool()
        .unwrap()
        .iter()
        .map(|v| v.unwrap())
        .collect();
    let (group, family, params) = (
        strs(fits, "group"),
        strs(fits, "family"),
        strs(fits, "parameters"),
    );
    let variable = strs(fits, "variable");
    let mut best: HashMap<String, (String, Vec<f64>)> = HashMap::new();
    for i in 0..fits.height() {
        if chosen[i] {
            best.insert(
                format!("{}|{}", variable[i], group[i]),
                (family[i].clone(), parse_params(&params[i])),
            );
        }
    }
    // 4 delta-V groups (mode × vehicle) and 2 stature groups (seat), one chosen each.
    assert_eq!(best.len(), 6);
    // The planted families are recovered where the data say so clearly.
    assert_eq!(best["delta_v_kph|mode=single,vehicle=car"].0, "lognormal");
    let ln = &best["delta_v_kph|mode=single,vehicle=car"].1;
    let n_eff = (0..fits.height())
        .find(|&i| group[i] == "mode=single,vehicle=car")
        .map(|i| f64s(fits, "effective_n")[i].unwrap())
        .unwrap();
    // Within 4 standard errors of the planted μ = 3, σ = 0.5 (SE σ/√n_eff and σ/√(2 n_eff)).
    let se = 0.5 / n_eff.sqrt();
    assert!(
        (ln[0] - 3.0).abs() < 4.0 * se && (ln[1] - 0.5).abs() < 4.0 * se,
        "{ln:?}, n_eff {n_eff}"
    );
    assert_eq!(best["delta_v_kph|mode=single,vehicle=ltv"].0, "weibull");
    assert_eq!(best["delta_v_kph|mode=headon,vehicle=car"].0, "gamma");

    let cpt = &t.cpt;
    let (f, g, margin) = (strs(cpt, "factor"), strs(cpt, "given"), strs(cpt, "margin"));
    let (p, lo, hi, value) = (
        f64s(cpt, "probability"),
        f64s(cpt, "bin_lo"),
        f64s(cpt, "bin_hi"),
        f64s(cpt, "value"),
    );
    let check = f64s(cpt, "quadrature_check");
    let src = strs(cpt, "delta_v_source");
    let mut by_given: HashMap<String, Vec<usize>> = HashMap::new();
    for i in 0..cpt.height() {
        if f[i] == "speed" || f[i] == "size" {
            by_given
                .entry(format!("{}|{}", f[i], g[i]))
                .or_default()
                .push(i);
        }
    }
    assert_eq!(by_given.len(), 6 + 2);
    for (key, idx) in &by_given {
        let is_speed = key.starts_with("speed");
        let (fam, par) = &best[&format!(
            "{}|{}",
            if is_speed { "delta_v_kph" } else { "height_cm" },
            margin[idx[0]]
        )];
        let cdf = |x: f64| -> f64 {
            if x == f64::INFINITY {
                return 1.0;
            }
            if x == f64::NEG_INFINITY || (is_speed && x == 0.0) {
                return 0.0;
            }
            match fam.as_str() {
                "lognormal" => LogNormal::new(par[0], par[1]).unwrap().cdf(x),
                "weibull" => Weibull::new(par[0], par[1]).unwrap().cdf(x),
                "gamma" => Gamma::new(par[0], 1.0 / par[1]).unwrap().cdf(x),
                "normal" => Normal::new(par[0], par[1]).unwrap().cdf(x),
                _ => {
                    par[0] * Normal::new(par[1], par[2]).unwrap().cdf(x)
                        + (1.0 - par[0]) * Normal::new(par[3], par[4]).unwrap().cdf(x)
                }
            }
        };
        let mut vals: Vec<(f64, f64, f64)> = idx
            .iter()
            .map(|&i| (value[i].unwrap(), lo[i].unwrap(), hi[i].unwrap()))
            .collect();
        vals.sort_by(|a, b| a.0.total_cmp(&b.0));
        // Edges at the midpoints; first from 0 (speed) or −∞ (size), last to ∞.
        assert_eq!(vals[0].1, if is_speed { 0.0 } else { f64::NEG_INFINITY });
        assert_eq!(vals.last().unwrap().2, f64::INFINITY);
        for w in vals.windows(2) {
            assert!((w[0].2 - 0.5 * (w[0].0 + w[1].0)).abs() < 1e-12 && w[0].2 == w[1].1);
        }
        let total: f64 = idx.iter().map(|&i| p[i].unwrap()).sum();
        assert!((total - 1.0).abs() < 1e-14, "{key}: {total}");
        for &i in idx {
            let direct = cdf(hi[i].unwrap()) - cdf(lo[i].unwrap());
            assert!(
                (p[i].unwrap() - direct).abs() < 1e-9,
                "{key}: {} vs {direct}",
                p[i].unwrap()
            );
            assert!(check[i].unwrap() <= 1e-9);
            if is_speed {
                assert_eq!(src[i], "momentum_standin");
            }
        }
    }
    // Size bins split at the dummy-stature midpoints 163 and 181.5 cm.
    let edges: Vec<f64> = (0..cpt.height())
        .filter(|&i| f[i] == "size")
        .filter_map(|i| hi[i])
        .collect();
    assert!(edges.contains(&163.0) && edges.contains(&181.5));
    // One chart per fit group, each a plot of the fitted PDF over the weighted histogram.
    assert_eq!(t.charts.len(), 6);
    for (name, svg) in &t.charts {
        assert!(name.ends_with(".svg") && svg.starts_with("<svg"), "{name}");
        assert!(svg.contains("weighted histogram"), "{name}");
        assert!(svg.contains("chosen"), "{name}");
    }
}

#[test]
fn small_cells_fall_back_to_the_parent_margin_and_say_so() {
    let df = planted(40, 4);
    // Far more rows than any cell has: every conditional cell falls back to the root margin.
    let s = StatsSettings {
        min_cell_rows: 1_000_000,
        min_fit_rows: 1_000_000,
        ..Default::default()
    };
    let t = run(&df, &s, None);
    let cpt = &t.cpt;
    let (f, g, margin, l) = (
        strs(cpt, "factor"),
        strs(cpt, "given"),
        strs(cpt, "margin"),
        strs(cpt, "level"),
    );
    let fallback: Vec<bool> = cpt
        .column("fallback")
        .unwrap()
        .bool()
        .unwrap()
        .iter()
        .map(|v| v.unwrap())
        .collect();
    let p = f64s(cpt, "probability");
    let belt_driver = (0..cpt.height())
        .find(|&i| f[i] == "belt" && g[i] == "seat=driver" && l[i] == "belted")
        .unwrap();
    let belt_rf = (0..cpt.height())
        .find(|&i| f[i] == "belt" && g[i] == "seat=right_front" && l[i] == "belted")
        .unwrap();
    assert!(fallback[belt_driver] && margin[belt_driver].is_empty());
    assert_eq!(p[belt_driver], p[belt_rf]);
    // The fitted factors fit a single root group.
    assert_eq!(t.pdf_fits.height(), 3 + 3);
    assert!(strs(&t.pdf_fits, "group").iter().all(String::is_empty));
    let w = f64s(&t.case_weights, "p");
    assert!((w.iter().map(|x| x.unwrap()).sum::<f64>() - 1.0).abs() <= 1e-12);
}

#[test]
fn field_tables_have_seven_shares_per_group_with_design_based_errors() {
    let df = planted(60, 5);
    let t = run(&df, &StatsSettings::default(), None);
    let fm = &t.field_mais;
    assert_eq!(fm.height(), 13 * 7);
    let names: Vec<&str> = fm.get_column_names().iter().map(|s| s.as_str()).collect();
    assert_eq!(
        names,
        [
            "sample",
            "years",
            "mode",
            "vehicle",
            "partner",
            "mais",
            "share",
            "share_se",
            "ci_lo",
            "ci_hi",
            "annual_occupants",
            "rows",
            "unknown_share",
            "at_least_share",
            "at_least_se",
            "at_least_ci_lo",
            "at_least_ci_hi"
        ]
    );
    let (m, v, pa) = (strs(fm, "mode"), strs(fm, "vehicle"), strs(fm, "partner"));
    let (share, se, rows) = (f64s(fm, "share"), f64s(fm, "share_se"), f64s(fm, "rows"));
    let mut sums: HashMap<String, f64> = HashMap::new();
    let mut ratio = Vec::new();
    for i in 0..fm.height() {
        if m[i] == "single" {
            assert_eq!(pa[i], "all");
        }
        *sums
            .entry(format!("{}{}{}", m[i], v[i], pa[i]))
            .or_default() += share[i].unwrap();
        let naive = fsm::stats::survey::naive_se(share[i].unwrap(), {
            let key = (m[i].clone(), v[i].clone(), pa[i].clone());
            (0..fm.height())
                .filter(|&j| (m[j].clone(), v[j].clone(), pa[j].clone()) == key)
                .map(|j| rows[j].unwrap())
                .sum::<f64>() as usize
        });
        if share[i].unwrap() > 0.01 {
            ratio.push(se[i].unwrap() / naive);
        }
    }
    assert_eq!(sums.len(), 13);
    assert!(sums.values().all(|s| (s - 1.0).abs() < 1e-12));
    // Unequal weights alone inflate the SE by the Kish factor √(n Σw² / (Σw)²); clustered
    // risks add to it. The design SE must differ from the naive one by at least that much.
    let w: Vec<f64> = df
        .column("ratwgt")
        .unwrap()
        .f64()
        .unwrap()
        .iter()
        .map(|v| v.unwrap())
        .collect();
    let kish = (w.len() as f64 * w.iter().map(|x| x * x).sum::<f64>()
        / w.iter().sum::<f64>().powi(2))
    .sqrt();
    assert!(kish > 1.2, "planted design too mild: {kish}");
    let mean_ratio = ratio.iter().sum::<f64>() / ratio.len() as f64;
    assert!(
        mean_ratio > 0.95 * kish,
        "design/naive SE ratio {mean_ratio}, Kish factor {kish}"
    );
    // The overall MAIS 0 share equals a direct weighted recomputation.
    let known = df
        .clone()
        .lazy()
        .filter(col("mais").lt_eq(lit(6)))
        .collect()
        .unwrap();
    let w0: f64 = known
        .clone()
        .lazy()
        .filter(col("mais").eq(lit(0)))
        .collect()
        .unwrap()
        .column("ratwgt")
        .unwrap()
        .f64()
        .unwrap()
        .sum()
        .unwrap();
    let wk: f64 = known
        .column("ratwgt")
        .unwrap()
        .f64()
        .unwrap()
        .sum()
        .unwrap();
    let i0 = (0..fm.height())
        .find(|&i| m[i] == "all" && v[i] == "all" && f64s(fm, "mais")[i] == Some(0.0))
        .unwrap();
    assert!((share[i0].unwrap() - w0 / wk).abs() < 1e-12);
}

#[test]
fn simulated_delta_vs_come_from_pulse_features_when_given() {
    let df = planted(40, 6);
    let keys = GridLevels::default().crash_keys();
    let pf = df!(
        "mode" => keys.iter().map(|k| k.mode.as_str()).collect::<Vec<_>>(),
        "vehicle" => keys.iter().map(|k| k.vehicle.as_str()).collect::<Vec<_>>(),
        "partner" => keys.iter().map(|k| k.partner.as_str()).collect::<Vec<_>>(),
        "speed_index" => keys.iter().map(|k| k.speed_index as i32).collect::<Vec<_>>(),
        "impact_speed_kph" => keys.iter().map(|k| 20.0 + 8.0 * k.speed_index as f64).collect::<Vec<_>>(),
        "closing_speed_kph" => keys.iter().map(|k| 20.0 + 8.0 * k.speed_index as f64).collect::<Vec<_>>(),
        "mass_kg" => vec![1500.0; keys.len()],
        "delta_v_kph" => keys.iter().map(|k| 22.0 + 9.0 * k.speed_index as f64).collect::<Vec<_>>(),
        "crash_delta_v_kph" => keys.iter().map(|k| 19.0 + 8.0 * k.speed_index as f64).collect::<Vec<_>>(),
    )
    .unwrap();
    let t = run(&df, &StatsSettings::default(), Some(&pf));
    let src = strs(&t.cpt, "delta_v_source");
    assert!(src
        .iter()
        .filter(|s| !s.is_empty())
        .all(|s| s == "pulse_features"));
    // The default severity is the crash-phase velocity change; the bins follow it.
    let dv = f64s(&t.case_weights, "delta_v_kph");
    assert_eq!(dv[0], Some(19.0));
    let (lo, hi) = (
        f64s(&t.case_weights, "severity_lo_kph"),
        f64s(&t.case_weights, "severity_hi_kph"),
    );
    assert_eq!((lo[0], hi[0]), (Some(0.0), Some(23.0)));
    let rebound = StatsSettings {
        severity: stats::Severity::WithRebound,
        ..Default::default()
    };
    let t2 = run(&df, &rebound, Some(&pf));
    assert_eq!(f64s(&t2.case_weights, "delta_v_kph")[0], Some(22.0));
    // A named correction scales the field scale.
    let corrected = StatsSettings {
        severity: stats::Severity::WithRebound,
        delta_v_correction: "ng2006_total".into(),
        ..Default::default()
    };
    let t3 = run(&df, &corrected, Some(&pf));
    let d3 = f64s(&t3.case_weights, "delta_v_kph")[0].unwrap();
    assert!((d3 - 22.0 * 0.77).abs() < 1e-12);
    let wrong = StatsSettings {
        delta_v_correction: "ng2006_total".into(),
        ..Default::default()
    };
    assert!(try_run(&df, &wrong, Some(&pf)).is_err());
    // Forcing the stand-in ignores the table.
    let mut s = StatsSettings {
        delta_v_source: DeltaVSource::Momentum,
        ..Default::default()
    };
    let t = run(&df, &s, Some(&pf));
    assert!(strs(&t.cpt, "delta_v_source")
        .iter()
        .any(|s| s == "momentum_standin"));
    // Asking for pulse features without them is an error.
    s.delta_v_source = DeltaVSource::PulseFeatures;
    let e = try_run(&df, &s, None).err().unwrap();
    assert!(e.to_string().contains("pulse_features"), "{e}");
}

#[test]
fn run_stats_writes_the_tables_reuses_them_and_picks_up_pulse_features() {
    use fsm::pipeline::{self, Pipeline, Run, RunOptions};
    let dir = tempfile::tempdir().unwrap();
    let p = Pipeline::from_toml(
        "name = \"t\"\nyears = \"2005-2006\"\n[stats]\nmin_cell_rows = 20\n",
        std::path::Path::new("t.toml"),
    )
    .unwrap();
    let mut occ = planted(40, 7);
    fsm::table::write_parquet(dir.path().join("occupants.parquet"), &mut occ).unwrap();
    let mut run = Run::open_in(&p, dir.path().to_path_buf(), RunOptions::default()).unwrap();
    let r = pipeline::run_stats(&mut run, &p).unwrap();
    assert_eq!(r.status, "ran");
    for f in [
        "cpt.parquet",
        "pdf_fits.parquet",
        "case_weights.parquet",
        "field_mais.parquet",
        "field_dose.parquet",
        "case_bands.parquet",
    ] {
        assert!(r.outputs.iter().any(|o| o.path == f), "{f}");
    }
    assert_eq!(
        r.outputs
            .iter()
            .filter(|o| o.path.ends_with(".svg"))
            .count(),
        6
    );
    let w = fsm::table::read_parquet(dir.path().join("case_weights.parquet")).unwrap();
    assert_eq!(w.height(), GridLevels::default().cases().len());
    // Same inputs and settings: reused.
    let again = pipeline::run_stats(&mut run, &p).unwrap();
    assert_eq!(again.status, "cached");
    // A pulse_features table in the run folder is an input: the stage reruns and uses it.
    let keys = GridLevels::default().crash_keys();
    let mut pf = df!(
        "mode" => keys.iter().map(|k| k.mode.as_str()).collect::<Vec<_>>(),
        "vehicle" => keys.iter().map(|k| k.vehicle.as_str()).collect::<Vec<_>>(),
        "partner" => keys.iter().map(|k| k.partner.as_str()).collect::<Vec<_>>(),
        "speed_index" => keys.iter().map(|k| k.speed_index as i32).collect::<Vec<_>>(),
        "impact_speed_kph" => keys.iter().map(|k| 20.0 + 8.0 * k.speed_index as f64).collect::<Vec<_>>(),
        "delta_v_kph" => keys.iter().map(|k| 22.0 + 9.0 * k.speed_index as f64).collect::<Vec<_>>(),
        "crash_delta_v_kph" => keys.iter().map(|k| 20.0 + 8.0 * k.speed_index as f64).collect::<Vec<_>>(),
    )
    .unwrap();
    fsm::table::write_parquet(dir.path().join("pulse_features.parquet"), &mut pf).unwrap();
    let third = pipeline::run_stats(&mut run, &p).unwrap();
    assert_eq!(third.status, "ran");
    let cpt = fsm::table::read_parquet(dir.path().join("cpt.parquet")).unwrap();
    assert!(strs(&cpt, "delta_v_source")
        .iter()
        .any(|s| s == "pulse_features"));
}

#[test]
fn baseline_pipeline_states_the_stats_defaults() {
    let p = fsm::pipeline::Pipeline::load(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/pipelines/baseline.toml"
    ))
    .unwrap();
    assert_eq!(p.stats, StatsSettings::default());
}
