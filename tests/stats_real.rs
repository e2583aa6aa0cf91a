//! The statistics stage on the real NASS CDS accident years 2005–2011 (ingested by `cds`):
//! the case weights, the delta-V and stature fits of every group, and the field MAIS tables.
//! Prints every group's chosen family, parameters and fit statistics (run with --nocapture).

use crate::common;
use crate::common::columns::{f64s, i64s, opt_strs, strs};

use fsm::cds::{self, SubsetSettings};
use fsm::domain::GridLevels;
use fsm::stats;
use indicatif::ProgressBar;
use std::time::Instant;

const YEARS: [u16; 7] = [2005, 2006, 2007, 2008, 2009, 2010, 2011];

#[test]
fn real_2005_2011_case_weights_fits_and_field_tables() {
    let Some(dir) = common::real_data_dir() else {
        return;
    };
    let t0 = Instant::now();
    let ing = cds::ingest(
        &dir,
        &YEARS,
        &SubsetSettings::default(),
        &ProgressBar::hidden(),
    )
    .unwrap();
    let t_ingest = t0.elapsed();
    let t1 = Instant::now();
    let t = common::stats_default(&ing.occupants, &YEARS);
    let t_stats = t1.elapsed();
    eprintln!(
        "occupant rows {}; ingest {:.2} s, stats {:.2} s (debug build)",
        ing.occupants.height(),
        t_ingest.as_secs_f64(),
        t_stats.as_secs_f64()
    );

    let p: Vec<f64> = f64s(&t.case_weights, "p")
        .into_iter()
        .map(Option::unwrap)
        .collect();
    assert_eq!(p.len(), GridLevels::default().cases().len());
    assert!(p.iter().all(|&x| x >= 0.0));
    assert!((p.iter().sum::<f64>() - 1.0).abs() <= 1e-12);
    let annual: f64 = f64s(&t.case_weights, "annual_occupants")
        .iter()
        .map(|a| a.unwrap())
        .sum();
    eprintln!("annual occupants N = {annual:.0}");

    let f = &t.pdf_fits;
    let (var, group, fam, par) = (
        strs(f, "variable"),
        strs(f, "group"),
        strs(f, "family"),
        strs(f, "parameters"),
    );
    let (ll, aic, ks, chi2, chi2p, n, ne) = (
        f64s(f, "log_likelihood"),
        f64s(f, "aic"),
        f64s(f, "ks"),
        f64s(f, "chi2"),
        f64s(f, "chi2_p"),
        f64s(f, "n"),
        f64s(f, "effective_n"),
    );
    let (nx, unk, exc) = (
        f64s(f, "n_exact"),
        f64s(f, "unknown_share"),
        f64s(f, "excluded_rows"),
    );
    let chosen: Vec<bool> = f
        .column("chosen")
        .unwrap()
        .bool()
        .unwrap()
        .iter()
        .map(|v| v.unwrap())
        .collect();
    let converged: Vec<bool> = f
        .column("converged")
        .unwrap()
        .bool()
        .unwrap()
        .iter()
        .map(|v| v.unwrap())
        .collect();
    eprintln!("variable | group | family | chosen | parameters | logL | AIC | KS | chi2 (p) | n (exact) | n_eff | unknown | excluded rows");
    for i in 0..f.height() {
        eprintln!(
            "{} | {} | {} | {} | {} | {:.2} | {:.2} | {:.4} | {:.2} ({:.3}) | {} ({}) | {:.1} | {:.3} | {}",
            var[i],
            group[i],
            fam[i],
            chosen[i],
            par[i],
            ll[i].unwrap(),
            aic[i].unwrap(),
            ks[i].unwrap_or(f64::NAN),
            chi2[i].unwrap(),
            chi2p[i].unwrap_or(f64::NAN),
            n[i].unwrap(),
            nx[i].unwrap(),
            ne[i].unwrap(),
            unk[i].unwrap(),
            exc[i].unwrap()
        );
        assert!(
            converged[i],
            "{} {} {} did not converge",
            var[i], group[i], fam[i]
        );
    }
    // 4 delta-V groups × 3 families + 2 stature groups × 3 models, one chosen per group.
    assert_eq!(f.height(), 18);
    assert_eq!(chosen.iter().filter(|c| **c).count(), 6);
    assert!(group.iter().all(|g| !g.is_empty()));

    let cpt = &t.cpt;
    let (cf, cg, cl, fb) = (
        strs(cpt, "factor"),
        strs(cpt, "given"),
        strs(cpt, "level"),
        strs(cpt, "margin"),
    );
    let cp = f64s(cpt, "probability");
    let cu = f64s(cpt, "unknown_share");
    let (lo, hi, val, chk) = (
        f64s(cpt, "bin_lo"),
        f64s(cpt, "bin_hi"),
        f64s(cpt, "value"),
        f64s(cpt, "quadrature_check"),
    );
    for i in 0..cpt.height() {
        eprintln!(
            "cpt {} | {} | {} | {:.4} | unknown {:.3} | margin {} | bin {:?}..{:?} value {:?}",
            cf[i],
            cg[i],
            cl[i],
            cp[i].unwrap(),
            cu[i].unwrap(),
            fb[i],
            lo[i],
            hi[i],
            val[i]
        );
    }
    let max_check = chk.iter().flatten().fold(0.0f64, |a, b| a.max(*b));
    eprintln!("largest |quadrature - CDF difference| = {max_check:e}");
    assert!(max_check <= 1e-9);

    let fm = &t.field_mais;
    assert_eq!(fm.height(), 91);
    let (m, v) = (strs(fm, "mode"), strs(fm, "vehicle"));
    let (mais, share, se, rows) = (
        f64s(fm, "mais"),
        f64s(fm, "share"),
        f64s(fm, "share_se"),
        f64s(fm, "rows"),
    );
    let all: Vec<usize> = (0..fm.height())
        .filter(|&i| m[i] == "all" && v[i] == "all")
        .collect();
    let serious: f64 = all
        .iter()
        .filter(|&&i| mais[i].unwrap() >= 3.0)
        .map(|&i| share[i].unwrap())
        .sum();
    let known_rows: f64 = all.iter().map(|&i| rows[i].unwrap()).sum();
    eprintln!("field MAIS 3+ share (all) = {serious:.4}");
    for &i in &all {
        let naive = stats::survey::naive_se(share[i].unwrap(), known_rows as usize);
        eprintln!(
            "MAIS {} share {:.4} se {:.4} naive {:.4}",
            mais[i].unwrap(),
            share[i].unwrap(),
            se[i].unwrap(),
            naive
        );
    }
    // An independent computation of the default subset on 2005–2011: weighted MAIS 3+ about 5.4%.
    assert!((serious - 0.054).abs() < 0.01, "{serious}");
    // Extreme weights: the design SE of the MAIS 0 share is several times the naive one.
    let i0 = all[0];
    assert!(
        se[i0].unwrap() > 2.0 * stats::survey::naive_se(share[i0].unwrap(), known_rows as usize)
    );
    assert_eq!(t.charts.len(), 6);
}

/// R `survey` 4.1.1 (R 4.2.2) on the in-scope occupants of 2005–2011, `svymean(~mais3,
/// subset(design, known & group))` with `options(survey.lonely.psu = "adjust")` and the design
/// of `tests/r/field_se_check.R`: (group, MAIS 3+ share, SE with `ids = ~cluster` alone, SE with
/// `strata = ~year×STRATIF, nest = TRUE`), cluster = (year, PSU).
const R_SURVEY: [(&str, &str, f64, f64, f64); 5] = [
    (
        "all",
        "all",
        0.0541250551831816,
        0.00482644970847068,
        0.00458180058302803,
    ),
    (
        "all",
        "car",
        0.0521200906519459,
        0.00493135969534241,
        0.00468698469604089,
    ),
    (
        "all",
        "ltv",
        0.0573291510351201,
        0.00715896059248752,
        0.00780051912597697,
    ),
    (
        "single",
        "all",
        0.0548994925996658,
        0.00587953528903627,
        0.00520853166323356,
    ),
    (
        "headon",
        "all",
        0.0527883069353753,
        0.00590179583089508,
        0.00679412765033401,
    ),
];

/// OA.STRATIF on the real data, and the stratified design it gives: the case stratum is known
/// for every in-scope occupant, one value per case, several per (year, PSU) — so a PSU is
/// several clusters, one per stratum (R's `nest = TRUE`) — and the MAIS 3+ SEs of all
/// occupants, by vehicle and by mode equal R survey's with strata (the default) and without
/// (`variance_strata = "none"`).
#[test]
fn real_2005_2011_stratified_field_ses_equal_r_survey() {
    let Some(dir) = common::real_data_dir() else {
        return;
    };
    let ing = cds::ingest(
        &dir,
        &YEARS,
        &SubsetSettings::default(),
        &ProgressBar::hidden(),
    )
    .unwrap();
    let occ = &ing.occupants;
    let (year, psu, caseno) = (i64s(occ, "year"), i64s(occ, "psu"), i64s(occ, "caseno"));
    let stratif = opt_strs(occ, "stratif");
    assert!(stratif.iter().all(|s| s
        .as_deref()
        .is_some_and(|s| s.len() == 1 && s.as_bytes()[0].is_ascii_uppercase())));
    let mut per_case: std::collections::HashMap<_, std::collections::HashSet<_>> =
        Default::default();
    let mut per_psu: std::collections::HashMap<_, std::collections::HashSet<_>> =
        Default::default();
    for i in 0..occ.height() {
        per_case
            .entry((year[i], psu[i], caseno[i]))
            .or_default()
            .insert(stratif[i].clone());
        per_psu
            .entry((year[i], psu[i]))
            .or_default()
            .insert(stratif[i].clone());
    }
    assert!(per_case.values().all(|s| s.len() == 1));
    assert!(
        per_psu.values().all(|s| s.len() >= 2),
        "a PSU in one stratum"
    );
    // The ledger says no OA file lacked the column.
    let l = &ing.ledger;
    let (rule, rows) = (opt_strs(l, "rule"), i64s(l, "rows"));
    let absent: Vec<i64> = (0..l.height())
        .filter(|&i| rule[i].as_deref() == Some("column_absent"))
        .map(|i| rows[i].unwrap())
        .collect();
    assert_eq!(absent, vec![0; YEARS.len()]);

    let check = |t: &stats::StatsTables, strata: bool| {
        let d = &t.field_design;
        let n = |c: &str| i64s(d, c)[0].unwrap();
        assert_eq!(strs(d, "sample")[0], "all");
        if strata {
            assert_eq!(strs(d, "variance_strata")[0], "year_stratif");
            assert_eq!(
                (
                    n("strata"),
                    n("clusters"),
                    n("psus"),
                    n("lonely_strata"),
                    n("df")
                ),
                (70, 1380, 177, 0, 1310)
            );
        } else {
            assert_eq!(strs(d, "variance_strata")[0], "none");
            assert_eq!((n("strata"), n("clusters"), n("df")), (1, 177, 176));
        }
        assert_eq!(n("unknown_stratif_rows"), 0);
        let fm = &t.field_mais;
        let (sample, mode, vehicle, partner) = (
            strs(fm, "sample"),
            strs(fm, "mode"),
            strs(fm, "vehicle"),
            strs(fm, "partner"),
        );
        let (mais, share, se) = (
            f64s(fm, "mais"),
            f64s(fm, "at_least_share"),
            f64s(fm, "at_least_se"),
        );
        for (m, v, r_share, r_flat, r_strat) in R_SURVEY {
            let i = (0..fm.height())
                .find(|&i| {
                    sample[i] == "all"
                        && mode[i] == m
                        && vehicle[i] == v
                        && partner[i] == "all"
                        && mais[i] == Some(3.0)
                })
                .unwrap();
            let r_se = if strata { r_strat } else { r_flat };
            let (s, e) = (share[i].unwrap(), se[i].unwrap());
            eprintln!("{m}/{v}: MAIS 3+ {s:.6}, SE {e:.6} (R {r_se:.6}, strata {strata})");
            assert!(
                (s / r_share - 1.0).abs() < 1e-9,
                "{m}/{v} share {s} vs R {r_share}"
            );
            assert!((e / r_se - 1.0).abs() < 1e-9, "{m}/{v} SE {e} vs R {r_se}");
        }
    };
    check(&common::stats_default(occ, &YEARS), true);
    let none: stats::ValidationSettings = toml::from_str("variance_strata = \"none\"").unwrap();
    check(&common::stats_with_validation(occ, &YEARS, &none), false);
}
