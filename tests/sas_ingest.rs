//! The ingest of accident years 2005–2011 from SAS files (built from the real CSV exports with
//! ReadStat's `readstat`, laid out as NHTSA distributes them and as flat `gvYYYY` files, mixed
//! with CSV and Parquet years) gives the same occupants, ledger and quarantine as the ingest of
//! the CSV exports: same rows, same weights; the statistics stage then gives the same field
//! MAIS tables, CPTs and case weights. The SAS missing codes reach `occupants.*_missing`;
//! from CSV they are `indistinct`. A corrupt SAS file stops the run with an error naming it.

use crate::common;
use crate::common::columns;

use fsm::cds::sas::fixture;
use fsm::cds::sas::missing::OCCUPANT_MISSING;
use fsm::cds::{self, IngestTables, SubsetSettings};
use indicatif::ProgressBar;
use polars::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

const YEARS: [u16; 7] = [2005, 2006, 2007, 2008, 2009, 2010, 2011];
const TABLES: [&str; 3] = ["gv", "ve", "oa"];

fn readstat() -> Option<PathBuf> {
    if let Some(t) = fixture::readstat_tool() {
        return Some(t);
    }
    if std::env::var("FSM_REQUIRE_REAL_DATA").as_deref() == Ok("1") {
        panic!("FSM_REQUIRE_REAL_DATA=1 but the `readstat` tool is not installed (apt-get install readstat)");
    }
    common::skipped("`readstat` not installed (apt-get install readstat)");
    None
}

/// Where each year's tables go: `{t}` is the table, `{T}` the same in upper case.
fn layout(year: u16) -> &'static str {
    match year {
        2005 => "CDS2005/Unformatted/{T}.SAS7BDAT", // NHTSA per-year folder, upper case
        2006 => "{t}2006.sas7bdat",                 // flat
        2007 => "2007/{t}.xpt",                     // per-year folder, transport files
        2008 => "{T}2008.SAS7BDAT",
        2009 => "NASS CDS 2009/{t}2009.sas7bdat",
        2010 => "{t}2010.XPT",
        _ => "{t}2011.sas7bdat",
    }
}

fn place(root: &Path, year: u16, table: &str) -> PathBuf {
    let rel = layout(year)
        .replace("{t}", table)
        .replace("{T}", &table.to_ascii_uppercase());
    let p = root.join(rel);
    std::fs::create_dir_all(p.parent().unwrap()).unwrap();
    p
}

struct Fixture {
    _dir: tempfile::TempDir,
    sas: PathBuf,
    mixed: PathBuf,
}

/// The SAS folder of 2005–2011, and a mixed folder (2005 SAS, 2006 CSV, 2007 Parquet, 2008
/// XPT), built once per test run.
fn fixture(data: &Path, tool: &Path) -> &'static Fixture {
    static F: OnceLock<Fixture> = OnceLock::new();
    F.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let sas = dir.path().join("sas");
        let mixed = dir.path().join("mixed");
        std::fs::create_dir_all(&mixed).unwrap();
        for year in YEARS {
            for t in TABLES {
                let csv = data.join(format!("{t}{year}.csv"));
                let df = fixture::read_export_csv(&csv).unwrap();
                let out = place(&sas, year, t);
                fixture::write_sas(tool, &df, &out, &[]).unwrap();
                match year {
                    2005 => {
                        let p = mixed
                            .join("2005")
                            .join(format!("{}.sas7bdat", t.to_uppercase()));
                        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
                        std::fs::copy(&out, p).unwrap();
                    }
                    2006 => {
                        std::os::unix::fs::symlink(&csv, mixed.join(format!("{t}2006.csv")))
                            .unwrap();
                    }
                    2007 => {
                        let mut df = df.clone();
                        let f =
                            std::fs::File::create(mixed.join(format!("{t}2007.parquet"))).unwrap();
                        ParquetWriter::new(f).finish(&mut df).unwrap();
                    }
                    2008 => {
                        fixture::write_sas(tool, &df, &mixed.join(format!("{t}2008.xpt")), &[])
                            .unwrap();
                    }
                    _ => {}
                }
            }
        }
        Fixture {
            _dir: dir,
            sas,
            mixed,
        }
    })
}

fn ingest(dir: &Path, years: &[u16]) -> IngestTables {
    cds::ingest(
        dir,
        years,
        &SubsetSettings::default(),
        &ProgressBar::hidden(),
    )
    .unwrap_or_else(|e| panic!("ingest of {}: {e}", dir.display()))
}

fn csv_tables(data: &Path) -> &'static IngestTables {
    static T: OnceLock<IngestTables> = OnceLock::new();
    T.get_or_init(|| ingest(data, &YEARS))
}

fn without(df: &DataFrame, drop: &[String]) -> DataFrame {
    df.drop_many(drop.iter().map(String::as_str))
}

fn missing_names() -> Vec<String> {
    OCCUPANT_MISSING
        .iter()
        .map(|(c, _)| format!("{c}_missing"))
        .collect()
}

fn sorted(df: DataFrame, by: &[&str]) -> DataFrame {
    df.sort(by.to_vec(), SortMultipleOptions::default())
        .unwrap()
}

fn years_of(df: &DataFrame, years: &[u16]) -> DataFrame {
    let y: Vec<i32> = years.iter().map(|&y| i32::from(y)).collect();
    df.clone()
        .lazy()
        .filter(col("year").is_in(lit(Series::new("y".into(), y)).implode(true), false))
        .collect()
        .unwrap()
}

/// Same occupants (all values, weights exactly), ledger (counts and weighted counts) and
/// quarantine (rows and reasons; a CSV line is the SAS record number + 1, the header).
fn assert_same_tables(csv: &IngestTables, other: &IngestTables, sas_years: &[u16], what: &str) {
    let m = missing_names();
    let a = without(&csv.occupants, &m);
    let b = without(&other.occupants, &m);
    assert!(a.height() > 1000, "{what}: {} occupants", a.height());
    assert_eq!(a.get_column_names(), b.get_column_names(), "{what}");
    assert!(a.equals_missing(&b), "{what}: occupants differ\n{a}\n{b}");

    // Missing values are the same cells; SAS years say why, CSV/Parquet years cannot.
    for name in &m {
        let x = csv.occupants.column(name).unwrap().str().unwrap();
        let y = other.occupants.column(name).unwrap().str().unwrap();
        let year = other.occupants.column("year").unwrap().i32().unwrap();
        for i in 0..x.len() {
            assert_eq!(
                x.get(i).is_some(),
                y.get(i).is_some(),
                "{what}: {name} row {i}"
            );
            assert!(
                matches!(x.get(i), None | Some("indistinct") | Some("rejected")),
                "{name}"
            );
            // A value the ingest set unknown is `rejected` from any format.
            assert_eq!(
                x.get(i) == Some("rejected"),
                y.get(i) == Some("rejected"),
                "{what}: {name} row {i}"
            );
            let sas = year.get(i).is_some_and(|v| sas_years.contains(&(v as u16)));
            if let Some(v) = y.get(i).filter(|v| *v != "rejected") {
                assert_eq!(v == "indistinct", !sas, "{what}: {name} row {i}: {v}");
            }
        }
    }

    // Line rows exist for text files only.
    let key = ["table", "year", "outcome", "rule", "column"];
    let rows_only = |l: &DataFrame| {
        l.clone()
            .lazy()
            .filter(
                col("outcome")
                    .neq(lit("lines"))
                    .and(col("outcome").neq(lit("line"))),
            )
            .collect()
            .unwrap()
    };
    let la = sorted(without(&rows_only(&csv.ledger), &["file".into()]), &key);
    let lb = sorted(without(&rows_only(&other.ledger), &["file".into()]), &key);
    assert!(la.equals_missing(&lb), "{what}: ledger differs\n{la}\n{lb}");

    let qkey = [
        "table", "year", "psu", "caseno", "vehno", "occno", "action", "column", "reason",
    ];
    let qa = sorted(csv.quarantine.clone(), &qkey);
    let qb = sorted(other.quarantine.clone(), &qkey);
    let drop: Vec<String> = ["file", "line", "value"].map(String::from).into();
    assert!(
        without(&qa, &drop).equals_missing(&without(&qb, &drop)),
        "{what}: quarantine differs\n{qa}\n{qb}"
    );
    let (la, lb) = (
        qa.column("line").unwrap().i64().unwrap(),
        qb.column("line").unwrap().i64().unwrap(),
    );
    let year = qb.column("year").unwrap().i32().unwrap();
    for i in 0..la.len() {
        if year.get(i).is_some_and(|v| sas_years.contains(&(v as u16))) {
            assert_eq!(
                la.get(i),
                lb.get(i).map(|l| l + 1),
                "{what}: quarantine row {i}"
            );
        }
    }
}

#[test]
fn sas_inputs_give_the_csv_tables_2005_2011() {
    let (Some(data), Some(tool)) = (common::real_data_dir(), readstat()) else {
        return;
    };
    let f = fixture(&data, &tool);
    let files = cds::input_files(&f.sas, &YEARS).unwrap();
    assert_eq!(files.len(), 21);
    assert!(files
        .iter()
        .all(|p| fsm::cds::sas::SasFormat::of(p).is_some()));
    let sas = ingest(&f.sas, &YEARS);
    let csv = csv_tables(&data);
    assert_same_tables(csv, &sas, &YEARS, "SAS 2005-2011");

    // The statistics stage on either occupant table: same field MAIS tables, CPTs and weights.
    let stats = |occ: &DataFrame| common::stats_default(occ, &YEARS);
    let (a, b) = (stats(&csv.occupants), stats(&sas.occupants));
    assert!(a.field_mais.height() > 0);
    assert!(
        a.field_mais.equals_missing(&b.field_mais),
        "field_mais differs\n{}\n{}",
        a.field_mais,
        b.field_mais
    );
    assert!(
        a.case_weights.equals_missing(&b.case_weights),
        "case_weights differ"
    );
    assert!(a.cpt.equals_missing(&b.cpt), "cpt differs");
}

#[test]
fn mixed_sas_csv_parquet_xpt_years_in_one_run() {
    let (Some(data), Some(tool)) = (common::real_data_dir(), readstat()) else {
        return;
    };
    let f = fixture(&data, &tool);
    let years = [2005, 2006, 2007, 2008];
    let mixed = ingest(&f.mixed, &years);
    let csv = csv_tables(&data);
    let csv = IngestTables {
        occupants: years_of(&csv.occupants, &years),
        ledger: years_of(&csv.ledger, &years),
        quarantine: years_of(&csv.quarantine, &years),
        empty_years: vec![],
    };
    assert_same_tables(&csv, &mixed, &[2005, 2008], "mixed 2005-2008");
}

#[test]
fn corrupt_sas_file_is_an_error_naming_it() {
    let (Some(data), Some(tool)) = (common::real_data_dir(), readstat()) else {
        return;
    };
    let f = fixture(&data, &tool);
    let dir = tempfile::tempdir().unwrap();
    for t in TABLES {
        let from = place(&f.sas, 2006, t);
        std::fs::copy(&from, dir.path().join(from.file_name().unwrap())).unwrap();
    }
    // Truncated to half: the header promises more rows than the file holds.
    let gv = dir.path().join("gv2006.sas7bdat");
    let bytes = std::fs::read(&gv).unwrap();
    std::fs::write(&gv, &bytes[..bytes.len() / 2]).unwrap();
    let e = cds::ingest(
        dir.path(),
        &[2006],
        &SubsetSettings::default(),
        &ProgressBar::hidden(),
    )
    .err()
    .expect("a truncated SAS file is an error")
    .to_string();
    assert!(e.contains("gv2006.sas7bdat"), "{e}");
    // Overwritten header: not a SAS7BDAT file at all.
    let mut bad = bytes.clone();
    bad[..64].fill(0x55);
    std::fs::write(&gv, &bad).unwrap();
    let e = cds::ingest(
        dir.path(),
        &[2006],
        &SubsetSettings::default(),
        &ProgressBar::hidden(),
    )
    .err()
    .expect("a corrupt SAS file is an error")
    .to_string();
    assert!(
        e.contains("gv2006.sas7bdat") && e.contains("not readable as a SAS7BDAT"),
        "{e}"
    );
}

#[test]
fn special_missing_codes_reach_the_occupants_table() {
    use fsm::cds::sas::fixture::Plant;
    use fsm::cds::sas::SasMissing;
    use std::collections::HashMap;
    let (Some(data), Some(tool)) = (common::real_data_dir(), readstat()) else {
        return;
    };
    let f = fixture(&data, &tool);
    let dir = tempfile::tempdir().unwrap();
    for t in ["gv", "ve"] {
        let from = place(&f.sas, 2006, t);
        std::fs::copy(&from, dir.path().join(from.file_name().unwrap())).unwrap();
    }
    // Every OA row with MAIS missing gets .U, .N or .A in turn.
    let oa = fixture::read_export_csv(&data.join("oa2006.csv")).unwrap();
    let ints = |c: &str| columns::i64s(&oa, c);
    let (psu, caseno, vehno, occno, mais) = (
        ints("PSU"),
        ints("CASENO"),
        ints("VEHNO"),
        ints("OCCNO"),
        ints("MAIS"),
    );
    let codes = [".U", ".N", ".A"].map(|c| SasMissing::parse(c).unwrap());
    let mut plants = Vec::new();
    let mut planted: HashMap<(i64, i64, i64, i64), SasMissing> = HashMap::new();
    for i in (0..oa.height()).filter(|&i| mais[i].is_none()) {
        let code = codes[plants.len() % 3];
        plants.push(Plant {
            column: "MAIS".into(),
            row: i,
            code,
        });
        if let (Some(a), Some(b), Some(c), Some(d)) = (psu[i], caseno[i], vehno[i], occno[i]) {
            planted.insert((a, b, c, d), code);
        }
    }
    fixture::write_sas(&tool, &oa, &dir.path().join("oa2006.sas7bdat"), &plants).unwrap();

    let check = |s: &SubsetSettings, a_means: &str| {
        let t = cds::ingest(dir.path(), &[2006], s, &ProgressBar::hidden()).unwrap();
        let o = &t.occupants;
        let key = |c: &str| o.column(c).unwrap().i32().unwrap().clone();
        let (p, c, v, n) = (key("psu"), key("caseno"), key("vehno"), key("occno"));
        let m = o.column("mais").unwrap().i32().unwrap();
        let why = o.column("mais_missing").unwrap().str().unwrap();
        let mut seen: HashMap<String, usize> = HashMap::new();
        for i in 0..o.height() {
            let k = (
                i64::from(p.get(i).unwrap()),
                i64::from(c.get(i).unwrap()),
                i64::from(v.get(i).unwrap()),
                i64::from(n.get(i).unwrap()),
            );
            match (m.get(i), why.get(i)) {
                (Some(_), None) => {}
                (None, Some(w)) => {
                    let want = match planted[&k].code().as_str() {
                        ".U" => "unknown",
                        ".N" => "not_collected",
                        _ => a_means,
                    };
                    assert_eq!(w, want, "occupant {k:?}");
                    *seen.entry(w.to_string()).or_default() += 1;
                }
                other => panic!("occupant {k:?}: {other:?}"),
            }
        }
        seen
    };
    let seen = check(&SubsetSettings::default(), "not_ais_compatible");
    for cat in ["unknown", "not_collected", "not_ais_compatible"] {
        assert!(seen.get(cat).copied().unwrap_or(0) > 0, "{cat}: {seen:?}");
    }
    // The table is a setting: a table that calls MAIS .A unknown.
    let table = dir.path().join("missing.toml");
    std::fs::write(
        &table,
        "[default]\n\".U\" = \"unknown\"\n\".N\" = \"not_collected\"\n\n[variables.MAIS]\nformat = \"AIS\"\ntags = [{ tag = \".A\", category = \"unknown\", label = \"NOT AIS98-COMPATIBLE\" }]\n",
    )
    .unwrap();
    let s = SubsetSettings {
        sas_missing_file: Some(table),
        ..SubsetSettings::default()
    };
    let seen = check(&s, "unknown");
    assert!(!seen.contains_key("not_ais_compatible"), "{seen:?}");
}
