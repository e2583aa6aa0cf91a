//! Identical inputs give identical bytes whatever the thread count: the small pipeline run with
//! one thread (RAYON_NUM_THREADS=1, POLARS_MAX_THREADS=1), with the default and with five gives
//! byte-identical Parquet tables and figures, and the same stage fingerprints and output hashes
//! in the manifests (the report aside: it shows each stage's run time).

use crate::common;

use std::path::Path;
use std::process::Command;

fn run(dir: &Path, out: &str, threads: Option<&str>) {
    let mut c = Command::new(env!("CARGO_BIN_EXE_fsm"));
    c.args(["run", "small.toml", "--out", out]).current_dir(dir);
    c.env_remove("RAYON_NUM_THREADS")
        .env_remove("POLARS_MAX_THREADS");
    // each run trains its occupant stage itself: a shared cache entry would be copied instead
    c.env("FSM_CACHE_DIR", dir.join(format!(".cache-{out}")));
    if let Some(n) = threads {
        c.env("RAYON_NUM_THREADS", n).env("POLARS_MAX_THREADS", n);
    }
    let r = c.output().unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
}

/// A stage of a manifest: its name, fingerprint and (output, sha256) pairs.
type StageId = (String, String, Vec<(String, String)>);

/// Every stage of every manifest under `out`.
fn fingerprints(out: &Path) -> Vec<StageId> {
    let mut all = Vec::new();
    for m in common::files_under(out)
        .into_iter()
        .filter(|f| f.ends_with("manifest.json"))
    {
        let j: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join(&m)).unwrap()).unwrap();
        // The report shows when and how long each stage ran, so it differs between any two
        // runs; everything else must not.
        for s in j["stages"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|s| s["stage"] != "report")
        {
            let outs = s["outputs"]
                .as_array()
                .unwrap()
                .iter()
                .map(|o| {
                    (
                        o["path"].as_str().unwrap().to_string(),
                        o["sha256"].as_str().unwrap().to_string(),
                    )
                })
                .collect();
            all.push((
                format!("{m}: {}", s["stage"].as_str().unwrap()),
                s["fingerprint"].as_str().unwrap().to_string(),
                outs,
            ));
        }
    }
    all
}

#[test]
fn parquet_bytes_do_not_depend_on_the_thread_count() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    common::small_pipeline(dir, 300);
    run(dir, "one", Some("1"));
    run(dir, "default", None);
    run(dir, "five", Some("5"));
    let one = dir.join("one");
    let tables: Vec<String> = common::files_under(&one)
        .into_iter()
        .filter(|f| f.ends_with(".parquet") || f.ends_with(".svg"))
        .collect();
    assert!(
        tables.iter().filter(|f| f.ends_with(".parquet")).count() >= 25,
        "{tables:?}"
    );
    for other in ["default", "five"] {
        let o = dir.join(other);
        let theirs: Vec<String> = common::files_under(&o)
            .into_iter()
            .filter(|f| f.ends_with(".parquet") || f.ends_with(".svg"))
            .collect();
        assert_eq!(tables, theirs, "{other}: different files");
        let differ: Vec<&String> = tables
            .iter()
            .filter(|f| std::fs::read(one.join(f)).unwrap() != std::fs::read(o.join(f)).unwrap())
            .collect();
        assert!(
            differ.is_empty(),
            "{other} threads: differ from one thread: {differ:?}"
        );
        assert_eq!(fingerprints(&one), fingerprints(&o), "{other}: manifests");
    }
    eprintln!(
        "{} Parquet tables and {} figures byte-identical for 1, default and 5 threads",
        tables.iter().filter(|f| f.ends_with(".parquet")).count(),
        tables.iter().filter(|f| f.ends_with(".svg")).count()
    );
}
