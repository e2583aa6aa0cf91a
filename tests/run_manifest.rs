//! The manifest and the report's Run section through the binary: ISO timestamps, the git commit
//! and the pipeline files' hashes; a cached rerun keeps each stage's producing run and duration
//! and reuses the report; a change reruns what it touches and the report shows it at once (never
//! a run behind); `fsm report` and `fsm ingest` keep the other stages, flagging stale ones.

use crate::common;

use std::path::Path;
use std::process::Command;

fn fsm(args: &[&str], dir: &Path) -> std::process::Output {
    let out = Command::new(env!("CARGO_BIN_EXE_fsm"))
        .args(args)
        .current_dir(dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "fsm {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn manifest(out: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(out.join("manifest.json")).unwrap()).unwrap()
}

fn stage<'a>(m: &'a serde_json::Value, name: &str) -> &'a serde_json::Value {
    m["stages"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["stage"] == name)
        .unwrap_or_else(|| panic!("no stage {name}"))
}

fn is_iso(s: &str) -> bool {
    let b = s.as_bytes();
    s.len() == 20
        && b[4] == b'-'
        && b[7] == b'-'
        && b[10] == b'T'
        && b[13] == b':'
        && b[16] == b':'
        && b[19] == b'Z'
        && s.chars()
            .enumerate()
            .all(|(i, c)| [4, 7, 10, 13, 16, 19].contains(&i) || c.is_ascii_digit())
}

/// The rows of the report's Run table: (stage, produced).
fn report_stages(out: &Path) -> Vec<(String, String)> {
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    let run = &md[md.find("## Run").expect("a Run section")..];
    run.lines()
        .filter(|l| l.starts_with("| ") && !l.starts_with("| stage") && !l.starts_with("|---"))
        .map(|l| {
            let c: Vec<&str> = l.split('|').map(str::trim).collect();
            (c[1].to_string(), c[2].to_string())
        })
        .collect()
}

#[test]
fn the_manifest_describes_the_folder_and_the_report_shows_it() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    common::small_pipeline(dir, 200);
    let out = dir.join("out");
    fsm(&["run", "small.toml"], dir);
    let m1 = manifest(&out);
    for k in ["started", "finished"] {
        assert!(is_iso(m1[k].as_str().unwrap()), "{k}: {}", m1[k]);
    }
    assert_eq!(
        m1["pipeline_sha256"].as_str().unwrap(),
        common::sha256_of(&dir.join("small.toml"))
    );
    assert!(m1["pipeline_files"][0]["path"]
        .as_str()
        .unwrap()
        .ends_with("small.toml"));
    // Built from a checkout: its commit (the test is built from the same sources).
    let head = Command::new("git")
        .args(["rev-parse", "HEAD"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string());
    match head {
        Some(h) => assert_eq!(m1["tool"]["git_commit"].as_str(), Some(h.as_str())),
        None => assert!(m1["tool"]["git_commit"].is_null()),
    }
    common::check_consistent(&out).unwrap();
    // The report shows every other stage, each with the run that produced it.
    let shown = report_stages(&out);
    let stages: Vec<&serde_json::Value> = m1["stages"].as_array().unwrap().iter().collect();
    assert_eq!(shown.len(), stages.len() - 1, "{shown:?}");
    for (s, (name, produced)) in stages.iter().zip(&shown) {
        assert_eq!(s["stage"].as_str().unwrap(), name);
        assert_eq!(s["produced_at"].as_str().unwrap(), produced);
        assert_eq!(s["produced_at"], m1["started"], "{name}");
    }

    // An unchanged rerun reuses every stage, the report too, keeping the producing run's time.
    std::thread::sleep(std::time::Duration::from_millis(1100));
    let report_before = std::fs::read(out.join("report.md")).unwrap();
    fsm(&["run", "small.toml"], dir);
    let m2 = manifest(&out);
    assert_ne!(m2["started"], m1["started"]);
    for s in m2["stages"].as_array().unwrap() {
        let name = s["stage"].as_str().unwrap();
        assert_eq!(s["status"], "cached", "{name}");
        let first = stage(&m1, name);
        assert_eq!(s["seconds"], first["seconds"], "{name}");
        assert_eq!(s["produced_at"], first["produced_at"], "{name}");
    }
    assert_eq!(std::fs::read(out.join("report.md")).unwrap(), report_before);

    // A change reruns what it touches; the report shows the new run at once.
    std::fs::write(
        dir.join("belts.toml"),
        "base = \"small.toml\"\nname = \"belts\"\n[harm.weights]\nbelt_rate = 0.8\n",
    )
    .unwrap();
    fsm(&["run", "small.toml"], dir);
    let m3 = manifest(&out);
    assert_eq!(stage(&m3, "scenario belts")["status"], "ran");
    assert_eq!(stage(&m3, "harm")["status"], "cached");
    assert_eq!(stage(&m3, "report")["status"], "ran");
    let shown = report_stages(&out);
    let belts = shown.iter().find(|(n, _)| n == "scenario belts").unwrap();
    assert_eq!(belts.1, m3["started"].as_str().unwrap());
    let harm = shown.iter().find(|(n, _)| n == "harm").unwrap();
    assert_eq!(harm.1, m1["started"].as_str().unwrap());
    common::check_consistent(&out).unwrap();

    // A scenario that no longer re-simulates: what it re-ran in its folder goes with it.
    assert!(out.join("scenarios/stiff/pulses.parquet").is_file());
    std::fs::write(
        dir.join("stiff.toml"),
        "base = \"small.toml\"\nname = \"stiff\"\n[harm.weights]\nairbag_rate = 1.0\n",
    )
    .unwrap();
    fsm(&["run", "small.toml"], dir);
    let left: Vec<String> = common::files_under(&out.join("scenarios/stiff"));
    assert!(
        !left
            .iter()
            .any(|f| f.contains("pulse") || f.ends_with("manifest.json")),
        "{left:?}"
    );
    common::check_consistent(&out).unwrap();
    // A scenario taken off the list goes too.
    std::fs::write(
        dir.join("small.toml"),
        std::fs::read_to_string(dir.join("small.toml"))
            .unwrap()
            .replace(
                "scenarios = [\"belts.toml\", \"stiff.toml\"]",
                "scenarios = [\"belts.toml\"]",
            ),
    )
    .unwrap();
    fsm(&["run", "small.toml"], dir);
    assert!(!out.join("scenarios/stiff").exists());
    assert!(manifest(&out)["stages"]
        .as_array()
        .unwrap()
        .iter()
        .all(|s| s["stage"] != "scenario stiff"));
    common::check_consistent(&out).unwrap();

    // `fsm report` rebuilds the report under the lock; the other stages are kept.
    fsm(&["report", "small.toml"], dir);
    let m4 = manifest(&out);
    assert_eq!(stage(&m4, "report")["status"], "ran");
    assert_eq!(stage(&m4, "harm")["status"], "kept");
    common::check_consistent(&out).unwrap();

    // `fsm ingest` of other years: the stages after it are kept, flagged stale.
    fsm(&["ingest", "small.toml", "--years", "2006"], dir);
    let m5 = manifest(&out);
    assert_eq!(stage(&m5, "ingest")["status"], "ran");
    assert_eq!(stage(&m5, "stats")["status"], "kept");
    assert_eq!(stage(&m5, "stats")["stale"], true);
    assert!(
        stage(&m5, "vehicle")["stale"].is_null(),
        "vehicle reads no ingest output"
    );
}
