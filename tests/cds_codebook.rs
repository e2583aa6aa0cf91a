//! The codebook module against NHTSA's 2015 SAS format catalogue (`codebook-2015.csv` beside
//! the real data) and against the codes that occur in the 2004–2011 tables.

use crate::common;

use fsm::cds::codebook::*;
use std::collections::{BTreeMap, BTreeSet};

/// format → numeric codes (SAS special missing values like `.U` and ranges are skipped).
fn formats(dir: &std::path::Path) -> BTreeMap<String, BTreeSet<String>> {
    let text = std::fs::read_to_string(dir.join("codebook-2015.csv")).unwrap();
    let mut out: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for line in text.lines().skip(1) {
        let mut it = line.splitn(3, ',');
        let (Some(f), Some(code)) = (it.next(), it.next()) else {
            continue;
        };
        if code.starts_with('.') || code.contains(" - ") {
            continue;
        }
        out.entry(f.to_string())
            .or_default()
            .insert(code.trim().to_string());
    }
    out
}

fn ints(set: &BTreeSet<String>) -> BTreeSet<i32> {
    set.iter().filter_map(|c| c.parse().ok()).collect()
}

#[test]
fn code_sets_exist_in_the_2015_formats_and_formats_decode() {
    let Some(dir) = common::real_data_dir() else {
        return;
    };
    let f = formats(&dir);
    let body = ints(&f["BODYTYPE"]);
    for c in BODYTYPE_CAR.iter().chain(BODYTYPE_LTV) {
        assert!(body.contains(c), "BODYTYPE {c} not in the format");
    }
    assert!(body.contains(&BODYTYPE_NOT_APPLICABLE));
    assert_eq!(ints(&f["MANUSE"]), MANUSE_CODES.iter().copied().collect());
    assert_eq!(
        ints(&f["BAGAVAIL"]),
        BAGAVAIL_CODES.iter().copied().collect()
    );
    assert_eq!(ints(&f["AIS"]), MAIS_CODES.iter().copied().collect());
    assert_eq!(ints(&f["SEX"]), SEX_CODES.iter().copied().collect());
    assert_eq!(ints(&f["DVEST"]), DVEST_CODES.iter().copied().collect());
    let seat = ints(&f["SEATPOS"]);
    assert!(seat.contains(&SEATPOS_FRONT_LEFT) && seat.contains(&SEATPOS_FRONT_RIGHT));
    for c in ints(&f["DOF"]) {
        assert!(ClockDirection::decode(Some(c)).is_ok(), "DOF {c}");
    }
    for c in ints(&f["OBJCONT"]) {
        assert!(ObjectContacted::decode(Some(c)).is_ok(), "OBJCONT {c}");
    }
    for c in ints(&f["DVEST"]) {
        assert!(DvEstimate::decode(Some(c)).is_ok(), "DVEST {c}");
    }
    for c in &f["$GAD"] {
        assert!(DamageArea::decode(Some(c)).is_ok(), "GAD {c}");
    }
    // Labels say what the enums claim.
    let labels: BTreeMap<(String, String), String> =
        std::fs::read_to_string(dir.join("codebook-2015.csv"))
            .unwrap()
            .lines()
            .skip(1)
            .filter_map(|l| {
                let mut it = l.splitn(3, ',');
                Some((
                    (it.next()?.to_string(), it.next()?.to_string()),
                    it.next()?.to_string(),
                ))
            })
            .collect();
    assert_eq!(labels[&("$GAD".into(), "F".into())], "FRONT");
    assert!(labels[&("AIS".into(), "7".into())].contains("UNK SEV"));
    assert!(labels[&("DVEST".into(), "0".into())].contains("DELTA V CODED"));
    assert!(labels[&("HEIGHT".into(), "220".into())].contains("219.5"));
    assert!(labels[&("SEATPOS".into(), "11".into())].contains("FRONT LEFT"));
    assert!(labels[&("SEATPOS".into(), "13".into())].contains("FRONT RIGHT"));
}

#[test]
fn every_code_in_the_2004_2011_tables_decodes() {
    let Some(dir) = common::real_data_dir() else {
        return;
    };
    use polars::prelude::*;
    for y in 2004..=2011 {
        let read = |t: &str, cols: &[&str]| {
            CsvReadOptions::default()
                .with_has_header(true)
                .with_infer_schema_length(Some(0))
                .with_columns(Some(cols.iter().map(|c| PlSmallStr::from(*c)).collect()))
                .try_into_reader_with_file_path(Some(dir.join(format!("{t}{y}.csv"))))
                .unwrap()
                .finish()
                .unwrap()
        };
        let distinct = |df: &DataFrame, c: &str| -> BTreeSet<Option<String>> {
            df.column(c)
                .unwrap()
                .str()
                .unwrap()
                .iter()
                .map(|v| {
                    v.filter(|s| *s != "NA" && !s.is_empty())
                        .map(str::to_string)
                })
                .collect()
        };
        let num = |v: &Option<String>| v.as_ref().map(|s| s.parse::<i32>().unwrap());
        let oa = read("oa", &["MANUSE", "BAGAVAIL", "MAIS", "SEX"]);
        for v in distinct(&oa, "MANUSE") {
            assert!(
                BeltUse::decode(num(&v), MANUSE_BELTED, MANUSE_UNBELTED).is_ok(),
                "{y} MANUSE {v:?}"
            );
        }
        for v in distinct(&oa, "BAGAVAIL") {
            assert!(
                BagAvailability::decode(num(&v), BAGAVAIL_AVAILABLE, BAGAVAIL_UNAVAILABLE).is_ok()
            );
        }
        for v in distinct(&oa, "MAIS") {
            assert!(Mais::decode(num(&v)).is_ok(), "{y} MAIS {v:?}");
        }
        for v in distinct(&oa, "SEX") {
            assert!(Sex::decode(num(&v)).is_ok(), "{y} SEX {v:?}");
        }
        let ve = read("ve", &["GAD1", "DOF1", "OBJCONT1"]);
        for v in distinct(&ve, "GAD1") {
            assert!(DamageArea::decode(v.as_deref()).is_ok(), "{y} GAD1 {v:?}");
        }
        for v in distinct(&ve, "DOF1") {
            assert!(ClockDirection::decode(num(&v)).is_ok(), "{y} DOF1 {v:?}");
        }
        for v in distinct(&ve, "OBJCONT1") {
            assert!(
                ObjectContacted::decode(num(&v)).is_ok(),
                "{y} OBJCONT1 {v:?}"
            );
        }
        let gv = read("gv", &["DVEST"]);
        for v in distinct(&gv, "DVEST") {
            assert!(DvEstimate::decode(num(&v)).is_ok(), "{y} DVEST {v:?}");
        }
    }
}
