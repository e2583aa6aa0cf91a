//! The occupant stage's shared cache: a run on other accident years into a fresh folder copies
//! the trained outputs (byte-identical to training them there, and saying where they came
//! from); a changed vehicle model or surrogate value misses it; a corrupt or partial entry is
//! ignored with a notice, never used, and replaced; `[occupant] cache = false` neither reads
//! nor writes it. The vehicle stage shares its simulations the same way (`[vehicle] cache`).

use crate::common;

use fsm::pipeline::{run_occupant, run_vehicle, Pipeline, Run, RunOptions};
use std::path::{Path, PathBuf};
use std::process::Command;

/// The files the occupant stage writes, relative to the run folder.
fn occupant_outputs(out: &Path) -> Vec<String> {
    let m = manifest(out);
    stage(&m, "occupant")["outputs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|o| o["path"].as_str().unwrap().to_string())
        .collect()
}

fn manifest(out: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(out.join("manifest.json")).unwrap()).unwrap()
}

fn stage(m: &serde_json::Value, name: &str) -> serde_json::Value {
    m["stages"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["stage"] == name)
        .unwrap_or_else(|| panic!("no stage {name}"))
        .clone()
}

fn fsm(dir: &Path, args: &[&str]) -> String {
    let r = Command::new(env!("CARGO_BIN_EXE_fsm"))
        .args(args)
        .current_dir(dir)
        .env_remove("FSM_CACHE_DIR")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&r.stderr).into_owned();
    assert!(r.status.success(), "fsm {args:?}: {err}");
    err
}

/// Entry folders of the occupant stage in a cache folder.
fn entries(cache: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(cache.join("occupant"))
        .map(|r| r.flatten().map(|e| e.path()).collect())
        .unwrap_or_default();
    v.retain(|p| !p.file_name().unwrap().to_string_lossy().starts_with('.'));
    v.sort();
    v
}

#[test]
fn a_run_on_other_years_into_a_fresh_folder_reuses_the_trained_stage() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    common::small_pipeline(dir, 200);
    let first = fsm(dir, &["run", "small.toml"]);
    let out = dir.join("out");
    let m1 = manifest(&out);
    let s1 = stage(&m1, "occupant");
    assert_eq!(s1["status"], "ran", "{first}");
    assert!(s1["cache"].is_null());
    let fp = s1["fingerprint"].as_str().unwrap().to_string();
    let cache = dir.join(".cache");
    let stored = entries(&cache);
    // the baseline's only: the re-simulated scenario predicts with the baseline's functions
    assert_eq!(stored.len(), 1, "{stored:?}");
    let entry = cache.join("occupant").join(&fp);
    assert!(entry.join("entry.json").is_file());

    // Another year, another folder: copied from the cache, and said so.
    let second = fsm(
        dir,
        &["run", "small.toml", "--years", "2006", "--out", "out2006"],
    );
    let out2 = dir.join("out2006");
    let s2 = stage(&manifest(&out2), "occupant");
    assert_eq!(s2["status"], "cached");
    assert_eq!(s2["fingerprint"].as_str().unwrap(), fp);
    let shown = entry.display().to_string();
    assert_eq!(s2["cache"].as_str().unwrap(), shown);
    assert!(
        s2["notes"][0]
            .as_str()
            .unwrap()
            .starts_with(&format!("reused from cache {shown} (fingerprint {fp}")),
        "{s2}"
    );
    assert!(
        second.contains(&format!("reused from cache {shown}")),
        "{second}"
    );
    // the ingest did see other years
    assert_ne!(
        stage(&manifest(&out2), "ingest")["fingerprint"],
        stage(&m1, "ingest")["fingerprint"]
    );
    // the report's run section shows where the occupant outputs came from
    let md = std::fs::read_to_string(out2.join("report.md")).unwrap();
    assert!(
        md.contains(&format!("occupant: reused from cache {shown}")),
        "no note"
    );
    common::check_consistent(&out2).unwrap();

    // A cold run on those years without the cache trains the very same bytes.
    std::fs::write(
        dir.join("cold.toml"),
        "base = \"small.toml\"\nname = \"cold\"\n[occupant]\ncache = false\n",
    )
    .unwrap();
    fsm(
        dir,
        &["run", "cold.toml", "--years", "2006", "--out", "cold2006"],
    );
    let cold = dir.join("cold2006");
    let s3 = stage(&manifest(&cold), "occupant");
    assert_eq!(s3["status"], "ran");
    assert_eq!(s3["fingerprint"].as_str().unwrap(), fp, "cache is no input");
    let files = occupant_outputs(&out2);
    assert!(files.len() >= 5, "{files:?}");
    assert_eq!(files, occupant_outputs(&cold));
    for f in &files {
        assert_eq!(
            std::fs::read(out2.join(f)).unwrap(),
            std::fs::read(cold.join(f)).unwrap(),
            "{f}"
        );
        assert_eq!(
            common::sha256_of(&out.join(f)),
            common::sha256_of(&cold.join(f)),
            "{f}"
        );
    }
    // ... and the cache folder is no part of any run folder
    assert!(!common::files_under(&out2)
        .iter()
        .any(|f| f.contains(".cache")));
}

/// A temporary folder whose `.cache` is the runs' cache, or `None` (with the skip printed) when
/// `FSM_CACHE_DIR` points every run elsewhere.
fn own_cache_folder() -> Option<tempfile::TempDir> {
    if std::env::var_os("FSM_CACHE_DIR").is_some() {
        common::skipped("FSM_CACHE_DIR is set: the cache is not the test folder's own");
        return None;
    }
    Some(tempfile::tempdir().unwrap())
}

/// The small pipeline's vehicle and occupant stages into `dir/<folder>`; the occupant report.
fn physics(p: &Pipeline, dir: &Path, folder: &str) -> fsm::pipeline::StageReport {
    let mut p = p.clone();
    p.output = Some(dir.join(folder));
    let mut run = Run::open(&p, RunOptions::default()).unwrap();
    run_vehicle(&mut run, &p).unwrap();
    let r = run_occupant(&mut run, &p).unwrap();
    run.finish().unwrap();
    r
}

/// A pipeline on the small one with `extra` settings.
fn derived(dir: &Path, name: &str, extra: &str) -> Pipeline {
    let file = dir.join(format!("{name}.toml"));
    std::fs::write(
        &file,
        format!("base = \"small.toml\"\nname = \"{name}\"\n{extra}"),
    )
    .unwrap();
    Pipeline::load(&file).unwrap()
}

fn fingerprint(dir: &Path, folder: &str) -> String {
    stage(&manifest(&dir.join(folder)), "occupant")["fingerprint"]
        .as_str()
        .unwrap()
        .to_string()
}

#[test]
fn a_changed_vehicle_model_or_surrogate_value_misses_the_cache() {
    let Some(tmp) = own_cache_folder() else {
        return;
    };
    let dir = tmp.path();
    common::small_pipeline(dir, 50);
    // The surrogate table from a file; the same bytes under another name are the same content.
    let table = std::fs::read_to_string(common::project_path(
        "pipelines/tables/occupant_surrogate.toml",
    ))
    .unwrap();
    std::fs::write(dir.join("surrogate.toml"), &table).unwrap();
    std::fs::create_dir_all(dir.join("tables")).unwrap();
    std::fs::write(dir.join("tables/copy.toml"), &table).unwrap();
    let q = derived(dir, "table", "[occupant]\nsurrogate = \"surrogate.toml\"\n");
    assert_eq!(physics(&q, dir, "a").status, "ran");
    let fp_a = fingerprint(dir, "a");
    let copy = derived(
        dir,
        "copy",
        "[occupant]\nsurrogate = \"tables/copy.toml\"\n",
    );
    let r = physics(&copy, dir, "same_table");
    assert_eq!(r.status, "cached");
    assert!(r.cache.is_some());
    assert_eq!(fingerprint(dir, "same_table"), fp_a);

    // One value of the surrogate table changed: trained again.
    let changed = table.replacen("after_pulse_s = 0.080", "after_pulse_s = 0.081", 1);
    assert_ne!(changed, table);
    std::fs::write(dir.join("surrogate.toml"), &changed).unwrap();
    let r = physics(&q, dir, "other_table");
    assert_eq!(r.status, "ran");
    std::fs::write(dir.join("surrogate.toml"), &table).unwrap();
    assert!(r.cache.is_none());
    assert_ne!(fingerprint(dir, "other_table"), fp_a);

    // One value of the car model changed (the model file beside the pipeline is read instead
    // of the embedded one): trained again.
    let car = std::fs::read_to_string(common::project_path("pipelines/vehicles/car.toml")).unwrap();
    let heavier = car.replacen("kg = 1150.0", "kg = 1160.0", 1);
    assert_ne!(heavier, car);
    std::fs::create_dir_all(dir.join("vehicles")).unwrap();
    std::fs::write(dir.join("vehicles/car.toml"), &heavier).unwrap();
    let r = physics(&q, dir, "other_car");
    assert_eq!(r.status, "ran");
    let fp_car = fingerprint(dir, "other_car");
    assert_ne!(fp_car, fp_a);
    // the same heavier car under another name: that entry again
    std::fs::create_dir_all(dir.join("models")).unwrap();
    std::fs::write(dir.join("models/heavy.toml"), &heavier).unwrap();
    std::fs::remove_file(dir.join("vehicles/car.toml")).unwrap();
    let heavy = derived(
        dir,
        "heavy",
        "[occupant]\nsurrogate = \"surrogate.toml\"\n[vehicle]\ncar_model = \"models/heavy.toml\"\n",
    );
    assert_eq!(physics(&heavy, dir, "car_again").status, "cached");
    assert_eq!(fingerprint(dir, "car_again"), fp_car);
    assert_eq!(entries(&dir.join(".cache")).len(), 3);
}

#[test]
fn a_corrupt_or_partial_entry_is_ignored_with_a_notice_and_replaced() {
    let Some(tmp) = own_cache_folder() else {
        return;
    };
    let dir = tmp.path();
    let file = common::small_pipeline(dir, 50);
    let p = Pipeline::load(&file).unwrap();
    assert_eq!(physics(&p, dir, "a").status, "ran");
    let fp = fingerprint(dir, "a");
    let entry = dir.join(".cache/occupant").join(&fp);
    let fits = entry.join("approx_fits.parquet");
    let good = std::fs::read(&fits).unwrap();

    // A flipped byte in a stored table: not used, run again, entry rewritten.
    let mut bad = good.clone();
    let mid = bad.len() / 2;
    bad[mid] ^= 0x55;
    std::fs::write(&fits, &bad).unwrap();
    let r = physics(&p, dir, "b");
    assert_eq!(r.status, "ran");
    assert!(
        r.notes.iter().any(|n| n.contains("ignored")
            && n.contains("approx_fits.parquet does not hash as entry.json says")),
        "{:?}",
        r.notes
    );
    assert_eq!(
        std::fs::read(dir.join("b/approx_fits.parquet")).unwrap(),
        good
    );
    assert_eq!(std::fs::read(&fits).unwrap(), good, "the entry is replaced");
    assert_eq!(physics(&p, dir, "c").status, "cached");

    // An entry without its index (as a copy cut short would be, had it the final name).
    std::fs::remove_file(entry.join("entry.json")).unwrap();
    let r = physics(&p, dir, "d");
    assert_eq!(r.status, "ran");
    assert!(
        r.notes.iter().any(|n| n.contains("no readable entry.json")),
        "{:?}",
        r.notes
    );
    assert_eq!(physics(&p, dir, "e").status, "cached");

    // A missing output, and a truncated one.
    std::fs::remove_file(entry.join("approx_quality.md")).unwrap();
    assert_eq!(physics(&p, dir, "f").status, "ran");
    std::fs::write(&fits, &good[..good.len() - 1]).unwrap();
    assert_eq!(physics(&p, dir, "g").status, "ran");
    assert_eq!(physics(&p, dir, "h").status, "cached");
    // Temporary folders of a store in progress are never looked at, and none is left.
    let names: Vec<String> = std::fs::read_dir(dir.join(".cache/occupant"))
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, vec![fp], "no temporary folder left");
}

#[test]
fn cache_false_neither_reads_nor_writes_the_cache() {
    let Some(tmp) = own_cache_folder() else {
        return;
    };
    let dir = tmp.path();
    let file = common::small_pipeline(dir, 50);
    let off = derived(
        dir,
        "off",
        "[occupant]\ncache = false\n[vehicle]\ncache = false\n",
    );
    assert_eq!(physics(&off, dir, "a").status, "ran");
    assert!(!dir.join(".cache").exists());
    let on = Pipeline::load(&file).unwrap();
    assert_eq!(physics(&on, dir, "b").status, "ran");
    assert_eq!(physics(&on, dir, "b2").status, "cached");
    let r = physics(&off, dir, "c");
    assert_eq!(r.status, "ran", "an entry exists, but the setting says no");
    assert!(r.cache.is_none());
}

/// The small pipeline's vehicle stage alone into `dir/<folder>`.
fn vehicle_stage(p: &Pipeline, dir: &Path, folder: &str) -> fsm::pipeline::StageReport {
    let mut p = p.clone();
    p.output = Some(dir.join(folder));
    let mut run = Run::open(&p, RunOptions::default()).unwrap();
    let r = run_vehicle(&mut run, &p).unwrap();
    run.finish().unwrap();
    r
}

#[test]
fn the_vehicle_stage_is_shared_by_content_as_the_occupant_stage() {
    let Some(tmp) = own_cache_folder() else {
        return;
    };
    let dir = tmp.path();
    let file = common::small_pipeline(dir, 50);
    let p = Pipeline::load(&file).unwrap();
    let fp = |folder: &str| {
        stage(&manifest(&dir.join(folder)), "vehicle")["fingerprint"]
            .as_str()
            .unwrap()
            .to_string()
    };
    let a = vehicle_stage(&p, dir, "a");
    assert_eq!(a.status, "ran");
    assert!(dir.join(".cache/vehicle").join(fp("a")).is_dir());
    // another folder, other accident years: copied, byte for byte
    let mut other_years = p.clone();
    other_years.years = "2006".parse().unwrap();
    let b = vehicle_stage(&other_years, dir, "b");
    assert_eq!(b.status, "cached");
    assert_eq!(fp("b"), fp("a"));
    // switched off: simulated again, the same fingerprint and the same bytes
    let off = derived(dir, "off", "[vehicle]\ncache = false\n");
    let c = vehicle_stage(&off, dir, "c");
    assert_eq!(c.status, "ran");
    assert!(c.cache.is_none());
    assert_eq!(fp("c"), fp("a"), "cache is no input");
    assert!(!a.outputs.is_empty());
    for o in &a.outputs {
        let bytes = std::fs::read(dir.join("a").join(&o.path)).unwrap();
        assert_eq!(
            bytes,
            std::fs::read(dir.join("b").join(&o.path)).unwrap(),
            "{}",
            o.path
        );
        assert_eq!(
            bytes,
            std::fs::read(dir.join("c").join(&o.path)).unwrap(),
            "{}",
            o.path
        );
    }
    // a changed stiffness misses it
    let stiff = derived(dir, "stiff", "[vehicle]\nltv_stiffness = 0.85\n");
    let d = vehicle_stage(&stiff, dir, "d");
    assert_eq!(d.status, "ran");
    assert_ne!(fp("d"), fp("a"));
}
