//! The run as its users read it: stage lines as stages end and a closing summary (or nothing
//! with `--quiet`), `summary.json` with the verdicts, `fsm run --check` / `[verdict] check`
//! exiting 3 exactly when a required criterion fails, `--json`, and `fsm export --csv`.

use crate::common;

use std::path::Path;
use std::process::{Command, Output};

use polars::prelude::*;

fn fsm(args: &[&str], dir: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_fsm"))
        .args(args)
        .current_dir(dir)
        .output()
        .unwrap()
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// The small pipeline with its `[verdict]` criteria replaced.
fn with_criteria(dir: &Path, verdict: &str) {
    let p = dir.join("small.toml");
    let t = std::fs::read_to_string(&p).unwrap();
    let base = t.split("\n[verdict]").next().unwrap().to_string();
    std::fs::write(&p, format!("{base}\n{verdict}")).unwrap();
}

const LOOSE: &str = "[verdict]\n[[verdict.criteria]]\nname = \"loose\"\ntitle = \"AIS 3+ of all \
    occupants, any distance\"\ntable = \"validation\"\ngroups = [\"all\"]\nlevels = [\"3+\"]\n\
    min_share = 0.0\nrequired = true\n";

/// A required criterion on the check years, which a run of 2005–2006 without `fit_years` does
/// not have: it cannot be judged, so it fails the check.
const HELD_OUT: &str = "[[verdict.criteria]]\nname = \"held-out\"\ntitle = \"AIS 3+ on the \
    check years\"\ntable = \"validation\"\nsample = \"check\"\ngroups = [\"all\"]\n\
    levels = [\"3+\"]\nrequired = true\n";

fn summary(out: &Path) -> fsm::report::summary::Summary {
    fsm::report::summary::read(&out.join("summary.json")).unwrap()
}

#[test]
fn check_exits_3_exactly_when_a_required_criterion_fails() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    common::small_pipeline(dir, 150);
    let out = dir.join("out");

    // Every required criterion passes: exit 0, with the stage lines and the closing summary.
    with_criteria(dir, LOOSE);
    let r = fsm(&["run", "small.toml", "--check"], dir);
    let err = text(&r.stderr);
    assert!(r.status.success(), "{err}");
    let s = summary(&out);
    assert_eq!(s.verdict, "pass");
    assert!(s.required_failed.is_empty());
    assert_eq!(s.criteria.len(), 1);
    let v = &s.criteria[0];
    assert_eq!((v.name.as_str(), v.judged), ("loose", 1));
    // a line per stage, in run order, then the summary
    let at = |needle: &str| {
        err.find(needle)
            .unwrap_or_else(|| panic!("stderr lacks {needle}:\n{err}"))
    };
    let order = [
        "ingest  ran",
        "vehicle  ran",
        "stats  ran",
        "occupant  ran",
        "injury  ran",
        "harm  ran",
        "scenario belts  ran",
        "whatif  ran",
        "report  ran",
        "verdict: PASS",
        "pass  loose (required): 1 of 1 inside",
        "outputs: ",
        "time: ",
    ];
    let pos: Vec<usize> = order.iter().map(|n| at(n)).collect();
    assert!(pos.windows(2).all(|w| w[0] < w[1]), "out of order:\n{err}");
    assert!(r.stdout.is_empty(), "nothing on stdout without --json");

    // A required criterion that cannot be judged: exit 3, named; the outputs still land.
    with_criteria(dir, &format!("{LOOSE}{HELD_OUT}"));
    let r = fsm(&["run", "small.toml", "--check", "--json"], dir);
    let err = text(&r.stderr);
    assert_eq!(r.status.code(), Some(3), "{err}");
    assert!(
        err.contains("held-out") && err.contains("verdict: FAIL"),
        "{err}"
    );
    let s = summary(&out);
    assert_eq!(s.verdict, "fail");
    assert_eq!(s.required_failed, vec!["held-out".to_string()]);
    assert_eq!(
        s.criteria[1].status,
        fsm::report::verdict::Status::Unavailable
    );
    // --json: the very summary.json on stdout
    let printed: fsm::report::summary::Summary = serde_json::from_slice(&r.stdout).unwrap();
    assert_eq!(printed, s);
    common::check_consistent(&out).unwrap();
    // The report opens with the verdict panel, the failed criterion marked.
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    let panel = &html[html.find("class=\"verdicts fail\"").expect("verdict panel")..];
    let held_out = s
        .criteria
        .iter()
        .find(|c| c.name == "held-out")
        .expect("the held-out criterion in summary.json");
    assert!(
        panel.contains(&held_out.title),
        "criterion {:?} missing from the panel",
        held_out.title
    );

    // Without --check the same run exits 0 (an unchanged rerun: everything reused) …
    let r = fsm(&["run", "small.toml", "--quiet"], dir);
    assert!(r.status.success());
    assert!(r.stderr.is_empty(), "--quiet printed {}", text(&r.stderr));
    // … and `[verdict] check = true` gates like --check.
    let gated = format!(
        "{}{HELD_OUT}",
        LOOSE.replacen("[verdict]\n", "[verdict]\ncheck = true\n", 1)
    );
    with_criteria(dir, &gated);
    let r = fsm(&["run", "small.toml", "--quiet"], dir);
    assert_eq!(r.status.code(), Some(3), "{}", text(&r.stderr));
}

#[test]
fn bad_criteria_are_settings_errors_naming_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    common::small_pipeline(dir, 150);
    with_criteria(
        dir,
        "[verdict]\n[[verdict.criteria]]\nname = \"x\"\ntitle = \"x\"\ntable = \"validation\"\n\
         groups = [\"truck\"]\nlevels = [\"3+\"]\n",
    );
    let r = fsm(&["run", "small.toml"], dir);
    let err = text(&r.stderr);
    assert!(!r.status.success());
    assert!(
        err.contains("small.toml") && err.contains("group `truck`"),
        "{err}"
    );
    assert!(!dir.join("out").exists(), "a settings error wrote outputs");
}

#[test]
fn export_writes_every_table_as_csv_and_runs_keep_it_current() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    common::small_pipeline(dir, 150);
    let out = dir.join("out");
    assert!(fsm(&["run", "small.toml", "--quiet"], dir).status.success());
    // Before a run there is nothing to export; --csv is required.
    assert_eq!(fsm(&["export", "small.toml"], dir).status.code(), Some(2));
    let r = fsm(&["export", "small.toml", "--csv"], dir);
    assert!(r.status.success(), "{}", text(&r.stderr));
    let tables = fsm::pipeline::export::tables_in(&out);
    assert!(tables.len() > 30, "{tables:?}");
    for rel in &tables {
        let csv = out
            .join("csv")
            .join(format!("{}.csv", rel.trim_end_matches(".parquet")));
        assert!(csv.is_file(), "{} not exported", csv.display());
    }
    // The CSV reads back to the table's numbers (floats at full precision, nulls empty).
    let harm = fsm::table::read_parquet(out.join("harm.parquet")).unwrap();
    let back = CsvReadOptions::default()
        .with_has_header(true)
        .try_into_reader_with_file_path(Some(out.join("csv/harm.csv")))
        .unwrap()
        .finish()
        .unwrap();
    assert_eq!(back.height(), harm.height());
    for c in [
        "expected_occupants",
        "expected_deaths",
        "harm_fatal_equivalents",
        "share",
    ] {
        let a = harm.column(c).unwrap().f64().unwrap().clone();
        let b = back.column(c).unwrap().cast(&DataType::Float64).unwrap();
        let b = b.f64().unwrap();
        assert!(
            a.iter().zip(b.iter()).all(|(x, y)| x == y),
            "{c} differs after the CSV round trip"
        );
    }
    let dict = std::fs::read_to_string(out.join("csv/dictionary.csv")).unwrap();
    let documented: usize = fsm::dictionary::dictionary()
        .unwrap()
        .tables
        .iter()
        .map(|t| t.columns.len())
        .sum();
    assert_eq!(dict.lines().count(), documented + 1);
    common::check_consistent(&out).unwrap();

    // A rerun on other years re-exports with the new tables; the manifest lists the CSVs.
    // (2005: the fleet-mix scenarios need every head-on pairing in the year run, and of this
    // 150-case sample only 2005 alone has an LTV-LTV head-on.)
    let r = fsm(&["run", "small.toml", "--years", "2005"], dir);
    assert!(r.status.success(), "{}", text(&r.stderr));
    assert!(
        text(&r.stderr).contains("export  ran"),
        "{}",
        text(&r.stderr)
    );
    let again = fsm::table::read_parquet(out.join("harm.parquet")).unwrap();
    let csv = std::fs::read_to_string(out.join("csv/harm.csv")).unwrap();
    let first = again
        .column("expected_occupants")
        .unwrap()
        .f64()
        .unwrap()
        .get(0)
        .unwrap();
    assert!(csv.lines().nth(1).unwrap().contains(&format!("{first}")));
    common::check_consistent(&out).unwrap();

    // --to: elsewhere, outside the manifest.
    let to = dir.join("elsewhere");
    let r = fsm(&["export", "small.toml", "--csv", "--to", "elsewhere"], dir);
    assert!(r.status.success(), "{}", text(&r.stderr));
    assert!(to.join("harm.csv").is_file() && to.join("dictionary.csv").is_file());
}
