//! Shared helpers of the integration tests.
#![allow(dead_code)]

pub mod closed_form;
pub mod columns;

use std::path::PathBuf;

/// The real NASS CDS folder beside the project (`../shared/data/nass-cds`, or `$FSM_CDS_DIR`).
///
/// Where it is absent (a user's fresh clone) real-data tests skip with a printed notice; with
/// `FSM_REQUIRE_REAL_DATA=1` (set by `.ci/run`) they fail instead.
pub fn real_data_dir() -> Option<PathBuf> {
    let dir = std::env::var_os("FSM_CDS_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data/nass-cds")
        });
    if dir.join("oa2005.csv").is_file() {
        return Some(dir);
    }
    if std::env::var("FSM_REQUIRE_REAL_DATA").as_deref() == Ok("1") {
        panic!(
            "FSM_REQUIRE_REAL_DATA=1 but the real NASS CDS data is not at {}",
            dir.display()
        );
    }
    skipped(&format!(
        "real NASS CDS data not found at {} (set FSM_CDS_DIR; FSM_REQUIRE_REAL_DATA=1 fails instead)",
        dir.display()
    ));
    None
}

/// Say on the terminal that the running test skips, and why. libtest captures `eprintln!` of
/// a passing test, so a skip would look like a pass; this writes to the process's stderr itself,
/// which the harness does not capture, naming the test (libtest names its thread after it).
pub fn skipped(why: &str) {
    use std::io::Write as _;
    let thread = std::thread::current();
    let test = thread.name().unwrap_or("a test");
    let _ = writeln!(std::io::stderr().lock(), "SKIPPED {test}: {why}");
}

/// Path of a file in the project.
pub fn project_path(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(rel)
}

/// The project's Markdown documentation: `README.md` and every `docs/*.md`, in name order.
pub fn markdown_docs() -> Vec<PathBuf> {
    let mut docs: Vec<PathBuf> = std::fs::read_dir(project_path("docs"))
        .expect("the docs folder")
        .map(|e| e.expect("a docs entry").path())
        .filter(|p| p.extension().is_some_and(|x| x == "md"))
        .collect();
    docs.sort();
    docs.insert(0, project_path("README.md"));
    docs
}

/// The statistics stage on an occupants table with its default settings, the default grid and
/// the vehicle stage's default speeds (momentum stand-in severities), one sample.
pub fn stats_default(
    occupants: &polars::prelude::DataFrame,
    years: &[u16],
) -> fsm::stats::StatsTables {
    stats_with_validation(occupants, years, &fsm::stats::ValidationSettings::default())
}

/// [`stats_default`] with other `[validation]` settings.
pub fn stats_with_validation(
    occupants: &polars::prelude::DataFrame,
    years: &[u16],
    validation: &fsm::stats::ValidationSettings,
) -> fsm::stats::StatsTables {
    let v = fsm::vehicle::VehicleSettings::default();
    let speeds = fsm::stats::speed::Speeds {
        single: v.barrier_speeds_kph.clone(),
        headon: v.headon_speeds_kph.clone(),
    };
    let years = fsm::years::Years::new(years.to_vec()).expect("years");
    let inputs = fsm::stats::StatsInputs {
        occupants,
        pulse_features: None,
        years: &years,
        validation,
        impact_speeds: &speeds,
        unknown_delta_v_scale: 1.0,
    };
    fsm::stats::run(
        &fsm::stats::StatsSettings::default(),
        &fsm::domain::GridLevels::default(),
        &inputs,
        &indicatif::ProgressBar::hidden(),
    )
    .expect("statistics stage")
}

/// A small but complete pipeline in `dir`: the synthetic sample of 2005–2006 (`cases` a year)
/// in `dir/raw`, a reduced occupant design, a weights-only and a re-simulated scenario, and 20
/// survey-design replicates, so a run writes every table of a real one in seconds. Outputs go to `dir/out`. Returns the
/// pipeline file.
pub fn small_pipeline(dir: &std::path::Path, cases: usize) -> PathBuf {
    let raw = dir.join("raw");
    if !raw.is_dir() {
        fsm::cds::synthesize_sample(
            &raw,
            &[2005, 2006],
            &fsm::cds::SynthSettings {
                cases_per_year: cases,
                seed: 11,
                targets: None,
            },
        )
        .unwrap();
    }
    let w = |name: &str, text: &str| std::fs::write(dir.join(name), text).unwrap();
    w(
        "small.toml",
        "name = \"small\"\nyears = \"2005-2006\"\noutput = \"out\"\n\n[input]\nraw = \"raw\"\n\n\
         [harm]\nscenarios = [\"belts.toml\", \"stiff.toml\"]\n\n[occupant.design]\n\
         stiffness_factors = [1.0]\nbarrier_speeds_kph = [16.0, 32.0, 48.0, 64.0, 80.0, 88.0]\n\
         headon_speeds_kph = [16.0, 32.0, 48.0, 68.0, 84.0]\n\n\
         [uncertainty]\nreplicates = 20\n",
    );
    w(
        "belts.toml",
        "base = \"small.toml\"\nname = \"belts\"\n[harm.weights]\nbelt_rate = 0.9\n",
    );
    w(
        "stiff.toml",
        "base = \"small.toml\"\nname = \"stiff\"\n[vehicle]\nltv_stiffness = 0.85\n",
    );
    dir.join("small.toml")
}

/// Every file under `dir` (recursively), relative to it, sorted.
pub fn files_under(dir: &std::path::Path) -> Vec<String> {
    fn walk(root: &std::path::Path, d: &std::path::Path, out: &mut Vec<String>) {
        let Ok(rd) = std::fs::read_dir(d) else {
            return;
        };
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(root, &p, out);
            } else {
                out.push(p.strip_prefix(root).unwrap().display().to_string());
            }
        }
    }
    let mut out = Vec::new();
    walk(dir, dir, &mut out);
    out.sort();
    out
}

/// SHA-256 of a file, hex.
pub fn sha256_of(path: &std::path::Path) -> String {
    use sha2::Digest;
    let bytes = std::fs::read(path).unwrap();
    sha2::Sha256::digest(&bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// Check that `out` holds one consistent run: its manifests (the folder's and each scenario
/// folder's) parse, every output they list exists with the listed hash, every file in the
/// folder is listed by one of them (bookkeeping files aside), and no temporary file is left.
/// Returns the run's `started` timestamp and its years.
pub fn check_consistent(out: &std::path::Path) -> Result<(String, String), String> {
    let files = files_under(out);
    if let Some(p) = files.iter().find(|f| f.ends_with(".partial")) {
        return Err(format!("temporary file left: {p}"));
    }
    let mut listed: std::collections::BTreeSet<String> = std::collections::BTreeSet::new();
    let mut top = None;
    for m in files.iter().filter(|f| f.ends_with("manifest.json")) {
        let base = std::path::Path::new(m).parent().unwrap().to_path_buf();
        let text = std::fs::read_to_string(out.join(m)).map_err(|e| format!("{m}: {e}"))?;
        let j: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| format!("{m} does not parse: {e}"))?;
        for s in j["stages"].as_array().into_iter().flatten() {
            // Inputs inside the folder are named relative to its top (copies a scenario's
            // stages read are recorded there, with their hashes).
            for i in s["inputs"].as_array().into_iter().flatten() {
                let rel = i["path"].as_str().unwrap_or_default();
                if std::path::Path::new(rel).is_absolute() {
                    continue;
                }
                let path = out.join(rel);
                if !path.is_file() || sha256_of(&path) != i["sha256"].as_str().unwrap_or_default() {
                    return Err(format!("{m}: input {rel} is missing or changed"));
                }
                listed.insert(rel.to_string());
            }
            for o in s["outputs"].as_array().into_iter().flatten() {
                let rel = base.join(o["path"].as_str().unwrap_or_default());
                let path = out.join(&rel);
                if !path.is_file() {
                    return Err(format!("{m}: {} is missing", rel.display()));
                }
                if sha256_of(&path) != o["sha256"].as_str().unwrap_or_default() {
                    return Err(format!("{m}: {} does not match its hash", rel.display()));
                }
                listed.insert(rel.display().to_string());
            }
        }
        if base.as_os_str().is_empty() {
            top = Some((
                j["started"].as_str().unwrap_or_default().to_string(),
                j["settings"]["years"]
                    .as_str()
                    .unwrap_or_default()
                    .to_string(),
            ));
        }
    }
    for f in &files {
        let name = std::path::Path::new(f)
            .file_name()
            .unwrap()
            .to_string_lossy();
        if name == "manifest.json" || name.starts_with('.') {
            continue;
        }
        if !listed.contains(f) {
            return Err(format!("{f} is in the folder but in no manifest"));
        }
    }
    top.ok_or_else(|| format!("{} has no manifest.json", out.display()))
}
