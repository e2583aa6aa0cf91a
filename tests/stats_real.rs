//! The statistics stage on the real NASS CDS accident years 2005–2011 (ingested by `cds`):
//! the case weights, the delta-V and stature fits of every group, and the field MAIS tables.
//! Prints every group's chosen family, parameters and fit statistics (run with --nocapture).

use crate::common;
use crate::common::columns::{f64s, strs};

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
