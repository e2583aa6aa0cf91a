//! Harm stage: group sums against independent loops, invariants between groups, validation,
//! input errors, rate and fleet-mix reweighting, and the change table.

use crate::common::columns;
use crate::harm_fixture;

use fsm::domain::{Case, Label};
use fsm::field_fit::FieldCalibration;
use fsm::harm::{self, HarmSettings};
use harm_fixture::{fixture, harm_map, partner_of, BANDS, N};
use polars::prelude::*;

fn rel_close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * a.abs().max(b.abs()).max(1e-12)
}

fn group_filter<'a>(m: &'a str, v: &'a str, w: &'a str) -> impl Fn(&Case) -> bool + 'a {
    move |c: &Case| {
        (m == "all" || c.crash.mode.as_str() == m)
            && (v == "all" || c.crash.vehicle.as_str() == v)
            && (w == "all" || partner_of(c) == w)
    }
}

/// The shipped calibration without its unsimulated-regions term: these tests check the stage's
/// sums against loops over the harm vectors as given; the term has its own test below.
fn physics_only() -> FieldCalibration {
    FieldCalibration {
        other_regions: None,
        ..FieldCalibration::embedded()
    }
}

fn run_default(f: &harm_fixture::Fixture) -> harm::HarmTables {
    let cal = physics_only();
    harm::run(&HarmSettings::default(), &f.tables(7).inputs(&cal)).unwrap()
}

#[test]
fn every_group_matches_an_independent_loop() {
    let f = fixture(1);
    let t = run_default(&f);
    let map = harm_map(&t.harm);
    // 1 total + 2 modes + 2 vehicles + 4 mode × vehicle + 4 head-on pairs, 7 levels each.
    assert_eq!(t.harm.height(), 13 * 7);
    for ((m, v, w, k), (e, share, g)) in &map {
        let (exp, total) = f.expected(group_filter(m, v, w));
        assert!(total > 0.0, "group {m}/{v}/{w} is empty");
        assert!(rel_close(*g, total, 1e-12), "{m}/{v}/{w}: {g} vs {total}");
        assert!(rel_close(*e, exp[*k as usize], 1e-12), "{m}/{v}/{w}/{k}");
        assert!(rel_close(share.unwrap(), exp[*k as usize] / total, 1e-12));
    }
    // The total group holds N occupants.
    assert!(rel_close(
        map[&("all".into(), "all".into(), "all".into(), 0)].2,
        N,
        1e-12
    ));
}

#[test]
fn shares_sum_to_one_and_disjoint_groups_add_up() {
    let f = fixture(2);
    let map = harm_map(&run_default(&f).harm);
    let g = |m: &str, v: &str, w: &str, k: i32| map[&(m.into(), v.into(), w.into(), k)];
    let groups: std::collections::BTreeSet<(String, String, String)> = map
        .keys()
        .map(|(m, v, w, _)| (m.clone(), v.clone(), w.clone()))
        .collect();
    for (m, v, w) in &groups {
        let s: f64 = (0..7).map(|k| g(m, v, w, k).1.unwrap()).sum();
        assert!((s - 1.0).abs() < 1e-12, "{m}/{v}/{w}: shares sum to {s}");
    }
    for k in 0..7 {
        let total = g("all", "all", "all", k).0;
        let by_mode = g("single", "all", "all", k).0 + g("headon", "all", "all", k).0;
        let by_vehicle = g("all", "car", "all", k).0 + g("all", "ltv", "all", k).0;
        let by_mv: f64 = ["single", "headon"]
            .iter()
            .flat_map(|m| ["car", "ltv"].map(|v| g(m, v, "all", k).0))
            .sum();
        let pairs: f64 = ["car", "ltv"]
            .iter()
            .flat_map(|v| ["car", "ltv"].map(|w| g("headon", v, w, k).0))
            .sum();
        assert!(rel_close(total, by_mode, 1e-12));
        assert!(rel_close(total, by_vehicle, 1e-12));
        assert!(rel_close(total, by_mv, 1e-12));
        assert!(rel_close(g("headon", "all", "all", k).0, pairs, 1e-12));
    }
}

#[test]
fn identical_harm_vectors_give_that_vector_in_every_group() {
    let mut f = fixture(3);
    let v = [0.6, 0.2, 0.1, 0.05, 0.03, 0.015, 0.005];
    f.s.iter_mut().for_each(|s| *s = v);
    for ((_, _, _, k), (_, share, _)) in harm_map(&run_default(&f).harm) {
        assert!((share.unwrap() - v[k as usize]).abs() < 1e-12);
    }
}

#[test]
fn validation_compares_every_field_row() {
    let f = fixture(4);
    let field = f.field_mais(11);
    let t = run_default(&f);
    let v = &t.validation;
    assert_eq!(v.height(), field.height());
    let col = |c: &str| columns::f64s(v, c);
    let (model, fs, lo, hi, d) = (
        col("model_share"),
        col("field_share"),
        col("ci_lo"),
        col("ci_hi"),
        col("difference"),
    );
    let inside = v.column("in_interval").unwrap().bool().unwrap();
    let mut n_in = 0;
    for i in 0..v.height() {
        let (m, f) = (model[i].unwrap(), fs[i].unwrap());
        assert!((d[i].unwrap() - (m - f)).abs() < 1e-15);
        let tol = harm::validation::INTERVAL_TOLERANCE;
        let expect = lo[i].unwrap() - tol <= m && m <= hi[i].unwrap() + tol;
        assert_eq!(inside.get(i), Some(expect), "row {i}");
        n_in += expect as usize;
    }
    // The fixture's field shares are the model's perturbed by up to ±30%, SE 15%: both outcomes occur.
    assert!(n_in > 0 && n_in < v.height(), "{n_in} of {}", v.height());
    // "At least" columns: the model's share of MAIS ≥ level, recomputed here from the rows of
    // the same group, and its own interval check.
    let (mge, lo_ge, hi_ge) = (
        col("model_at_least"),
        col("at_least_ci_lo"),
        col("at_least_ci_hi"),
    );
    let inside_ge = v.column("at_least_in_interval").unwrap().bool().unwrap();
    for g in 0..v.height() / 7 {
        for k in 0..7 {
            let i = 7 * g + k;
            let above: f64 = (7 * g + k..7 * g + 7).map(|j| model[j].unwrap()).sum();
            assert!((mge[i].unwrap() - above).abs() < 1e-12, "row {i}");
            let tol = harm::validation::INTERVAL_TOLERANCE;
            let expect = lo_ge[i].unwrap() - tol <= above && above <= hi_ge[i].unwrap() + tol;
            assert_eq!(inside_ge.get(i), Some(expect), "row {i}");
        }
        assert!((mge[7 * g].unwrap() - 1.0).abs() < 1e-12);
        // MAIS ≥ 0 is certain on both sides (the field interval ends at 1 exactly): it passes
        // whatever the rounding of the model's sum.
        assert_eq!(hi_ge[7 * g], Some(1.0));
        assert_eq!(inside_ge.get(7 * g), Some(true), "group {g}");
    }
    // A field group the model lacks keeps its row, with null model columns.
    let extra = df!("mode" => ["rollover"], "vehicle" => ["all"], "partner" => ["all"],
        "mais" => [3i32], "share" => [0.1], "share_se" => [0.01], "ci_lo" => [0.08],
        "ci_hi" => [0.12], "annual_occupants" => [10.0], "rows" => [5i64],
        "unknown_share" => [0.0], "at_least_share" => [0.2], "at_least_se" => [0.01],
        "at_least_ci_lo" => [0.18], "at_least_ci_hi" => [0.22])
    .unwrap();
    let extra = extra
        .lazy()
        .with_columns([lit("all").alias("sample"), lit("2005-2006").alias("years")])
        .select(
            field
                .get_column_names()
                .iter()
                .map(|c| polars::prelude::col(c.as_str()))
                .collect::<Vec<_>>(),
        )
        .collect()
        .unwrap();
    let v2 = harm::validation_table(&t.harm, &field.vstack(&extra).unwrap(), "all", "in_sample")
        .unwrap();
    assert_eq!(v2.height(), field.height() + 1);
    let last = v2.height() - 1;
    assert!(v2
        .column("model_share")
        .unwrap()
        .f64()
        .unwrap()
        .get(last)
        .is_none());
    assert!(v2
        .column("in_interval")
        .unwrap()
        .bool()
        .unwrap()
        .get(last)
        .is_none());
}

#[test]
fn bad_inputs_are_errors_naming_table_and_place() {
    let f = fixture(5);
    let (cw, hv) = (f.case_weights(), f.harm_vectors());
    let s = HarmSettings::default();
    let cal = physics_only();
    let base = f.tables(1);
    let err = |cw: &DataFrame, hv: &DataFrame| {
        let inputs = harm::HarmInputs {
            case_weights: cw,
            harm_vectors: hv,
            ..base.inputs(&cal)
        };
        harm::run(&s, &inputs).unwrap_err().to_string()
    };

    let e = err(&cw, &hv.slice(1, hv.height() - 1));
    assert!(e.contains("harm_vectors") && e.contains("case_id 1"), "{e}");

    let mut bad = cw.clone();
    let p: Vec<f64> = f.p.iter().map(|p| p * 1.01).collect();
    bad.replace("p", Column::new("p".into(), p)).unwrap();
    let e = err(&bad, &hv);
    assert!(e.contains("case_weights") && e.contains("Σ p"), "{e}");

    let mut bad = cw.clone();
    let mut belt: Vec<&str> = f.cases.iter().map(|c| c.belt.as_str()).collect();
    belt[4] = "maybe";
    bad.replace("belt", Column::new("belt".into(), belt))
        .unwrap();
    let e = err(&bad, &hv);
    assert!(
        e.contains("`belt`") && e.contains("row 5") && e.contains("maybe"),
        "{e}"
    );

    let mut bad = hv.clone();
    let mut seat: Vec<&str> = f.cases.iter().map(|c| c.seat.as_str()).collect();
    seat[0] = if seat[0] == "driver" {
        "right_front"
    } else {
        "driver"
    };
    bad.replace("seat", Column::new("seat".into(), seat))
        .unwrap();
    let e = err(&cw, &bad);
    assert!(e.contains("case_id 1") && e.contains("`seat`"), "{e}");

    let mut bad = hv.clone();
    let mut s3: Vec<f64> = f.s.iter().map(|s| s[3]).collect();
    s3[9] += 0.2;
    bad.replace("s3", Column::new("s3".into(), s3)).unwrap();
    let e = err(&cw, &bad);
    assert!(e.contains("harm_vectors") && e.contains("row 10"), "{e}");
}

/// P(level | all other case variables) from case weights.
fn conditional(cw: &DataFrame, column: &str, level: &str) -> Vec<f64> {
    let keys: Vec<Expr> = harm::inputs::CASE_KEYS
        .iter()
        .filter(|k| **k != column)
        .map(|k| col(*k))
        .collect();
    let out = cw
        .clone()
        .lazy()
        .with_columns([col("p").sum().over(keys).unwrap().alias("mass")])
        .filter(col(column).eq(lit(level)))
        .select([(col("p") / col("mass")).alias("c")])
        .collect()
        .unwrap();
    out.column("c")
        .unwrap()
        .f64()
        .unwrap()
        .into_no_null_iter()
        .collect()
}

fn margin(cw: &DataFrame, keys: &[&str]) -> Vec<f64> {
    cw.clone()
        .lazy()
        .group_by(keys.iter().map(|k| col(*k)).collect::<Vec<_>>())
        .agg([col("p").sum()])
        .sort(
            keys.iter().map(|k| k.to_string()).collect::<Vec<_>>(),
            Default::default(),
        )
        .collect()
        .unwrap()
        .column("p")
        .unwrap()
        .f64()
        .unwrap()
        .into_no_null_iter()
        .collect()
}

#[test]
fn a_rate_replaces_the_factor_and_nothing_else() {
    let f = fixture(6);
    let cw = harm::inputs::check_case_weights(&f.case_weights()).unwrap();
    for (column, level) in [("belt", "belted"), ("airbag", "available")] {
        for rate in [0.0, 0.37, 1.0] {
            let out = harm::set_level_rate(&cw, column, level, rate).unwrap();
            let sum: f64 = out.column("p").unwrap().f64().unwrap().sum().unwrap();
            assert!((sum - 1.0).abs() < 1e-12);
            for c in conditional(&out, column, level) {
                assert!((c - rate).abs() < 1e-12, "{column}: {c} vs {rate}");
            }
            // Margins that do not split on the variable are unchanged.
            let others: Vec<&str> = harm::inputs::CASE_KEYS
                .iter()
                .copied()
                .filter(|k| *k != column)
                .collect();
            for (a, b) in margin(&cw, &others).iter().zip(margin(&out, &others)) {
                assert!((a - b).abs() < 1e-15);
            }
            // annual_occupants stays p · N.
            let p = out.column("p").unwrap().f64().unwrap();
            let n = out.column("annual_occupants").unwrap().f64().unwrap();
            for (p, n) in p.iter().zip(n.iter()) {
                assert!((p.unwrap() * N - n.unwrap()).abs() < 1e-6);
            }
        }
    }
    // Setting the belt rate to the fixture's own p(belted | seat) is the identity.
    let driver = f.belt_rate["driver"];
    let out = harm::set_level_rate(&cw, "belt", "belted", driver).unwrap();
    let seat = cw.column("seat").unwrap().str().unwrap();
    let (a, b) = (
        cw.column("p").unwrap().f64().unwrap(),
        out.column("p").unwrap().f64().unwrap(),
    );
    for i in 0..cw.height() {
        if seat.get(i) == Some("driver") {
            assert!((a.get(i).unwrap() - b.get(i).unwrap()).abs() < 1e-15);
        }
    }
}

#[test]
fn rate_settings_flow_through_the_stage() {
    let f = fixture(7);
    let mut s = HarmSettings::default();
    s.weights.airbag_rate = Some(1.0);
    let cal = physics_only();
    let t = harm::run(&s, &f.tables(1).inputs(&cal)).unwrap();
    let bag = t.case_weights.column("airbag").unwrap().str().unwrap();
    let p = t.case_weights.column("p").unwrap().f64().unwrap();
    for (b, p) in bag.iter().zip(p.iter()) {
        if b == Some("unavailable") {
            assert_eq!(p, Some(0.0));
        }
    }
    // Harm recomputed from the changed weights by a loop.
    let mut g = f;
    g.p = p.into_no_null_iter().collect();
    let map = harm_map(&t.harm);
    let (exp, _) = g.expected(|_| true);
    for k in 0..7 {
        assert!(rel_close(
            map[&("all".into(), "all".into(), "all".into(), k)].0,
            exp[k as usize],
            1e-12
        ));
    }
}

fn pair_mass(cw: &DataFrame) -> std::collections::HashMap<(String, String, String), f64> {
    let d = cw
        .clone()
        .lazy()
        .group_by([col("mode"), col("vehicle"), col("partner")])
        .agg([col("p").sum()])
        .collect()
        .unwrap();
    let s = |c: &str| d.column(c).unwrap().str().unwrap().clone();
    let (m, v, w) = (s("mode"), s("vehicle"), s("partner"));
    let p = d.column("p").unwrap().f64().unwrap();
    (0..d.height())
        .map(|i| {
            (
                (
                    m.get(i).unwrap().to_string(),
                    v.get(i).unwrap().to_string(),
                    w.get(i).unwrap().to_string(),
                ),
                p.get(i).unwrap(),
            )
        })
        .collect()
}

#[test]
fn fleet_mix_follows_the_odds_rule() {
    let f = fixture(8);
    let cw = harm::inputs::check_case_weights(&f.case_weights()).unwrap();
    let s0 = harm::baseline_ltv_share(&cw).unwrap();
    let direct: f64 = f
        .cases
        .iter()
        .zip(&f.p)
        .filter(|(c, _)| c.crash.vehicle.as_str() == "ltv")
        .map(|(_, p)| p)
        .sum();
    assert!((s0 - direct).abs() < 1e-15);
    let odds = |s: f64| s / (1.0 - s);
    let base = pair_mass(&cw);
    let key = |m: &str, v: &str, w: &str| (m.to_string(), v.to_string(), w.to_string());
    for s in [0.1, 0.27, 0.5, 0.9] {
        let out = harm::reweight_fleet_mix(&cw, s, s0).unwrap();
        let new = pair_mass(&out);
        let r = odds(s) / odds(s0);
        let ratio = |m: &[(String, String, String)], t: &std::collections::HashMap<_, f64>| {
            t[&m[0]] / t[&m[1]]
        };
        let single = [key("single", "ltv", "none"), key("single", "car", "none")];
        assert!(rel_close(
            ratio(&single, &new),
            ratio(&single, &base) * r,
            1e-12
        ));
        let ll = [key("headon", "ltv", "ltv"), key("headon", "car", "car")];
        assert!(rel_close(
            ratio(&ll, &new),
            ratio(&ll, &base) * r * r,
            1e-12
        ));
        let cl = [key("headon", "car", "ltv"), key("headon", "car", "car")];
        assert!(rel_close(ratio(&cl, &new), ratio(&cl, &base) * r, 1e-12));
        // p(mode) unchanged; conditionals within a (mode, vehicle, partner) unchanged.
        for m in ["single", "headon"] {
            let a: f64 = base.iter().filter(|(k, _)| k.0 == m).map(|(_, p)| p).sum();
            let b: f64 = new.iter().filter(|(k, _)| k.0 == m).map(|(_, p)| p).sum();
            assert!(rel_close(a, b, 1e-12));
        }
        let (p0, p1) = (
            cw.column("p").unwrap().f64().unwrap(),
            out.column("p").unwrap().f64().unwrap(),
        );
        for (i, c) in f.cases.iter().enumerate() {
            let k = key(
                c.crash.mode.as_str(),
                c.crash.vehicle.as_str(),
                c.crash.partner.as_str(),
            );
            let (a, b) = (p0.get(i).unwrap() / base[&k], p1.get(i).unwrap() / new[&k]);
            assert!(rel_close(a, b, 1e-12));
        }
    }
    // At s0 the weights are unchanged; at the ends one class disappears.
    let same = harm::reweight_fleet_mix(&cw, s0, s0).unwrap();
    let same = pair_mass(&same);
    for (k, a) in pair_mass(&cw) {
        assert!(rel_close(a, same[&k], 1e-12), "{k:?}");
    }
    let cars = pair_mass(&harm::reweight_fleet_mix(&cw, 0.0, s0).unwrap());
    assert!(cars
        .iter()
        .all(|(k, p)| (k.1 == "car" && k.2 != "ltv") || *p == 0.0));
    let ltvs = pair_mass(&harm::reweight_fleet_mix(&cw, 1.0, s0).unwrap());
    assert!(ltvs
        .iter()
        .all(|(k, p)| (k.1 == "ltv" && k.2 != "car") || *p == 0.0));
    assert!(harm::reweight_fleet_mix(&cw, 0.5, 1.0).is_err());
}

#[test]
fn the_sweep_marks_the_baseline_and_reproduces_it() {
    let f = fixture(9);
    let t = run_default(&f);
    let fm = t.fleet_mix.expect("default sweep");
    let share = fm.column("ltv_share").unwrap().f64().unwrap();
    let mut steps: Vec<f64> = share.into_no_null_iter().collect();
    steps.dedup();
    assert_eq!(
        steps.len(),
        12,
        "11 steps and the baseline share: {steps:?}"
    );
    let base = fm
        .clone()
        .lazy()
        .filter(col("is_baseline"))
        .collect()
        .unwrap()
        .drop_many(["ltv_share", "is_baseline"]);
    let (a, b) = (harm_map(&base), harm_map(&t.harm));
    assert_eq!(a.len(), b.len());
    for (k, v) in &b {
        assert!(rel_close(a[k].0, v.0, 1e-12), "{k:?}");
    }
    // At 0% LTVs, no LTV occupant and no car-LTV pair remains; the total stays N.
    let zero = fm
        .clone()
        .lazy()
        .filter(col("ltv_share").eq(lit(0.0)))
        .collect()
        .unwrap();
    let z = harm_map(&zero);
    assert_eq!(z[&("all".into(), "ltv".into(), "all".into(), 3)].2, 0.0);
    assert!(z[&("all".into(), "ltv".into(), "all".into(), 3)]
        .1
        .is_none());
    assert!(rel_close(
        z[&("all".into(), "all".into(), "all".into(), 3)].2,
        N,
        1e-12
    ));
}

#[test]
fn change_table_columns_partition_the_total() {
    let f = fixture(10);
    let reference = run_default(&f).harm;
    // A softer-LTV stand-in: every LTV-involved case shifts mass from AIS 3–6 to AIS 0.
    let mut g = fixture(10);
    for (c, s) in g.cases.iter().zip(g.s.iter_mut()) {
        if c.crash.vehicle.as_str() == "ltv" || c.crash.partner.as_str() == "ltv" {
            let moved: f64 = s[3..].iter().map(|x| x * 0.2).sum();
            for x in &mut s[3..] {
                *x *= 0.8;
            }
            s[0] += moved;
        }
    }
    let scenario = run_default(&g).harm;
    let ch = harm::change_table(&scenario, &reference).unwrap();
    assert_eq!(ch.height(), 7 * 7);
    let label = ch.column("column").unwrap().str().unwrap();
    let mais = ch.column("mais").unwrap().i32().unwrap();
    let change = ch.column("change").unwrap().f64().unwrap();
    let get = |l: &str, k: i32| {
        (0..ch.height())
            .find(|&i| label.get(i) == Some(l) && mais.get(i) == Some(k))
            .map(|i| change.get(i).unwrap())
            .unwrap()
    };
    for k in 0..7 {
        let parts: f64 = [
            "single_car",
            "single_ltv",
            "car_car",
            "ltv_ltv",
            "car_ltv",
            "ltv_car",
        ]
        .iter()
        .map(|l| get(l, k))
        .sum();
        assert!((get("total", k) - parts).abs() < 1e-6 * N);
        // Car-only crashes are untouched, as in the paper's Table 2.
        assert_eq!(get("single_car", k), 0.0);
        assert_eq!(get("car_car", k), 0.0);
        if k >= 3 {
            assert!(get("single_ltv", k) < 0.0 && get("car_ltv", k) < 0.0);
        }
    }
    let net: f64 = (0..7).map(|k| get("total", k)).sum();
    assert!(net.abs() < 1e-6, "occupants are conserved: {net}");
    let zero = harm::change_table(&reference, &reference).unwrap();
    assert!(zero
        .column("change")
        .unwrap()
        .f64()
        .unwrap()
        .into_no_null_iter()
        .all(|x| x == 0.0));
}

#[test]
fn expected_deaths_are_the_mais_distribution_times_the_calibration_table() {
    let f = fixture(11);
    let cal = physics_only();
    let t = harm::run(&HarmSettings::default(), &f.tables(3).inputs(&cal)).unwrap();
    let deaths = t.harm.column("expected_deaths").unwrap().f64().unwrap();
    let map = harm_map(&t.harm);
    // Recompute the total environment's deaths at each level by a loop over cases and bands.
    for k in 0..7usize {
        let mut want = 0.0;
        for ((c, p), s) in f.cases.iter().zip(&f.p).zip(&f.s) {
            let fr = f.band_fractions(c);
            let d: f64 = (0..4).map(|b| fr[b] * cal.death.p(k as u8, b)).sum();
            want += N * p * s[k] * d;
        }
        let row = (0..t.harm.height())
            .find(|&i| {
                let m = t.harm.column("mode").unwrap().str().unwrap().get(i);
                let v = t.harm.column("vehicle").unwrap().str().unwrap().get(i);
                let l = t.harm.column("mais").unwrap().i32().unwrap().get(i);
                m == Some("all") && v == Some("all") && l == Some(k as i32)
            })
            .unwrap();
        let got = deaths.get(row).unwrap();
        assert!(rel_close(got, want, 1e-12), "MAIS {k}: {got} vs {want}");
        // Deaths at a level never exceed the occupants at that level.
        assert!(got <= map[&("all".into(), "all".into(), "all".into(), k as i32)].0 + 1e-9);
    }
    assert!(
        cal.death.p(6, 3) > 0.9,
        "MAIS 6 is nearly always fatal in the field"
    );
}

/// The band integration on a planted case grid: every case's weight is split over the bands by
/// its planted fractions, so the model's MAIS 3+ share in a band × belt cell is a weighted mean
/// with a known answer, computed here by a loop.
#[test]
fn dose_response_integrates_each_band_over_the_cases_severity_intervals() {
    let f = fixture(12);
    let cal = physics_only();
    let t = harm::run(&HarmSettings::default(), &f.tables(4).inputs(&cal)).unwrap();
    let d = &t.dose_response;
    assert_eq!(d.height(), f.field_dose().height());
    let s = |c: &str| d.column(c).unwrap().str().unwrap().clone();
    let (band, belt, outcome) = (s("band"), s("belt"), s("outcome"));
    let model = d.column("model_share").unwrap().f64().unwrap();
    let inside = d.column("in_interval").unwrap().bool().unwrap();
    let rel = s("fit_relation");
    let mut checked = 0;
    for i in 0..d.height() {
        let (b, bl, o) = (
            band.get(i).unwrap(),
            belt.get(i).unwrap(),
            outcome.get(i).unwrap(),
        );
        let (mut num, mut den) = (0.0, 0.0);
        for ((c, p), sv) in f.cases.iter().zip(&f.p).zip(&f.s) {
            if bl != "all" && c.belt.as_str() != bl {
                continue;
            }
            let fr = f.band_fractions(c);
            for (k, fb) in fr.iter().enumerate() {
                if b != "all" && BANDS[k] != b {
                    continue;
                }
                let outcome_p = match o {
                    "death" => (0..7).map(|m| sv[m] * cal.death.p(m as u8, k)).sum::<f64>(),
                    "mais1plus" => sv[1..].iter().sum::<f64>(),
                    _ => sv[3..].iter().sum::<f64>(),
                };
                num += p * fb * outcome_p;
                den += p * fb;
            }
        }
        let got = model.get(i).unwrap();
        assert!(
            rel_close(got, num / den, 1e-12),
            "{b}/{bl}/{o}: {got} vs {}",
            num / den
        );
        assert_eq!(inside.get(i), Some((0.03..=0.07).contains(&got)));
        assert_eq!(rel.get(i), Some("in_sample"));
        checked += 1;
    }
    assert_eq!(checked, 5 * 3 * 3);
    // The fixture's harm worsens with speed: MAIS 3+ rises over the lower bands (it saturates
    // near 1 in the top two).
    let m3 = |b: &str| {
        (0..d.height())
            .find(|&i| {
                band.get(i) == Some(b)
                    && belt.get(i) == Some("all")
                    && outcome.get(i) == Some("mais3plus")
            })
            .map(|i| model.get(i).unwrap())
            .unwrap()
    };
    let rising: Vec<f64> = BANDS.iter().map(|b| m3(b)).collect();
    assert!(rising[..3].windows(2).all(|w| w[0] < w[1]), "{rising:?}");
    assert!(rising[3] > rising[1], "{rising:?}");
}

#[test]
fn a_rate_scenarios_shift_table_explains_its_change_table() {
    let f = fixture(13);
    let cal = physics_only();
    let tables = f.tables(5);
    let base = harm::run(&HarmSettings::default(), &tables.inputs(&cal)).unwrap();
    let mut s = HarmSettings::default();
    s.weights.belt_rate = Some(0.97);
    let scen = harm::run(&s, &tables.inputs(&cal)).unwrap();
    let shift =
        harm::shift_table(&base.case_weights, &scen.case_weights, &f.harm_vectors()).unwrap();
    let ch = harm::change_table(&scen.harm, &base.harm).unwrap();
    let label = ch.column("column").unwrap().str().unwrap();
    let change = ch.column("change").unwrap().f64().unwrap();
    let sc = shift.column("change").unwrap().f64().unwrap();
    let (before, after) = (
        shift.column("share_before").unwrap().f64().unwrap(),
        shift.column("share_after").unwrap().f64().unwrap(),
    );
    let moved = shift
        .column("moved_occupants")
        .unwrap()
        .f64()
        .unwrap()
        .get(0)
        .unwrap();
    assert!(moved > 0.0);
    let total: Vec<f64> = (0..ch.height())
        .filter(|&i| label.get(i) == Some("total"))
        .map(|i| change.get(i).unwrap())
        .collect();
    for (k, t) in total.iter().enumerate() {
        let c = sc.get(k).unwrap();
        assert!((c - t).abs() < 1e-6 * N, "MAIS {k}: {c} vs {t}");
        let by_shares = moved * (after.get(k).unwrap() - before.get(k).unwrap());
        assert!((c - by_shares).abs() < 1e-6 * N);
    }
    // Belts lower the fixture's severe levels: the moved occupants are less often MAIS 6.
    assert!(after.get(6).unwrap() < before.get(6).unwrap());
}

/// The unsimulated regions' term is one more independent region: each case's MAIS vector is
/// its harm vector combined with P(AIS ≥ k) of the term at the case's band-weighted q and its
/// crash mode's minor-injury probability (harm totals), and in a band × belt cell the part of a
/// case in band b carries band b's q (dose response); both recomputed here by loops.
#[test]
fn the_unsimulated_regions_term_joins_as_an_independent_region() {
    use fsm::field_fit::regions::combine;
    let f = fixture(3);
    let cal = FieldCalibration::embedded();
    let term = cal
        .other_regions
        .clone()
        .expect("the shipped table has the term");
    assert!(
        term.minor("headon") > 0.0,
        "the shipped table has a head-on minor-injury part"
    );
    assert!(f.cases.iter().any(|c| c.crash.mode.as_str() == "headon"));
    let t = harm::run(&HarmSettings::default(), &f.tables(5).inputs(&cal)).unwrap();
    // totals of all occupants, by level
    let map = harm_map(&t.harm);
    let mut want = [0.0; 7];
    let mut total = 0.0;
    for ((c, p), sv) in f.cases.iter().zip(&f.p).zip(&f.s) {
        let fr = f.band_fractions(c);
        // the band-weighted mean of each band's term: q for AIS 1..3, q times the band's
        // level share for AIS 4..6
        let mut added = [0.0; 6];
        for (b, fb) in fr.iter().enumerate() {
            let q = term.q(b, c.belt.as_str());
            let r = term.given_serious(b);
            for (k, a) in added.iter_mut().enumerate() {
                *a += fb * if k < 3 { q } else { q * r[k - 3] };
            }
        }
        // the minor injury of the case's mode: independent of the rest, at AIS 1 only
        let m = term.minor(c.crash.mode.as_str());
        added[0] = 1.0 - (1.0 - added[0]) * (1.0 - m);
        let v = combine(&std::array::from_fn(|k| sv[k]), &added);
        for k in 0..7 {
            want[k] += p * v[k];
        }
        total += p;
    }
    for k in 0..7 {
        let (_, share, _) = map[&(
            "all".to_string(),
            "all".to_string(),
            "all".to_string(),
            k as i32,
        )];
        let share = share.unwrap();
        assert!(
            rel_close(share, want[k] / total, 1e-9),
            "MAIS {k}: {share} vs {}",
            want[k] / total
        );
    }
    // the term adds serious injury and takes none away
    let plain = harm::run(
        &HarmSettings::default(),
        &f.tables(5).inputs(&physics_only()),
    )
    .unwrap();
    let plain_map = harm_map(&plain.harm);
    let ge3 = |m: &std::collections::HashMap<_, (f64, Option<f64>, f64)>| -> f64 {
        (3..7)
            .map(|k| {
                m[&("all".to_string(), "all".to_string(), "all".to_string(), k)]
                    .1
                    .unwrap()
            })
            .sum()
    };
    assert!(ge3(&map) > ge3(&plain_map));
    // a dose-response cell: band b's q on the part of each case in band b
    let d = &t.dose_response;
    let s = |c: &str| d.column(c).unwrap().str().unwrap().clone();
    let (band, belt, outcome, bag, veh) = (
        s("band"),
        s("belt"),
        s("outcome"),
        s("airbag"),
        s("vehicle"),
    );
    let model = d.column("model_share").unwrap().f64().unwrap();
    let mut checked = 0;
    for i in 0..d.height() {
        let (b, bl, o) = (
            band.get(i).unwrap(),
            belt.get(i).unwrap(),
            outcome.get(i).unwrap(),
        );
        let from = match o {
            "mais1plus" => 1,
            "mais3plus" => 3,
            _ => continue,
        };
        if bag.get(i) != Some("all") || veh.get(i) != Some("all") {
            continue;
        }
        let (mut num, mut den) = (0.0, 0.0);
        for ((c, p), sv) in f.cases.iter().zip(&f.p).zip(&f.s) {
            if bl != "all" && c.belt.as_str() != bl {
                continue;
            }
            for (k, fb) in f.band_fractions(c).iter().enumerate() {
                if b != "all" && BANDS[k] != b {
                    continue;
                }
                let mut at = term.at_least(k, c.belt.as_str());
                let m = term.minor(c.crash.mode.as_str());
                at[0] = 1.0 - (1.0 - at[0]) * (1.0 - m);
                let v = combine(&std::array::from_fn(|m| sv[m]), &at);
                num += p * fb * v[from..].iter().sum::<f64>();
                den += p * fb;
            }
        }
        let got = model.get(i).unwrap();
        assert!(
            rel_close(got, num / den, 1e-9),
            "{b}/{bl}: {got} vs {}",
            num / den
        );
        checked += 1;
    }
    assert_eq!(checked, 30);
}
