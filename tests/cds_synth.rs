//! The synthetic sample: deterministic, close to its measured target shares, and rich enough
//! that every cell the later stages use has in-scope occupants. (It is a demo, not an oracle:
//! nothing here checks a model result against it.)

use crate::common;

use fsm::cds::synth::{targets, SynthTargets};
use fsm::cds::{self, SubsetSettings, SynthSettings};
use indicatif::ProgressBar;
use polars::prelude::*;
use std::path::PathBuf;
use std::sync::OnceLock;

const YEARS: [u16; 7] = [2005, 2006, 2007, 2008, 2009, 2010, 2011];

struct Sample {
    _dir: tempfile::TempDir,
    path: PathBuf,
    tables: cds::IngestTables,
}

fn sample() -> &'static Sample {
    static S: OnceLock<Sample> = OnceLock::new();
    S.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("sample");
        cds::synthesize_sample(&path, &YEARS, &SynthSettings::default()).unwrap();
        let tables = cds::ingest(
            &path,
            &YEARS,
            &SubsetSettings::default(),
            &ProgressBar::hidden(),
        )
        .unwrap();
        Sample {
            _dir: dir,
            path,
            tables,
        }
    })
}

#[test]
fn same_seed_same_files_other_seed_other_files() {
    let dir = tempfile::tempdir().unwrap();
    let s = SynthSettings {
        cases_per_year: 200,
        ..SynthSettings::default()
    };
    let (a, b, c) = (
        dir.path().join("a"),
        dir.path().join("b"),
        dir.path().join("c"),
    );
    cds::synthesize_sample(&a, &[2005, 2010], &s).unwrap();
    cds::synthesize_sample(&b, &[2005, 2010], &s).unwrap();
    let other = SynthSettings { seed: 2, ..s };
    cds::synthesize_sample(&c, &[2005, 2010], &other).unwrap();
    for f in ["gv2005.csv", "ve2010.csv", "oa2010.csv"] {
        let (x, y, z) = (
            std::fs::read(a.join(f)).unwrap(),
            std::fs::read(b.join(f)).unwrap(),
            std::fs::read(c.join(f)).unwrap(),
        );
        assert_eq!(x, y, "{f} differs between runs with one seed");
        assert_ne!(x, z, "{f} is the same for two seeds");
    }
}

fn count(df: &DataFrame, filter: Expr) -> usize {
    df.clone().lazy().filter(filter).collect().unwrap().height()
}

#[test]
fn every_cell_has_in_scope_occupants() {
    let occ = &sample().tables.occupants;
    assert!(occ.height() > 2000, "{} in-scope occupants", occ.height());
    for (mode, vehicle, partner) in [
        ("single", "car", "none"),
        ("single", "ltv", "none"),
        ("headon", "car", "car"),
        ("headon", "car", "ltv"),
        ("headon", "ltv", "car"),
        ("headon", "ltv", "ltv"),
    ] {
        let n = count(
            occ,
            col("mode")
                .eq(lit(mode))
                .and(col("vehicle").eq(lit(vehicle)))
                .and(col("partner").eq(lit(partner))),
        );
        assert!(n >= 50, "{mode}/{vehicle}/{partner}: {n} occupants");
    }
    for (c, v) in [
        ("seat", "driver"),
        ("seat", "right_front"),
        ("belt", "belted"),
        ("belt", "unbelted"),
        ("airbag", "available"),
        ("airbag", "unavailable"),
    ] {
        let n = count(occ, col(c).eq(lit(v)));
        assert!(n >= 100, "{c} = {v}: {n}");
    }
    let checks: [(&str, Expr, usize); 8] = [
        ("belt unknown", col("belt").is_null(), 50),
        (
            "height < 155 cm (5th female size)",
            col("height_cm").lt(lit(155.0)),
            50,
        ),
        (
            "height > 185 cm (95th male size)",
            col("height_cm").gt(lit(185.0)),
            50,
        ),
        ("delta-V coded", col("delta_v_kph").is_not_null(), 500),
        (
            "DVEST band only",
            col("delta_v_kph")
                .is_null()
                .and(col("dv_est_band").is_not_null()),
            10,
        ),
        (
            "MAIS 3+",
            col("mais").gt_eq(lit(3)).and(col("mais").lt_eq(lit(6))),
            100,
        ),
        ("MAIS 7", col("mais").eq(lit(7)), 20),
        ("MAIS unknown", col("mais").is_null(), 20),
    ];
    for (what, e, min) in checks {
        let n = count(occ, e);
        assert!(n >= min, "{what}: {n} occupants (want ≥ {min})");
    }
}

fn close(what: &str, got: &targets::Shares, want: &targets::Shares, tol: f64) {
    for (k, w) in want {
        let g = got.get(k).copied().unwrap_or(0.0);
        assert!(
            (g - w).abs() <= tol,
            "{what}[{k}]: sample {g:.4}, target {w:.4}"
        );
    }
}

#[test]
fn sample_shares_are_close_to_the_targets() {
    let t = SynthTargets::embedded().unwrap();
    let m = targets::measure(&sample().path, &YEARS).unwrap();
    // ~21,000 cases, ~40,000 vehicles, ~50,000 occupants: binomial SEs are below 0.003.
    close("case_type", &m.case_type, &t.case_type, 0.015);
    close("bodytype", &m.bodytype, &t.bodytype, 0.015);
    close(
        "occupants_per_vehicle",
        &m.occupants_per_vehicle,
        &t.occupants_per_vehicle,
        0.015,
    );
    close("early.manuse", &m.early.manuse, &t.early.manuse, 0.015);
    close("late.bagavail", &m.late.bagavail, &t.late.bagavail, 0.015);
    close(
        "late.seatpos_first",
        &m.late.seatpos_first,
        &t.late.seatpos_first,
        0.015,
    );
    close("early.age", &m.early.age, &t.early.age, 0.015);
    close(
        "early.mais_by_dv_band.ge55",
        &m.early.mais_by_dv_band["ge55"],
        &t.early.mais_by_dv_band["ge55"],
        0.05,
    );
    for (what, g, w, tol) in [
        ("no_exterior", m.no_exterior, t.no_exterior, 0.015),
        (
            "dvtotal_present",
            m.dvtotal_present,
            t.dvtotal_present,
            0.015,
        ),
        (
            "dvtotal_ln_mean",
            m.dvtotal_ln_mean,
            t.dvtotal_ln_mean,
            0.03,
        ),
        ("ratwgt_ln_mean", m.ratwgt_ln_mean, t.ratwgt_ln_mean, 0.05),
        (
            "height_male_mean",
            m.height_male_mean,
            t.height_male_mean,
            0.5,
        ),
        (
            "early.height_missing",
            m.early.height_missing,
            t.early.height_missing,
            0.015,
        ),
    ] {
        assert!((g - w).abs() <= tol, "{what}: sample {g:.4}, target {w:.4}");
    }
}

#[test]
fn sample_ledger_balances() {
    cds::ledger::check_balance(&sample().tables.ledger).unwrap();
    assert_eq!(sample().tables.quarantine.height(), 0);
}

/// The embedded targets are what `fsm synth --measure` gives on the real 2005–2011 tables.
#[test]
fn embedded_targets_are_measured_from_the_real_data() {
    let Some(dir) = common::real_data_dir() else {
        return;
    };
    let m = targets::measure(&dir, &YEARS).unwrap();
    let t = SynthTargets::embedded().unwrap();
    assert_eq!(m.case_type, t.case_type);
    assert_eq!(m.early, t.early);
    assert_eq!(m.late, t.late);
    assert_eq!(m.bodytype, t.bodytype);
    assert_eq!(m.dof1_frontal, t.dof1_frontal);
    assert_eq!(
        (m.dvtotal_ln_mean, m.ratwgt_ln_sd, m.height_female_mean),
        (t.dvtotal_ln_mean, t.ratwgt_ln_sd, t.height_female_mean)
    );
}
