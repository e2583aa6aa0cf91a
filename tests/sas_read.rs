//! SAS7BDAT and XPT files built from the real CSV exports (ReadStat's `readstat` converts a
//! `.dta` written from the CSV) read back to the same values, with planted SAS special missing
//! values decoded. Skips with a notice where the data or `readstat` is absent, except under
//! `FSM_REQUIRE_REAL_DATA=1`.

use crate::common;

use fsm::cds::sas::fixture::{self, Plant};
use fsm::cds::sas::{missing_column, read_sas, SasMissing};
use polars::prelude::*;
use std::path::{Path, PathBuf};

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

fn names(df: &DataFrame) -> Vec<String> {
    df.get_column_names()
        .iter()
        .map(|s| s.to_string())
        .collect()
}

/// Every column of the CSV equals the SAS column: numbers as f64 (same nulls), text with
/// trailing blanks trimmed (SAS pads text with blanks).
fn assert_same(csv: &DataFrame, sas: &DataFrame, what: &str) {
    assert_eq!(csv.height(), sas.height(), "{what}: rows");
    for name in names(csv) {
        let a = csv.column(&name).unwrap();
        let b = sas.column(&name).unwrap();
        if a.dtype().is_primitive_numeric() {
            let a = a.cast(&DataType::Float64).unwrap();
            let (a, b) = (a.f64().unwrap(), b.f64().unwrap());
            for (i, (x, y)) in a.iter().zip(b.iter()).enumerate() {
                assert_eq!(x, y, "{what}: {name} row {i}");
            }
        } else {
            let (a, b) = (a.str().unwrap(), b.str().unwrap());
            for (i, (x, y)) in a.iter().zip(b.iter()).enumerate() {
                let x = x.map(|s| s.trim_end()).filter(|s| !s.is_empty());
                assert_eq!(x, y, "{what}: {name} row {i}");
            }
        }
    }
}

fn roundtrip(tool: &Path, dir: &Path, csv_path: &Path, ext: &str) {
    let csv = fixture::read_export_csv(csv_path).unwrap();
    let stem = csv_path
        .file_stem()
        .unwrap()
        .to_str()
        .unwrap()
        .to_ascii_uppercase();
    let out = dir.join(format!("{stem}.{ext}"));
    fixture::write_sas(tool, &csv, &out, &[]).unwrap();
    let cols = names(&csv);
    let refs: Vec<&str> = cols.iter().map(String::as_str).collect();
    let sas = read_sas(&out, &refs, "__line").unwrap();
    assert_same(&csv, &sas, &out.display().to_string());
    let line = sas.column("__line").unwrap().i64().unwrap();
    assert_eq!(line.get(0), Some(1));
    assert_eq!(line.get(sas.height() - 1), Some(sas.height() as i64));
    // A numeric column's nulls are all SAS system missing here (the CSV cannot tell more).
    let mais = sas
        .column("MAIS")
        .ok()
        .or(sas.column("RATWGT").ok())
        .unwrap();
    let name = mais.name().to_string();
    let codes = sas
        .column(&missing_column(&name))
        .unwrap()
        .str()
        .unwrap()
        .clone();
    assert_eq!(
        codes.len() - codes.null_count(),
        mais.null_count(),
        "{name}"
    );
    assert!(codes.iter().flatten().all(|c| c == "."), "{name}");
}

#[test]
fn sas7bdat_and_xpt_read_back_the_csv_values() {
    let (Some(data), Some(tool)) = (common::real_data_dir(), readstat()) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    for table in ["gv2005", "ve2005", "oa2011"] {
        for ext in ["sas7bdat", "xpt"] {
            roundtrip(&tool, dir.path(), &data.join(format!("{table}.csv")), ext);
        }
    }
}

#[test]
fn special_missing_values_are_decoded() {
    let (Some(data), Some(tool)) = (common::real_data_dir(), readstat()) else {
        return;
    };
    let csv = fixture::read_export_csv(&data.join("oa2009.csv")).unwrap();
    let mais = csv.column("MAIS").unwrap();
    let na: Vec<usize> = (0..csv.height())
        .filter(|&i| mais.get(i).map(|v| v.is_null()).unwrap_or(false))
        .take(30)
        .collect();
    assert_eq!(na.len(), 30, "oa2009 has MAIS NA rows to plant codes in");
    let code = |s: &str| SasMissing::parse(s).unwrap();
    let mut plants: Vec<Plant> = na
        .iter()
        .enumerate()
        .map(|(k, &row)| Plant {
            column: "MAIS".into(),
            row,
            code: code([".U", ".N", ".A"][k % 3]),
        })
        .collect();
    plants.push(Plant {
        column: "HEIGHT".into(),
        row: 0,
        code: code(".U"),
    });
    let dir = tempfile::tempdir().unwrap();
    for ext in ["sas7bdat", "xpt"] {
        let out = dir.path().join(format!("oa2009.{ext}"));
        fixture::write_sas(&tool, &csv, &out, &plants).unwrap();
        let sas = read_sas(&out, &["MAIS", "HEIGHT", "RATWGT"], "__line").unwrap();
        let got = sas.column("MAIS__missing").unwrap().str().unwrap().clone();
        let value = sas.column("MAIS").unwrap();
        for p in plants.iter().filter(|p| p.column == "MAIS") {
            assert_eq!(
                got.get(p.row),
                Some(p.code.code().as_str()),
                "{ext} row {}",
                p.row
            );
        }
        // Every other null is system missing; every value has no code.
        for i in 0..sas.height() {
            let planted = plants.iter().any(|p| p.column == "MAIS" && p.row == i);
            match (value.get(i).unwrap().is_null(), got.get(i)) {
                (false, None) => {}
                (true, Some(c)) if planted || c == "." => {}
                other => panic!("{ext} row {i}: {other:?}"),
            }
        }
        let h = sas
            .column("HEIGHT__missing")
            .unwrap()
            .str()
            .unwrap()
            .clone();
        assert_eq!(h.get(0), Some(".U"), "{ext}");
        // Weights are untouched.
        let w = sas.column("RATWGT").unwrap().f64().unwrap().clone();
        let w0 = csv
            .column("RATWGT")
            .unwrap()
            .cast(&DataType::Float64)
            .unwrap();
        assert!(w.equal_missing(w0.f64().unwrap()).all(), "{ext}");
    }
}

#[test]
fn missing_code_table_matches_the_nass_format_catalogue() {
    let Some(data) = common::real_data_dir() else {
        return;
    };
    let text = std::fs::read_to_string(data.join("codebook-2015.csv")).unwrap();
    let mut labels = std::collections::HashSet::new();
    for line in text.lines().skip(1) {
        // format,code,label — labels may be quoted and hold commas.
        let mut parts = line.splitn(3, ',');
        let (Some(f), Some(c), Some(l)) = (parts.next(), parts.next(), parts.next()) else {
            continue;
        };
        labels.insert((
            f.to_string(),
            c.to_string(),
            l.trim_matches('"').to_string(),
        ));
    }
    let table = fsm::cds::sas::MissingTable::embedded();
    let mut n = 0;
    for (var, v) in table.variables() {
        for c in &v.codes {
            let key = (v.format.clone(), c.code.code(), c.label.clone());
            assert!(
                labels.contains(&key),
                "{var}: {key:?} is not in codebook-2015.csv"
            );
            n += 1;
        }
    }
    assert!(n >= 20, "{n} entries checked");
}
