//! Ingest on small files in a temporary folder: malformed files stop with an error naming the
//! file, line and column (and the CLI exits non-zero leaving no outputs), unusable rows are
//! quarantined with their line and reason, and Parquet input gives the same occupants as CSV.

use crate::common::columns::strs;

use fsm::cds::{self, CdsError, SubsetSettings, SynthSettings};
use indicatif::ProgressBar;
use polars::prelude::*;
use std::collections::BTreeSet;
use std::path::Path;

/// A small valid sample (the synthetic generator writes the real layout).
fn fixture(dir: &Path, years: &[u16]) {
    let s = SynthSettings {
        cases_per_year: 150,
        seed: 7,
        targets: None,
    };
    cds::synthesize_sample(dir, years, &s).unwrap();
}

/// Edit field `column` of (1-based) `line` of a CSV written by the fixture (no quoted commas).
fn set_field(path: &Path, line: usize, column: &str, value: &str) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let header: Vec<&str> = lines[0].split(',').collect();
    let idx = header
        .iter()
        .position(|h| h.trim_matches('"') == column)
        .unwrap();
    let mut fields: Vec<String> = lines[line - 1].split(',').map(str::to_string).collect();
    fields[idx] = value.to_string();
    lines[line - 1] = fields.join(",");
    std::fs::write(path, lines.join("\n") + "\n").unwrap();
}

fn ingest(dir: &Path, years: &[u16]) -> Result<cds::IngestTables, CdsError> {
    cds::ingest(
        dir,
        years,
        &SubsetSettings::default(),
        &ProgressBar::hidden(),
    )
}

fn err(dir: &Path) -> String {
    match ingest(dir, &[2005]) {
        Ok(_) => panic!("malformed input was accepted"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn missing_column_names_file_line_and_column() {
    let d = tempfile::tempdir().unwrap();
    fixture(d.path(), &[2005]);
    let p = d.path().join("oa2005.csv");
    let text = std::fs::read_to_string(&p)
        .unwrap()
        .replacen("\"MAIS\"", "\"MAIS_X\"", 1);
    std::fs::write(&p, text).unwrap();
    let e = err(d.path());
    assert!(
        e.contains("oa2005.csv") && e.contains("line 1") && e.contains("`MAIS`"),
        "{e}"
    );
}

#[test]
fn wrong_type_names_file_line_and_column() {
    let d = tempfile::tempdir().unwrap();
    fixture(d.path(), &[2005]);
    let p = d.path().join("gv2005.csv");
    let n = std::fs::read_to_string(&p).unwrap().lines().count();
    for line in 2..=n {
        set_field(&p, line, "BODYTYPE", "\"sedan\"");
    }
    let e = err(d.path());
    assert!(
        e.contains("gv2005.csv")
            && e.contains("line 2")
            && e.contains("`BODYTYPE`")
            && e.contains("wrong type"),
        "{e}"
    );
}

#[test]
fn truncated_row_names_file_line_and_column() {
    let d = tempfile::tempdir().unwrap();
    fixture(d.path(), &[2005]);
    let p = d.path().join("ve2005.csv");
    let text = std::fs::read_to_string(&p).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let cut = lines[4].rfind(',').unwrap();
    lines[4].truncate(cut);
    std::fs::write(&p, lines.join("\n") + "\n").unwrap();
    let e = err(d.path());
    assert!(
        e.contains("ve2005.csv") && e.contains("line 5") && e.contains("`VEHNO`"),
        "{e}"
    );
}

#[test]
fn file_cut_inside_a_quoted_field_is_an_error() {
    let d = tempfile::tempdir().unwrap();
    fixture(d.path(), &[2005]);
    let p = d.path().join("ve2005.csv");
    let text = std::fs::read_to_string(&p).unwrap();
    let lines: Vec<&str> = text.lines().take(9).collect();
    let last = lines[8];
    let cut = last.find("\"F").or_else(|| last.find(",\"")).unwrap() + 2;
    let body = lines[..8].join("\n") + "\n" + &last[..cut];
    std::fs::write(&p, body).unwrap();
    let e = err(d.path());
    assert!(e.contains("ve2005.csv") && e.contains("line 9"), "{e}");
}

#[test]
fn invalid_utf8_names_file_line_and_column() {
    let d = tempfile::tempdir().unwrap();
    fixture(d.path(), &[2005]);
    let p = d.path().join("oa2005.csv");
    let mut bytes = std::fs::read(&p).unwrap();
    // Line 7, inside the CASEID field (4th column: `"  1S"`).
    let start: usize = bytes
        .split(|b| *b == b'\n')
        .take(6)
        .map(|l| l.len() + 1)
        .sum();
    let line7 = &bytes[start..];
    let field4 = line7
        .iter()
        .enumerate()
        .filter(|(_, b)| **b == b',')
        .nth(2)
        .unwrap()
        .0;
    bytes[start + field4 + 2] = 0xFF;
    std::fs::write(&p, bytes).unwrap();
    let e = err(d.path());
    assert!(
        e.contains("oa2005.csv")
            && e.contains("line 7")
            && e.contains("column CASEID")
            && e.contains("UTF-8"),
        "{e}"
    );
}

#[test]
fn cli_exits_non_zero_and_writes_nothing_on_malformed_input() {
    let d = tempfile::tempdir().unwrap();
    let raw = d.path().join("raw");
    fixture(&raw, &[2005]);
    let p = raw.join("oa2005.csv");
    let text = std::fs::read_to_string(&p)
        .unwrap()
        .replacen("\"SEATPOS\"", "\"SEAT\"", 1);
    std::fs::write(&p, text).unwrap();
    let pipeline = d.path().join("p.toml");
    std::fs::write(&pipeline, "name = \"t\"\nyears = \"2005\"\n").unwrap();
    let out = d.path().join("out");
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_fsm"))
        .args(["ingest", pipeline.to_str().unwrap(), "--raw"])
        .arg(&raw)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(!status.status.success());
    let stderr = String::from_utf8_lossy(&status.stderr);
    assert!(
        stderr.contains("oa2005.csv") && stderr.contains("`SEATPOS`"),
        "{stderr}"
    );
    let written: Vec<_> = std::fs::read_dir(&out)
        .map(|r| r.filter_map(|e| e.ok()).map(|e| e.file_name()).collect())
        .unwrap_or_default();
    assert!(
        !written.iter().any(|n| {
            let n = n.to_string_lossy();
            n.ends_with(".parquet") || n.ends_with(".partial")
        }),
        "outputs written: {written:?}"
    );
}

#[test]
fn unusable_rows_are_quarantined_with_line_column_and_reason() {
    let d = tempfile::tempdir().unwrap();
    fixture(d.path(), &[2005]);
    let before = ingest(d.path(), &[2005]).unwrap();
    let oa = d.path().join("oa2005.csv");
    set_field(&oa, 3, "RATWGT", "-1.5");
    set_field(&oa, 4, "RATWGT", "NA");
    set_field(&oa, 5, "AGE", "12x");
    set_field(&oa, 8, "MANUSE", "7");
    set_field(&oa, 9, "HEIGHT", "400");
    // Line 6 duplicated at the end of the file: both copies are quarantined.
    let text = std::fs::read_to_string(&oa).unwrap();
    let dup = text.lines().nth(5).unwrap().to_string();
    let n_lines = text.lines().count();
    std::fs::write(&oa, format!("{text}{dup}\n")).unwrap();
    // A VE row pointing at a vehicle GV does not have.
    let ve = d.path().join("ve2005.csv");
    set_field(&ve, 2, "VEHNO", "9");

    let t = ingest(d.path(), &[2005]).unwrap();
    let q = &t.quarantine;
    let lines: Vec<i64> = q
        .column("line")
        .unwrap()
        .i64()
        .unwrap()
        .iter()
        .map(|v| v.unwrap())
        .collect();
    type Entry = (String, i64, String, String, String);
    let got: BTreeSet<Entry> = (0..q.height())
        .map(|i| {
            (
                strs(q, "table")[i].clone(),
                lines[i],
                strs(q, "action")[i].clone(),
                strs(q, "column")[i].clone(),
                strs(q, "reason")[i].clone(),
            )
        })
        .collect();
    // Key, weight and link faults quarantine the row; a bad value of another field only makes
    // that field unknown (the row stays).
    let want: BTreeSet<Entry> = [
        ("oa", 3, "quarantined", "RATWGT", "negative_weight"),
        ("oa", 4, "quarantined", "RATWGT", "missing_weight"),
        ("oa", 5, "set_unknown", "AGE", "unparseable"),
        ("oa", 6, "quarantined", "OCCNO", "duplicate_key"),
        (
            "oa",
            n_lines as i64 + 1,
            "quarantined",
            "OCCNO",
            "duplicate_key",
        ),
        ("oa", 8, "set_unknown", "MANUSE", "undefined_code"),
        ("oa", 9, "set_unknown", "HEIGHT", "out_of_range"),
        ("ve", 2, "quarantined", "VEHNO", "vehicle_missing_from_gv"),
    ]
    .into_iter()
    .map(|(a, b, c, d, e)| {
        (
            a.to_string(),
            b,
            c.to_string(),
            d.to_string(),
            e.to_string(),
        )
    })
    .collect();
    assert_eq!(got, want);
    assert!(strs(q, "file")
        .iter()
        .all(|f| f.ends_with("oa2005.csv") || f.ends_with("ve2005.csv")));
    let value_of = |line: i64| {
        let i = lines.iter().position(|l| *l == line).unwrap();
        strs(q, "value")[i].clone()
    };
    assert_eq!(value_of(5), "12x");
    assert_eq!(value_of(8), "7");
    cds::ledger::check_balance(&t.ledger).unwrap();

    // The ledger counts the quarantined rows; nothing else changed for OA but these rows.
    let read = |df: &DataFrame, table: &str, outcome: &str| -> i64 {
        df.clone()
            .lazy()
            .filter(
                col("table")
                    .eq(lit(table))
                    .and(col("outcome").eq(lit(outcome))),
            )
            .select([col("rows").sum()])
            .collect()
            .unwrap()
            .column("rows")
            .unwrap()
            .i64()
            .unwrap()
            .get(0)
            .unwrap()
    };
    assert_eq!(
        read(&t.ledger, "oa", "read"),
        read(&before.ledger, "oa", "read") + 1
    );
    assert_eq!(read(&t.ledger, "oa", "quarantined"), 4);
    assert_eq!(read(&t.ledger, "ve", "quarantined"), 1);
    // Per field: how many values were set unknown, and why.
    let unknown = |column: &str, reason: &str| -> i64 {
        t.ledger
            .clone()
            .lazy()
            .filter(
                col("table")
                    .eq(lit("oa"))
                    .and(col("outcome").eq(lit("set_unknown")))
                    .and(col("column").eq(lit(column)))
                    .and(col("rule").eq(lit(reason))),
            )
            .collect()
            .unwrap()
            .column("rows")
            .unwrap()
            .i64()
            .unwrap()
            .get(0)
            .unwrap()
    };
    assert_eq!(unknown("AGE", "unparseable"), 1);
    assert_eq!(unknown("MANUSE", "undefined_code"), 1);
    assert_eq!(unknown("HEIGHT", "out_of_range"), 1);
    assert_eq!(unknown("HEIGHT", "unparseable"), 0);
    // The fixture's OA file has no STRATIF column: every row's stratum is unknown, said once
    // for the file (not a value fault of any row).
    let absent = unknown("STRATIF", "column_absent");
    assert_eq!(absent, read(&t.ledger, "oa", "read"));
    assert_eq!(read(&t.ledger, "oa", "set_unknown") - absent, 3);
    // The rows with a value set unknown are still there (kept, or excluded by a rule).
    assert_eq!(
        read(&t.ledger, "oa", "kept") + read(&t.ledger, "oa", "excluded"),
        read(&t.ledger, "oa", "read") - 4
    );
}

#[test]
fn parquet_input_gives_the_same_occupants_as_csv() {
    let d = tempfile::tempdir().unwrap();
    let (csv, pq) = (d.path().join("csv"), d.path().join("pq"));
    fixture(&csv, &[2005, 2006]);
    std::fs::create_dir_all(&pq).unwrap();
    for f in ["gv", "ve", "oa"] {
        // 2005 as Parquet with Polars-inferred types (integers, floats, text); 2006 stays CSV
        // under an upper-case name, so one run reads both formats.
        let mut df = CsvReadOptions::default()
            .with_has_header(true)
            .map_parse_options(|o| {
                o.with_null_values(Some(NullValues::AllColumnsSingle("NA".into())))
            })
            .try_into_reader_with_file_path(Some(csv.join(format!("{f}2005.csv"))))
            .unwrap()
            .finish()
            .unwrap();
        let file = std::fs::File::create(pq.join(format!("{f}2005.parquet"))).unwrap();
        ParquetWriter::new(file).finish(&mut df).unwrap();
        std::fs::copy(
            csv.join(format!("{f}2006.csv")),
            pq.join(format!("{}2006.CSV", f.to_uppercase())),
        )
        .unwrap();
    }
    let a = ingest(&csv, &[2005, 2006]).unwrap();
    let b = ingest(&pq, &[2005, 2006]).unwrap();
    assert!(a.occupants.height() > 20);
    assert!(a.occupants.equals_missing(&b.occupants));
    // (Line rows exist for the text files only.)
    let rows = |t: &cds::IngestTables| {
        t.ledger
            .clone()
            .lazy()
            .filter(
                col("outcome")
                    .neq(lit("lines"))
                    .and(col("outcome").neq(lit("line"))),
            )
            .collect()
            .unwrap()
            .column("rows")
            .unwrap()
            .i64()
            .unwrap()
            .to_vec()
    };
    assert_eq!(rows(&a), rows(&b));
}

#[test]
fn occupants_schema_is_the_agreed_one() {
    let d = tempfile::tempdir().unwrap();
    fixture(d.path(), &[2009]);
    let t = ingest(d.path(), &[2009]).unwrap();
    let schema: Vec<(String, String)> = t
        .occupants
        .schema()
        .iter()
        .map(|(n, d)| (n.to_string(), d.to_string()))
        .collect();
    let want = [
        ("year", "i32"),
        ("psu", "i32"),
        ("caseno", "i32"),
        ("vehno", "i32"),
        ("occno", "i32"),
        ("ratwgt", "f64"),
        ("mode", "str"),
        ("vehicle", "str"),
        ("partner", "str"),
        ("seat", "str"),
        ("belt", "str"),
        ("airbag", "str"),
        ("delta_v_kph", "f64"),
        ("dv_est_band", "i32"),
        ("height_cm", "f64"),
        ("sex", "str"),
        ("age", "i32"),
        ("mais", "i32"),
        ("fatal", "bool"),
        ("crush_extent", "i32"),
        ("stratif", "str"),
        // Why a value is missing (SAS missing codes; `indistinct` from CSV): cds::sas::missing.
        ("mais_missing", "str"),
        ("height_cm_missing", "str"),
        ("age_missing", "str"),
        ("sex_missing", "str"),
        ("belt_missing", "str"),
        ("airbag_missing", "str"),
        ("delta_v_kph_missing", "str"),
        ("dv_est_band_missing", "str"),
    ];
    let want: Vec<(String, String)> = want
        .iter()
        .map(|(a, b)| (a.to_string(), b.to_string()))
        .collect();
    assert_eq!(schema, want);
    // Labels are the domain's strings.
    use fsm::domain::{Airbag, Belt, Label, Mode, Partner, Seat, VehicleClass};
    let ok = |c: &str, all: Vec<&str>| {
        assert!(
            strs(&t.occupants, c)
                .iter()
                .all(|v| v.is_empty() || all.contains(&v.as_str())),
            "{c}"
        );
    };
    ok("mode", Mode::ALL.iter().map(|l| l.as_str()).collect());
    ok(
        "vehicle",
        VehicleClass::ALL.iter().map(|l| l.as_str()).collect(),
    );
    ok("partner", Partner::ALL.iter().map(|l| l.as_str()).collect());
    ok("seat", Seat::ALL.iter().map(|l| l.as_str()).collect());
    ok("belt", Belt::ALL.iter().map(|l| l.as_str()).collect());
    ok("airbag", Airbag::ALL.iter().map(|l| l.as_str()).collect());
}

/// The corpus's small valid tables of 2005 (tests/bad_inputs/base/raw), copied to `dir`.
fn base_tables(dir: &Path) {
    let base = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/bad_inputs/base/raw");
    for f in ["gv2005.csv", "ve2005.csv", "oa2005.csv"] {
        std::fs::copy(base.join(f), dir.join(f)).unwrap();
    }
}

#[test]
fn an_implausible_delta_v_is_unknown_and_keeps_the_vehicle_and_its_occupants() {
    let d = tempfile::tempdir().unwrap();
    base_tables(d.path());
    let before = ingest(d.path(), &[2005]).unwrap();
    // Vehicle (2, 1, 1) has two in-scope occupants; a line break inside a quoted field of the
    // first record moves the faulty record to physical line 4.
    let gv = d.path().join("gv2005.csv");
    let text = std::fs::read_to_string(&gv)
        .unwrap()
        .replacen("\"1\",2,1,1,4,32,", "\"1\",2,1,1,4,166,", 1)
        .replacen("\"  1S\"", "\" \n1S\"", 1);
    std::fs::write(&gv, text).unwrap();
    let t = ingest(d.path(), &[2005]).unwrap();
    assert_eq!(t.occupants.height(), before.occupants.height());
    let occ = t
        .occupants
        .clone()
        .lazy()
        .filter(col("psu").eq(lit(2)).and(col("caseno").eq(lit(1))))
        .collect()
        .unwrap();
    assert_eq!(occ.height(), 2);
    assert_eq!(occ.column("delta_v_kph").unwrap().null_count(), 2);
    assert!(strs(&occ, "delta_v_kph_missing")
        .iter()
        .all(|v| v == "rejected"));
    // Named in the quarantine (kept row), counted in the ledger for its field and reason.
    let q = &t.quarantine;
    assert_eq!(q.height(), 1, "{q}");
    assert_eq!(strs(q, "action"), ["set_unknown"]);
    assert_eq!(strs(q, "column"), ["DVTOTAL"]);
    assert_eq!(strs(q, "reason"), ["out_of_range"]);
    assert_eq!(strs(q, "value"), ["166"]);
    assert_eq!(q.column("line").unwrap().i64().unwrap().get(0), Some(2));
    let l = t
        .ledger
        .clone()
        .lazy()
        .filter(
            col("outcome")
                .eq(lit("set_unknown"))
                .and(col("column").eq(lit("DVTOTAL")))
                .and(col("rule").eq(lit("out_of_range"))),
        )
        .collect()
        .unwrap();
    assert_eq!(l.column("rows").unwrap().i64().unwrap().get(0), Some(1));
    assert_eq!(
        l.column("weighted").unwrap().f64().unwrap().get(0),
        Some(120.5)
    );
    // The line break is a continuation line of the first record.
    let lines = |rule: &str| -> i64 {
        t.ledger
            .clone()
            .lazy()
            .filter(
                col("table")
                    .eq(lit("gv"))
                    .and(col("outcome").eq(lit("line")))
                    .and(col("rule").eq(lit(rule))),
            )
            .collect()
            .unwrap()
            .column("rows")
            .unwrap()
            .i64()
            .unwrap()
            .get(0)
            .unwrap()
    };
    assert_eq!(
        (lines("header"), lines("record"), lines("continuation")),
        (1, 5, 1)
    );
    // A bad value in the next record is reported on its physical line, 4.
    let gv_text = std::fs::read_to_string(&gv).unwrap().replacen(
        "\"2\",2,2,1,4,41,0,",
        "\"2\",2,2,1,4,41,X,",
        1,
    );
    std::fs::write(&gv, gv_text).unwrap();
    let t = ingest(d.path(), &[2005]).unwrap();
    let q = &t.quarantine;
    let lines: Vec<i64> = q
        .column("line")
        .unwrap()
        .i64()
        .unwrap()
        .iter()
        .flatten()
        .collect();
    assert_eq!(lines, [2, 4], "{q}");
    assert_eq!(strs(q, "column"), ["DVTOTAL", "DVEST"]);
}

#[test]
fn an_allowed_empty_year_is_left_out_of_the_annual_figures_and_said_so() {
    use fsm::pipeline::{self, Pipeline, Run, RunOptions};
    let d = tempfile::tempdir().unwrap();
    let raw = d.path().join("raw");
    std::fs::create_dir_all(&raw).unwrap();
    base_tables(&raw);
    for t in ["gv", "ve", "oa"] {
        let text = std::fs::read_to_string(raw.join(format!("{t}2005.csv"))).unwrap();
        let header = text.lines().next().unwrap();
        std::fs::write(raw.join(format!("{t}2006.csv")), format!("{header}\n")).unwrap();
    }
    let write = |allow: &str| {
        let p = d.path().join("p.toml");
        std::fs::write(
            &p,
            format!("name = \"e\"\nyears = \"2005-2006\"\noutput = \"out\"\n[input]\nraw = \"raw\"\n{allow}"),
        )
        .unwrap();
        Pipeline::load(&p).unwrap()
    };
    // Not allowed: an error naming the empty file.
    let p = write("");
    let mut run = Run::open(&p, RunOptions::default()).unwrap();
    let e = pipeline::run_ingest(&mut run, &p).unwrap_err().to_string();
    assert!(
        e.contains("gv2006.csv") && e.contains("no data rows"),
        "{e}"
    );
    drop(run);
    // Allowed: annual figures over the one year with data, with a note.
    let p = write("allow_empty_years = [2006]\n");
    let mut run = Run::open(&p, RunOptions::default()).unwrap();
    let ing = pipeline::run_ingest(&mut run, &p).unwrap();
    assert!(ing.notes.is_empty());
    let st = pipeline::run_stats(&mut run, &p).unwrap();
    assert_eq!(st.notes.len(), 1);
    assert!(
        st.notes[0].contains("1 of the run's 2 accident years") && st.notes[0].contains("2006"),
        "{:?}",
        st.notes
    );
    let out = run.out_dir().to_path_buf();
    let occ = fsm::table::read_parquet(out.join("occupants.parquet")).unwrap();
    let total: f64 = occ.column("ratwgt").unwrap().f64().unwrap().sum().unwrap();
    let cw = fsm::table::read_parquet(out.join("case_weights.parquet")).unwrap();
    let annual: f64 = cw
        .column("annual_occupants")
        .unwrap()
        .f64()
        .unwrap()
        .sum()
        .unwrap();
    assert!(
        (annual - total).abs() < 1e-9 * total,
        "annual {annual} vs Σ ratwgt {total}: divided by the year with data only"
    );
    // Every file of the empty year has its ledger rows, zeros.
    let ledger = fsm::table::read_parquet(out.join("ledger.parquet")).unwrap();
    let read_2006 = ledger
        .lazy()
        .filter(
            col("year")
                .eq(lit(2006))
                .and(col("outcome").eq(lit("read"))),
        )
        .collect()
        .unwrap();
    assert_eq!(read_2006.height(), 3);
    assert!(read_2006
        .column("rows")
        .unwrap()
        .i64()
        .unwrap()
        .iter()
        .all(|r| r == Some(0)));
    run.finish().unwrap();
    let m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(p.output_dir().join("manifest.json")).unwrap())
            .unwrap();
    let stats = m["stages"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["stage"] == "stats")
        .unwrap();
    assert!(stats["notes"][0].as_str().unwrap().contains("2006"));
}

/// OA.STRATIF is an optional column: a file without it (the synthetic sample has none) gives
/// null `stratif` and a ledger row `set_unknown` / `column_absent` counting every row of the
/// file; a file with it carries each row's value into `occupants.stratif`, and the row is 0.
#[test]
fn oa_stratif_is_carried_and_a_file_without_it_says_so_in_the_ledger() {
    let d = tempfile::tempdir().unwrap();
    fixture(d.path(), &[2005]);
    let absent_rows = |t: &cds::IngestTables| {
        let l = &t.ledger;
        let (table, rule, column) = (strs(l, "table"), strs(l, "rule"), strs(l, "column"));
        let outcome = strs(l, "outcome");
        let rows = l.column("rows").unwrap().i64().unwrap().to_vec();
        let read = (0..l.height())
            .find(|&i| table[i] == "oa" && outcome[i] == "read")
            .and_then(|i| rows[i])
            .unwrap();
        let absent: Vec<i64> = (0..l.height())
            .filter(|&i| rule[i] == "column_absent")
            .map(|i| {
                assert_eq!((table[i].as_str(), column[i].as_str()), ("oa", "STRATIF"));
                assert_eq!(outcome[i], "set_unknown");
                rows[i].unwrap()
            })
            .collect();
        (read, absent)
    };
    let t = ingest(d.path(), &[2005]).unwrap();
    assert!(t.occupants.column("stratif").unwrap().null_count() == t.occupants.height());
    let (read, absent) = absent_rows(&t);
    assert!(read > 0);
    assert_eq!(absent, [read]);

    // The column added, in the exports' style: "B" for odd case numbers, "E" for even ones.
    let path = d.path().join("oa2005.csv");
    let text = std::fs::read_to_string(&path).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap();
    let caseno = header.split(',').position(|h| h == "\"CASENO\"").unwrap();
    let mut out = format!("{header},\"STRATIF\"\n");
    for l in lines {
        let c: i64 = l.split(',').nth(caseno).unwrap().parse().unwrap();
        out.push_str(&format!("{l},\"{}\"\n", if c % 2 == 1 { "B" } else { "E" }));
    }
    std::fs::write(&path, out).unwrap();
    let t = ingest(d.path(), &[2005]).unwrap();
    let (_, absent) = absent_rows(&t);
    assert_eq!(absent, [0]);
    let occ = &t.occupants;
    let caseno = occ.column("caseno").unwrap().i32().unwrap().to_vec();
    let stratif = strs(occ, "stratif");
    assert!(occ.height() > 0);
    for (c, s) in caseno.iter().zip(&stratif) {
        assert_eq!(s, if c.unwrap() % 2 == 1 { "B" } else { "E" });
    }
}
