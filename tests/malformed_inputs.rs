//! Property tests on malformed input: generated CSV tables and pipeline TOML, valid ones
//! mutated at random. Whatever the bytes, the readers never panic; an error names the file; an
//! accepted CSV accounts for every physical line; an accepted ingest balances its ledger.

use fsm::cds::read::{CsvReader, RawReader};
use fsm::cds::{self, SubsetSettings};
use fsm::pipeline::Pipeline;
use indicatif::ProgressBar;
use proptest::prelude::*;
use std::path::Path;

const OA_HEADER: &str = "\"\",\"PSU\",\"CASENO\",\"VEHNO\",\"OCCNO\",\"SEATPOS\",\"AGE\",\"SEX\",\"HEIGHT\",\"MANUSE\",\"BAGAVAIL\",\"MAIS\",\"RATWGT\"";
const OA_COLUMNS: [&str; 12] = [
    "PSU", "CASENO", "VEHNO", "OCCNO", "SEATPOS", "AGE", "SEX", "HEIGHT", "MANUSE", "BAGAVAIL",
    "MAIS", "RATWGT",
];

/// A value as the exports write them: a number, `NA`, a quoted code, sometimes odd.
fn field() -> impl Strategy<Value = String> {
    prop_oneof![
        4 => (0i32..200).prop_map(|v| v.to_string()),
        1 => Just("NA".to_string()),
        1 => (0.0f64..1e4).prop_map(|v| format!("{v:.3}")),
        1 => "[a-z ]{0,4}".prop_map(|s| format!("\"{s}\"")),
        1 => Just("\"a,b\"".to_string()),
        1 => Just("\"two\nlines\"".to_string()),
        1 => Just(String::new()),
    ]
}

fn oa_csv() -> impl Strategy<Value = String> {
    prop::collection::vec(prop::collection::vec(field(), 12), 0..8).prop_map(|rows| {
        let mut s = format!("{OA_HEADER}\n");
        for (i, r) in rows.iter().enumerate() {
            s.push_str(&format!("\"{}\",{}\n", i + 1, r.join(",")));
        }
        s
    })
}

#[derive(Debug, Clone)]
enum Mutation {
    Insert(usize, Vec<u8>),
    Delete(usize, usize),
    Truncate(usize),
    DuplicateLine(usize),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    let bytes = prop::collection::vec(
        prop_oneof![
            Just(b'"'),
            Just(b','),
            Just(b'\n'),
            Just(b'\r'),
            Just(0xFFu8),
            Just(b' '),
            b'0'..=b'9',
            b'A'..=b'z',
        ],
        1..4,
    );
    prop_oneof![
        (any::<usize>(), bytes).prop_map(|(at, b)| Mutation::Insert(at, b)),
        (any::<usize>(), 1usize..6).prop_map(|(at, n)| Mutation::Delete(at, n)),
        any::<usize>().prop_map(Mutation::Truncate),
        any::<usize>().prop_map(Mutation::DuplicateLine),
    ]
}

fn mutate(mut b: Vec<u8>, ms: &[Mutation]) -> Vec<u8> {
    for m in ms {
        let n = b.len().max(1);
        match m {
            Mutation::Insert(at, x) => {
                let at = at % (b.len() + 1);
                b.splice(at..at, x.iter().copied());
            }
            Mutation::Delete(at, k) => {
                let at = at % n;
                let end = (at + k).min(b.len());
                if at < end {
                    b.drain(at..end);
                }
            }
            Mutation::Truncate(at) => b.truncate(at % n),
            Mutation::DuplicateLine(k) => {
                let lines: Vec<Vec<u8>> = b.split(|c| *c == b'\n').map(|l| l.to_vec()).collect();
                let k = k % lines.len().max(1);
                let mut out = Vec::new();
                for (i, l) in lines.iter().enumerate() {
                    if i > 0 {
                        out.push(b'\n');
                    }
                    out.extend(l);
                    if i == k {
                        out.push(b'\n');
                        out.extend(l);
                    }
                }
                b = out;
            }
        }
    }
    b
}

fn physical_lines(b: &[u8]) -> u64 {
    b.iter().filter(|c| **c == b'\n').count() as u64
        + u64::from(b.last().is_some_and(|c| *c != b'\n'))
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, ..ProptestConfig::default() })]

    /// The CSV reader on mutated tables: no panic; an error names the file; an accepted file
    /// has one row per record and every physical line accounted for.
    #[test]
    fn csv_reader_never_panics_and_accounts_for_every_line(
        csv in oa_csv(),
        ms in prop::collection::vec(mutation(), 0..4),
    ) {
        let d = tempfile::tempdir().unwrap();
        let path = d.path().join("oa2005.csv");
        let bytes = mutate(csv.into_bytes(), &ms);
        std::fs::write(&path, &bytes).unwrap();
        match CsvReader.read_table(&path, &OA_COLUMNS) {
            Ok(t) => {
                let l = t.lines.expect("a CSV has line counts");
                prop_assert!(l.balances(), "{l:?}");
                prop_assert_eq!(l.physical, physical_lines(&bytes));
                prop_assert_eq!(l.records as usize, t.frame.height());
                let first: Vec<i64> = t.frame.column("__line").unwrap().i64().unwrap()
                    .iter().map(|v| v.unwrap()).collect();
                prop_assert!(first.windows(2).all(|w| w[0] < w[1]), "{first:?}");
                prop_assert!(first.iter().all(|&x| x >= 2 && x as u64 <= l.physical));
                // Lines counted as blank really are: no record is dropped as padding.
                let lines: Vec<&[u8]> = bytes.split(|c| *c == b'\n').collect();
                let trailing = lines
                    .iter()
                    .rev()
                    .skip(usize::from(bytes.last() == Some(&b'\n')))
                    .take(l.blank as usize);
                for line in trailing {
                    prop_assert!(line.iter().all(|c| c.is_ascii_whitespace()), "{line:?}");
                }
            }
            Err(e) => prop_assert!(e.to_string().contains("oa2005.csv"), "{e}"),
        }
    }

    /// The whole ingest on a mutated OA table of a valid sample: no panic; an error names a
    /// file; an accepted ingest balances its ledger.
    #[test]
    fn ingest_of_a_mutated_table_errs_with_the_file_or_balances(
        which in 0usize..3,
        ms in prop::collection::vec(mutation(), 1..4),
    ) {
        let d = tempfile::tempdir().unwrap();
        let base = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/bad_inputs/base/raw");
        let names = ["gv2005.csv", "ve2005.csv", "oa2005.csv"];
        for n in names {
            std::fs::copy(base.join(n), d.path().join(n)).unwrap();
        }
        let target = d.path().join(names[which]);
        let bytes = mutate(std::fs::read(&target).unwrap(), &ms);
        std::fs::write(&target, bytes).unwrap();
        let r = cds::ingest(d.path(), &[2005], &SubsetSettings::default(), &ProgressBar::hidden());
        match r {
            Ok(t) => cds::ledger::check_balance(&t.ledger).unwrap(),
            Err(e) => {
                let m = e.to_string();
                prop_assert!(names.iter().any(|n| m.contains(n)), "{m}");
            }
        }
    }
}

/// A TOML value of any type (and some that look like what a key wants).
fn value() -> impl Strategy<Value = String> {
    let leaf = prop_oneof![
        (-5i64..3000).prop_map(|v| v.to_string()),
        (-1e7f64..1e7).prop_map(|v| format!("{v:?}")),
        "[a-z0-9 ,-]{0,10}".prop_map(|s| format!("\"{s}\"")),
        Just("\"2005-2011\"".to_string()),
        Just("true".to_string()),
        Just("nan".to_string()),
        Just("inf".to_string()),
        Just("2005.5".to_string()),
    ];
    leaf.prop_recursive(2, 8, 4, |inner| {
        prop_oneof![
            prop::collection::vec(inner.clone(), 0..4).prop_map(|v| format!("[{}]", v.join(", "))),
            prop::collection::vec(("[a-z_]{1,8}", inner), 0..3).prop_map(|kv| {
                let body: Vec<String> = kv.iter().map(|(k, v)| format!("{k} = {v}")).collect();
                format!("{{ {} }}", body.join(", "))
            }),
        ]
    })
}

const SECTIONS: [&str; 9] = [
    "",
    "input",
    "subset",
    "stats",
    "vehicle",
    "harm",
    "harm.weights",
    "grid",
    "occupant",
];
const KEYS: [&str; 16] = [
    "name",
    "years",
    "raw",
    "allow_empty_years",
    "modes",
    "car_body_types",
    "frontal_clock",
    "min_age",
    "barrier_speeds_kph",
    "ltv_stiffness",
    "belt_rate",
    "n_speeds",
    "confidence",
    "scenarios",
    "base",
    "output",
];

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, ..ProptestConfig::default() })]

    /// Pipeline files of random keys and values, and valid ones mutated at random: loading
    /// never panics, and an error names the file.
    #[test]
    fn pipeline_loading_never_panics_and_names_the_file(
        entries in prop::collection::vec(
            (0usize..SECTIONS.len(), prop_oneof![
                4 => (0usize..KEYS.len()).prop_map(|k| KEYS[k].to_string()),
                1 => "[a-z_]{1,12}",
            ], value()),
            0..8,
        ),
        ms in prop::collection::vec(mutation(), 0..3),
        valid_head in any::<bool>(),
    ) {
        let mut text = if valid_head {
            "name = \"p\"\nyears = \"2005\"\n".to_string()
        } else {
            String::new()
        };
        let mut by: Vec<(usize, String)> = entries
            .iter()
            .map(|(s, k, v)| (*s, format!("{k} = {v}\n")))
            .collect();
        by.sort_by_key(|e| e.0);
        let mut current = usize::MAX;
        for (s, line) in by {
            if s != current && s != 0 {
                text.push_str(&format!("[{}]\n", SECTIONS[s]));
            }
            current = s;
            text.push_str(&line);
        }
        let bytes = mutate(text.into_bytes(), &ms);
        let d = tempfile::tempdir().unwrap();
        let path = d.path().join("gen.toml");
        std::fs::write(&path, &bytes).unwrap();
        if let Err(e) = Pipeline::load(&path) {
            prop_assert!(e.to_string().contains("gen.toml"), "{e}");
        }
    }
}
