//! `fsm optimise` through the binary on the embedded synthetic default (`pipelines/baseline.toml`
//! without `--raw`): a 3-point grid of LTV stiffness and the optimiser's path, each design
//! re-simulated in its own folder; the optimum lies in the range and is no worse than any grid
//! point; re-simulating the baseline design reproduces the run's own harm; a second run reuses
//! every design; a bad `--vary` or `--grid` is a bad input (exit 4) naming its flag.

use crate::common;

use std::path::Path;
use std::process::{Command, Output};

fn fsm(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_fsm"))
        .args(args)
        .current_dir(common::project_path("."))
        .output()
        .unwrap()
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

fn optimise(out: &Path) -> Output {
    let out = out.to_string_lossy().into_owned();
    fsm(&[
        "optimise",
        "pipelines/baseline.toml",
        "--vary",
        "ltv_stiffness=0.6..1.4",
        "--grid",
        "3",
        "--replicates",
        "10",
        "--out",
        &out,
        "--quiet",
    ])
}

#[test]
fn optimise_finds_an_optimum_in_range_no_worse_than_the_grid() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("opt");
    let r = optimise(&out);
    assert!(r.status.success(), "{}", text(&r.stderr));
    let stdout = text(&r.stdout);
    assert!(stdout.contains("optimum: ltv_stiffness = "), "{stdout}");
    // Ten survey-design replicates, each re-optimised: the optimum has an interval in range.
    assert!(!stdout.contains("interval: none"), "{stdout}");
    assert!(out.join("figures/optimise.svg").is_file());

    let t = fsm::table::read_parquet(out.join("optimise.parquet")).unwrap();
    let kind = common::columns::all_strs(&t, "kind");
    let x = common::columns::all_f64s(&t, "ltv_stiffness");
    let value = common::columns::all_f64s(&t, "value");
    let own = common::columns::all_f64s(&t, "self_protection");
    let partner = common::columns::all_f64s(&t, "partner_protection");
    let rows = |k: &str| -> Vec<usize> { (0..t.height()).filter(|&i| kind[i] == k).collect() };
    let (grid, path, optimum, baseline) = (
        rows("grid"),
        rows("path"),
        rows("optimum"),
        rows("baseline"),
    );
    assert_eq!((grid.len(), optimum.len(), baseline.len()), (3, 1, 1));
    assert!(!path.is_empty());
    let o = optimum[0];
    assert!((0.6..=1.4).contains(&x[o]), "optimum at {}", x[o]);
    let (lo, hi) = (
        common::columns::f64s(&t, "ltv_stiffness_lo")[o].expect("interval low end"),
        common::columns::f64s(&t, "ltv_stiffness_hi")[o].expect("interval high end"),
    );
    assert!(0.6 <= lo && lo <= hi && hi <= 1.4, "interval {lo}..{hi}");
    for &g in &grid {
        assert!(
            value[o] <= value[g],
            "optimum {} worse than grid {} at {}",
            value[o],
            value[g],
            x[g]
        );
    }
    for &p in &path {
        assert!(value[o] <= value[p]);
        assert!((0.6..=1.4).contains(&x[p]));
    }
    // The grid's middle point is the baseline design: re-simulated with the baseline's
    // approximating functions it gives the run's own harm.
    let b = baseline[0];
    let mid = grid
        .iter()
        .copied()
        .find(|&g| (x[g] - 1.0).abs() < 1e-9)
        .unwrap();
    assert!(
        (value[mid] - value[b]).abs() <= 1e-9 * value[b],
        "{} vs {}",
        value[mid],
        value[b]
    );
    for i in 0..t.height() {
        assert!(own[i] > 0.0 && partner[i] > 0.0 && own[i] + partner[i] < value[i]);
    }
    // The interval is the optimum's alone: every other row's interval columns are empty.
    assert_eq!(t.column("value_lo").unwrap().null_count(), t.height() - 1);
    assert!(common::columns::f64s(&t, "value_lo")[o].is_some());

    // The change table: LTV stiffness does not touch a car alone or two cars.
    let c = fsm::table::read_parquet(out.join("optimise_change.parquet")).unwrap();
    let col = common::columns::all_strs(&c, "column");
    let change = common::columns::all_f64s(&c, "change");
    for (k, d) in col.iter().zip(&change) {
        if k == "single_car" || k == "car_car" {
            assert!(d.abs() < 1e-6, "{k}: {d}");
        }
    }
    assert!(col.iter().any(|k| k == "total"));

    // Again: every design is reused from its folder.
    let r = optimise(&out);
    assert!(r.status.success(), "{}", text(&r.stderr));
    let again = text(&r.stdout);
    assert!(again.contains("(0 simulated now,"), "{again}");
}

#[test]
fn a_bad_vary_or_grid_is_a_bad_input_naming_its_flag() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("opt").to_string_lossy().into_owned();
    for (args, flag) in [
        (vec!["--vary", "stiffness=0.6..1.4"], "--vary"),
        (vec!["--vary", "ltv_stiffness=1.4..0.6"], "--vary"),
        (vec!["--vary", "ltv_stiffness=0.6"], "--vary"),
        (
            vec![
                "--vary",
                "ltv_stiffness=0.6..1.4",
                "--vary",
                "ltv_stiffness=0.8..1.2",
            ],
            "--vary",
        ),
        (
            vec!["--vary", "ltv_stiffness=0.6..1.4", "--grid", "2"],
            "--grid",
        ),
    ] {
        let mut a = vec!["optimise", "pipelines/baseline.toml", "--out", &out];
        a.extend(args.iter().copied());
        let r = fsm(&a);
        let err = text(&r.stderr);
        assert_eq!(r.status.code(), Some(4), "{args:?}: {err}");
        assert!(err.contains(flag), "{args:?}: {err}");
    }
    // Nothing was run for them.
    assert!(!Path::new(&out).exists());
}

/// The library call the replicate wiring makes: `run_optimise` with replicate case weights fills
/// the optimum's interval, re-scoring the designs already simulated (none simulated again).
#[test]
fn replicate_case_weights_fill_the_optimum_interval() {
    use fsm::pipeline::optimise::{run_optimise, ObjectiveKind, OptimiseSettings, Replicates};
    let dir = tempfile::tempdir().unwrap();
    let pipeline = common::small_pipeline(dir.path(), 300);
    let p = fsm::pipeline::Pipeline::load(&pipeline).unwrap();
    let s = OptimiseSettings::new(
        vec!["ltv_stiffness=0.8..1.2".parse().unwrap()],
        ObjectiveKind::Harm,
        3,
    )
    .unwrap();
    let opts = fsm::pipeline::RunOptions::default();
    let first = run_optimise(&p, &s, opts, Replicates::None).unwrap();
    assert!(first.interval.is_none());
    assert!(first
        .notes
        .iter()
        .any(|n| n.contains("no replicate case weights")));
    // Planted replicates: the run's weights with each case's occupants scaled by a factor in
    // [0.7, 1.3] that differs from replicate to replicate.
    let cw = fsm::table::read_parquet(first.out_dir.join("harm_case_weights.parquet")).unwrap();
    let ids = common::columns::all_i64s(&cw, "case_id");
    let n = common::columns::all_f64s(&cw, "annual_occupants");
    let reps: Vec<polars::prelude::DataFrame> = (1..=4)
        .map(|r| {
            let scaled: Vec<f64> = ids
                .iter()
                .zip(&n)
                .map(|(id, x)| x * (1.0 + 0.3 * ((*id * r) as f64).sin()))
                .collect();
            polars::df!("case_id" => ids.clone(), "annual_occupants" => scaled).unwrap()
        })
        .collect();
    let again = run_optimise(&p, &s, opts, Replicates::Given(&reps)).unwrap();
    assert_eq!(again.simulated, 0, "every design is reused");
    let iv = again.interval.expect("an interval");
    assert_eq!((iv.replicates, iv.optima.len()), (4, 4));
    let (lo, hi) = iv.x[0];
    assert!(0.8 <= lo && lo <= hi && hi <= 1.2, "{iv:?}");
    assert!(iv.value.0 <= iv.value.1);
    let t = &again.table;
    let last = t.height() - 1;
    let at = |c: &str| common::columns::f64s(t, c)[last];
    assert_eq!(common::columns::all_strs(t, "kind")[last], "optimum");
    assert_eq!(
        (at("ltv_stiffness_lo"), at("ltv_stiffness_hi")),
        (Some(lo), Some(hi))
    );
    assert_eq!(at("car_stiffness_lo"), None);
    assert_eq!(at("value_lo"), Some(iv.value.0));
}
