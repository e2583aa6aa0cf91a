//! The uncertainty stage on the small pipeline (20 survey-design replicates): every figure of the
//! harm, validation, dose-response, fleet-mix and scenario tables gets an interval whose
//! estimate is the table's own value; scenario changes are paired, and pairing narrows them;
//! `--replicates 0` turns the stage off and removes its tables; a bad count is a bad input.

use crate::common;

use std::path::Path;
use std::process::Command;

use polars::prelude::*;

fn fsm(dir: &Path, args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_fsm"))
        .args(args)
        .current_dir(dir)
        .output()
        .unwrap()
}

fn strs(df: &DataFrame, c: &str) -> Vec<Option<String>> {
    df.column(c)
        .unwrap()
        .cast(&DataType::String)
        .unwrap()
        .str()
        .unwrap()
        .iter()
        .map(|v| v.map(str::to_string))
        .collect()
}

fn f64s(df: &DataFrame, c: &str) -> Vec<Option<f64>> {
    df.column(c).unwrap().f64().unwrap().iter().collect()
}

#[test]
fn replicates_give_every_table_intervals_around_its_own_values() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    common::small_pipeline(dir, 300);
    let r = fsm(dir, &["run", "small.toml", "--out", "out", "-q"]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let out = dir.join("out");
    let u = fsm::table::read_parquet(out.join("uncertainty.parquet")).unwrap();
    let tables: std::collections::BTreeSet<String> =
        strs(&u, "table").into_iter().flatten().collect();
    for t in [
        "harm",
        "validation",
        "dose_response",
        "fleet_mix",
        "change",
        "harm_totals",
    ] {
        assert!(tables.contains(t), "{t} missing from {tables:?}");
    }
    let design: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("uncertainty.json")).unwrap()).unwrap();
    assert_eq!(design["replicates"], 20);
    assert_eq!(design["method"], "rao_wu_bootstrap");

    // The replicates' lean evaluator reproduces the harm stage's tables of the full sample
    // (harm, validation, dose-response, fleet mix, totals and both scenarios' change tables,
    // the re-simulated one against both references): it adds the same numbers in the same
    // order, so to the bit.
    let p = fsm::pipeline::Pipeline::load(dir.join("small.toml")).unwrap();
    let diff = fsm::pipeline::uncertainty::lean_check(&out, &p)
        .unwrap()
        .expect("the small pipeline takes the lean path");
    assert_eq!(diff, 0.0, "largest relative difference {diff:e}");

    // The estimate of each harm row is harm.parquet's value; its interval is a real spread.
    let harm = fsm::table::read_parquet(out.join("harm.parquet")).unwrap();
    let key = |df: &DataFrame, i: usize| {
        ["mode", "vehicle", "partner", "mais"]
            .iter()
            .map(|c| strs(df, c)[i].clone().unwrap_or_default())
            .collect::<Vec<_>>()
            .join("/")
    };
    let want: std::collections::HashMap<String, f64> = (0..harm.height())
        .filter_map(|i| Some((key(&harm, i), f64s(&harm, "expected_occupants")[i]?)))
        .collect();
    let (table, measure) = (strs(&u, "table"), strs(&u, "measure"));
    let (est, lo, hi, se) = (
        f64s(&u, "estimate"),
        f64s(&u, "lo"),
        f64s(&u, "hi"),
        f64s(&u, "se"),
    );
    let mut checked = 0;
    for i in 0..u.height() {
        if table[i].as_deref() != Some("harm")
            || measure[i].as_deref() != Some("expected_occupants")
        {
            continue;
        }
        let w = want[&key(&u, i)];
        assert!(
            (est[i].unwrap() - w).abs() <= 1e-9 * w.abs().max(1.0),
            "{}",
            key(&u, i)
        );
        let (l, h) = (lo[i].unwrap(), hi[i].unwrap());
        assert!(l <= h && se[i].unwrap() >= 0.0);
        if w > 1.0 {
            assert!(h > l, "{}: no spread", key(&u, i));
        }
        checked += 1;
    }
    assert_eq!(checked, harm.height());

    // Every change of the weights-only scenario: paired SE no larger than the unpaired one,
    // and strictly smaller for the serious-injury total (both sides share the resample).
    let s = fsm::table::read_parquet(out.join("scenario_intervals.parquet")).unwrap();
    let (scen, col, ais) = (strs(&s, "scenario"), strs(&s, "column"), strs(&s, "ais"));
    let (pse, use_) = (f64s(&s, "se"), f64s(&s, "unpaired_se"));
    let (change, slo, shi) = (f64s(&s, "change"), f64s(&s, "lo"), f64s(&s, "hi"));
    let dist: Vec<Option<bool>> = s
        .column("distinguishable_from_zero")
        .unwrap()
        .bool()
        .unwrap()
        .iter()
        .collect();
    let mut serious = None;
    for i in 0..s.height() {
        if scen[i].as_deref() == Some("belts") && col[i].as_deref() == Some("total") {
            let (p, u) = (pse[i].unwrap(), use_[i].unwrap());
            let covers = slo[i].unwrap() <= 0.0 && shi[i].unwrap() >= 0.0;
            assert_eq!(dist[i], Some(!covers));
            assert!(
                p <= u * (1.0 + 1e-9),
                "{:?}: paired {p} > unpaired {u}",
                ais[i]
            );
            if ais[i].as_deref() == Some("3-6") {
                serious = Some((p, u, change[i].unwrap(), dist[i].unwrap()));
            }
        }
    }
    let (p, u, c, _) = serious.expect("belts total 3-6 row");
    assert!(p < 0.5 * u, "pairing should cut the SE: {p} vs {u}");
    // Belt use raised to 90% lowers serious injury.
    assert!(c < 0.0, "change {c}");

    // The report shows the intervals.
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        md.contains("Uncertainty from the survey design"),
        "no section"
    );
    assert!(md.contains("95% interval"));

    // --replicates 0 turns the stage off and its tables go.
    let r = fsm(
        dir,
        &[
            "run",
            "small.toml",
            "--out",
            "out",
            "-q",
            "--replicates",
            "0",
        ],
    );
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert!(!out.join("uncertainty.parquet").exists());
    assert!(!out.join("scenario_intervals.parquet").exists());
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains("the uncertainty stage did not run"));
}

#[test]
fn a_replicate_count_of_one_is_a_bad_input() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    common::small_pipeline(dir, 50);
    let r = fsm(
        dir,
        &["run", "small.toml", "--out", "out", "--replicates", "1"],
    );
    assert_eq!(
        r.status.code(),
        Some(4),
        "{}",
        String::from_utf8_lossy(&r.stderr)
    );
    let e = String::from_utf8_lossy(&r.stderr);
    assert!(
        e.contains("--replicates") && e.contains("at least 2"),
        "{e}"
    );
}
