//! The data dictionary (`src/dictionary/columns.toml`) is the one source of the column tables in
//! the documentation (`docs/data-dictionary.md`) and of every Parquet output's column metadata:
//! the documented blocks equal it, and a whole run writes every table documented, in the
//! documented types, without ±inf, NaN or unsigned columns, its metadata equal to the
//! dictionary's entries.

use crate::common;

use fsm::dictionary::{self, Dictionary};
use polars::prelude::*;

/// Every column table of the documentation (README and `docs/`) is generated from the
/// dictionary, and every documented table has one; `FSM_BLESS=1` rewrites the blocks.
#[test]
fn documented_tables_are_the_dictionary() {
    let d = dictionary::dictionary().expect("the embedded dictionary parses");
    let mut documented = std::collections::BTreeSet::new();
    let mut drifted = Vec::new();
    for path in common::markdown_docs() {
        let text = std::fs::read_to_string(&path).unwrap();
        let (blessed, missing, unknown) = dictionary::bless_doc(d, &text);
        assert!(
            unknown.is_empty(),
            "{}: blocks of undocumented tables: {unknown:?}",
            path.display()
        );
        documented.extend(
            d.tables
                .iter()
                .map(|t| t.file.clone())
                .filter(|f| !missing.contains(f)),
        );
        if blessed != text {
            if std::env::var("FSM_BLESS").as_deref() == Ok("1") {
                std::fs::write(&path, &blessed).unwrap();
                eprintln!("rewrote the dictionary blocks of {}", path.display());
            } else {
                drifted.push(path.display().to_string());
            }
        }
    }
    let undocumented: Vec<&str> = d
        .tables
        .iter()
        .map(|t| t.file.as_str())
        .filter(|f| !documented.contains(*f))
        .collect();
    assert!(
        undocumented.is_empty(),
        "{} has no dictionary block for {undocumented:?}",
        dictionary::DOC_PATH
    );
    assert!(
        drifted.is_empty(),
        "the data-dictionary tables of {drifted:?} differ from {} (run the test with FSM_BLESS=1 to rewrite them)",
        dictionary::SOURCE_PATH
    );
}

#[test]
fn a_block_that_drifts_from_the_source_is_found() {
    let d = Dictionary::parse(
        "schema_version = 1\n[[table]]\nfile = \"t.parquet\"\nstage = \"x\"\ndescription = \"d\"\n\
         columns = [[\"a\", \"int64\", \"km/h\", \"the a | b\"]]\n",
    )
    .unwrap();
    let good = format!(
        "x\n<!-- dictionary: t.parquet -->\n{}<!-- /dictionary -->\ny\n",
        dictionary::doc_block(&d.tables[0])
    );
    assert!(
        good.contains("| `a` | int64 | km/h | the a \\| b |"),
        "{good}"
    );
    assert_eq!(dictionary::bless_doc(&d, &good).0, good);
    let drifted = good.replace("km/h", "m/s");
    assert_eq!(dictionary::bless_doc(&d, &drifted).0, good);
    let (_, missing, _) = dictionary::bless_doc(&d, "no blocks");
    assert_eq!(missing, vec!["t.parquet".to_string()]);
}

/// Every Parquet output of a run (scenarios included) against the dictionary.
#[test]
fn every_output_is_documented_typed_and_described() {
    let tmp = tempfile::tempdir().unwrap();
    // A fit year (2009) and a check year (2010) of the shipped calibration's split, so that
    // `fsm curves` has both samples to judge.
    fsm::cds::synthesize_sample(
        &tmp.path().join("raw"),
        &[2009, 2010],
        &fsm::cds::SynthSettings {
            cases_per_year: 500,
            seed: 11,
            targets: None,
        },
    )
    .unwrap();
    let pipeline = common::small_pipeline(tmp.path(), 500);
    let text = std::fs::read_to_string(&pipeline).unwrap();
    let text = text.replace("2005-2006", "2009-2010")
        + "\n[validation]\nfit_years = \"2005-2009\"\ncheck_years = \"2010-2011\"\n";
    std::fs::write(&pipeline, text).unwrap();
    let out = tmp.path().join("out");
    // The run, then the after-run commands that write tables of their own.
    for command in [
        &["run", "--quiet"][..],
        &["loyo", "--quiet"],
        &["curves", "--quiet"],
        &["approx-check", "--quiet"],
        &[
            "optimise",
            "--quiet",
            "--vary",
            "ltv_stiffness=0.8..1.2",
            "--grid",
            "3",
        ],
    ] {
        let status = std::process::Command::new(env!("CARGO_BIN_EXE_fsm"))
            .args(command)
            .arg(&pipeline)
            .status()
            .unwrap();
        assert!(status.success(), "fsm {command:?}");
    }
    let d = dictionary::dictionary().unwrap();
    let mut seen = std::collections::BTreeSet::new();
    let mut problems = Vec::new();
    for rel in common::files_under(&out) {
        if !rel.ends_with(".parquet") || rel.contains("/.") || rel.starts_with('.') {
            continue;
        }
        let path = out.join(&rel);
        let Some(doc) = d.table(&rel) else {
            problems.push(format!("{rel}: not in the dictionary"));
            continue;
        };
        seen.insert(doc.file.clone());
        let df = fsm::table::read_parquet(&path).unwrap();
        let meta: std::collections::HashMap<String, String> = fsm::table::parquet_metadata(&path)
            .unwrap()
            .into_iter()
            .collect();
        assert_eq!(meta.get("fsm:table"), Some(&doc.file), "{rel}");
        assert_eq!(meta.get("fsm:description"), Some(&doc.description), "{rel}");
        for c in df.columns() {
            let name = c.name().as_str();
            let Some(cd) = doc.column(name) else {
                problems.push(format!("{rel}: column `{name}` is not documented"));
                continue;
            };
            if !cd.dtype.matches(c.dtype()) {
                problems.push(format!(
                    "{rel}: `{name}` is {} but documented {}",
                    c.dtype(),
                    cd.dtype.name()
                ));
            }
            if c.dtype().is_unsigned_integer() {
                problems.push(format!("{rel}: `{name}` is unsigned"));
            }
            if c.dtype().is_float() {
                let bad = c
                    .f64()
                    .unwrap()
                    .iter()
                    .flatten()
                    .filter(|x| !x.is_finite())
                    .count();
                if bad > 0 {
                    problems.push(format!("{rel}: `{name}` has {bad} non-finite values"));
                }
            }
            let key = dictionary::column_key(name);
            if meta.get(&key) != Some(&dictionary::column_json(cd)) {
                problems.push(format!("{rel}: metadata {key} differs from the dictionary"));
            }
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
    // the run and `fsm loyo` / `fsm curves` / `fsm approx-check` / `fsm optimise` write every documented table but
    // `fsm converge`'s
    let unseen: Vec<&str> = d
        .tables
        .iter()
        .map(|t| t.file.as_str())
        .filter(|f| !seen.contains(*f) && *f != "convergence.parquet")
        .collect();
    assert!(
        unseen.is_empty(),
        "documented but not written by a run: {unseen:?}"
    );
    // the join key has one type everywhere
    let ids: Vec<DataType> = [
        "case_weights.parquet",
        "harm_vectors.parquet",
        "case_bands.parquet",
    ]
    .iter()
    .map(|f| {
        fsm::table::read_parquet(out.join(f))
            .unwrap()
            .column("case_id")
            .unwrap()
            .dtype()
            .clone()
    })
    .collect();
    assert!(ids.iter().all(|t| *t == DataType::Int64), "{ids:?}");
}
