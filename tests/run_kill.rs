//! SIGKILL at many points of a run: after each kill the output folder holds one whole run —
//! the previous one, byte for byte, or the new one — whose manifests match every file, with no
//! temporary file in it; the next run clears what the killed one left beside it and finishes.
//!
//! Run A (2005–2006) is the folder's content; run B (2006 only, `--force`) is killed after each
//! of its stages lands in its staging folder, and at fractions of its duration (mid-stage).

use crate::common;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn fsm(args: &[&str], dir: &Path) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_fsm"));
    c.args(args).current_dir(dir).env("RUST_BACKTRACE", "0");
    c
}

fn run_b(dir: &Path) -> Child {
    fsm(&["run", "small.toml", "--years", "2006", "--force"], dir)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn copy_tree(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap().flatten() {
        let dest = to.join(e.file_name());
        if e.path().is_dir() {
            copy_tree(&e.path(), &dest);
        } else {
            std::fs::copy(e.path(), dest).unwrap();
        }
    }
}

/// The folder back to run A's snapshot, nothing beside it.
fn reset(dir: &Path, snapshot: &Path) {
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let n = e.file_name().to_string_lossy().into_owned();
        if n == "out" || n.starts_with(".out.") {
            if e.path().is_dir() {
                std::fs::remove_dir_all(e.path()).unwrap();
            } else {
                std::fs::remove_file(e.path()).unwrap();
            }
        }
    }
    copy_tree(snapshot, &dir.join("out"));
}

/// Identity of the staging folder's state file (replaced by rename after each stage).
fn state_id(dir: &Path) -> Option<(u64, u64)> {
    use std::os::unix::fs::MetadataExt;
    let m = std::fs::metadata(dir.join(".out.fsm-staging/.fsm-state.json")).ok()?;
    Some((m.ino(), m.mtime_nsec() as u64))
}

enum KillAt {
    /// After the k-th stage's state lands in the staging folder.
    Stage(usize),
    After(Duration),
}

/// Start run B, kill it at `at`; whether it was killed (false: it had finished).
fn kill_b(dir: &Path, at: &KillAt) -> bool {
    let mut child = run_b(dir);
    let t0 = Instant::now();
    match at {
        KillAt::After(d) => {
            while t0.elapsed() < *d {
                if child.try_wait().unwrap().is_some() {
                    break;
                }
                std::thread::sleep(Duration::from_millis(2));
            }
        }
        KillAt::Stage(k) => {
            let mut seen: Vec<(u64, u64)> = Vec::new();
            while seen.len() < *k && t0.elapsed() < Duration::from_secs(120) {
                if child.try_wait().unwrap().is_some() {
                    break;
                }
                if let Some(id) = state_id(dir) {
                    if !seen.contains(&id) {
                        seen.push(id);
                    }
                }
                std::thread::sleep(Duration::from_millis(1));
            }
        }
    }
    let _ = child.kill(); // SIGKILL
    let status = child.wait().unwrap();
    use std::os::unix::process::ExitStatusExt;
    // Either the kill landed, or the run had finished first (it may finish between a last
    // look and the kill): then it must have succeeded.
    let killed = status.signal() == Some(9);
    if !killed {
        assert!(status.success(), "run B failed on its own: {status:?}");
    }
    killed
}

#[test]
fn a_killed_run_leaves_one_consistent_run() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    common::small_pipeline(dir, 250);
    let out = dir.join("out");

    // Run A, and a snapshot of it.
    let st = fsm(&["run", "small.toml"], dir).output().unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let (a_started, a_years) = common::check_consistent(&out).unwrap();
    assert_eq!(a_years, "2005-2006");
    let snapshot = dir.join("snapshot-a");
    copy_tree(&out, &snapshot);
    let a_manifest = std::fs::read(out.join("manifest.json")).unwrap();

    // Run B once whole, to time it and count its stages.
    let t0 = Instant::now();
    let b = fsm(&["run", "small.toml", "--years", "2006", "--force"], dir)
        .output()
        .unwrap();
    let t_b = t0.elapsed();
    assert!(b.status.success(), "{}", String::from_utf8_lossy(&b.stderr));
    let (_, b_years) = common::check_consistent(&out).unwrap();
    assert_eq!(b_years, "2006");
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("manifest.json")).unwrap()).unwrap();
    let n_stages = manifest["stages"].as_array().unwrap().len();
    eprintln!("run B: {:.1} s, {n_stages} stages", t_b.as_secs_f64());

    let mut points: Vec<KillAt> = (1..=n_stages).map(KillAt::Stage).collect();
    points.extend(
        [0.05, 0.3, 0.6, 0.9, 0.97]
            .iter()
            .map(|f| KillAt::After(t_b.mul_f64(*f))),
    );
    let (mut kept_a, mut got_b, mut killed, mut leftovers) = (0, 0, 0, 0);
    for at in &points {
        reset(dir, &snapshot);
        killed += usize::from(kill_b(dir, at));
        let (started, years) = common::check_consistent(&out)
            .unwrap_or_else(|e| panic!("inconsistent after a kill: {e}"));
        match years.as_str() {
            "2005-2006" => {
                // The old run, untouched.
                assert_eq!(started, a_started);
                assert_eq!(
                    std::fs::read(out.join("manifest.json")).unwrap(),
                    a_manifest
                );
                for f in common::files_under(&snapshot) {
                    assert_eq!(
                        std::fs::read(snapshot.join(&f)).unwrap(),
                        std::fs::read(out.join(&f)).unwrap(),
                        "{f} changed"
                    );
                }
                kept_a += 1;
            }
            "2006" => got_b += 1,
            y => panic!("a manifest of years {y}"),
        }
        leftovers += usize::from(dir.join(".out.fsm-staging").exists());
    }
    eprintln!(
        "{} kill points: {killed} killed, folder kept run A {kept_a} times, held run B {got_b} times; {leftovers} left a staging folder",
        points.len()
    );
    assert!(
        killed >= points.len() - 3,
        "most points must kill a running run"
    );
    assert!(kept_a >= n_stages - 1, "a run killed mid-way must not show");
    assert!(leftovers > 0);

    // The next run after a kill removes the leftovers, takes over the dead run's lock, finishes.
    reset(dir, &snapshot);
    assert!(kill_b(dir, &KillAt::Stage(3)));
    let partial = out.join(".harm.parquet.4242.partial");
    std::fs::write(&partial, "orphan").unwrap();
    let r = fsm(&["run", "small.toml", "--years", "2006"], dir)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&r.stderr);
    assert!(r.status.success(), "{stderr}");
    assert!(stderr.contains("left by an interrupted run"), "{stderr}");
    assert!(stderr.contains("taking over the stale lock"), "{stderr}");
    let (_, years) = common::check_consistent(&out).unwrap();
    assert_eq!(years, "2006");
    assert!(!partial.exists(), "orphan partial file removed");
    let beside: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| {
            p.file_name()
                .unwrap()
                .to_string_lossy()
                .starts_with(".out.")
        })
        .collect();
    assert!(beside.is_empty(), "left beside the folder: {beside:?}");
}

#[test]
fn a_stage_failing_late_changes_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    common::small_pipeline(dir, 150);
    let out = dir.join("out");
    let st = fsm(&["run", "small.toml"], dir).output().unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let before: Vec<(String, Vec<u8>)> = common::files_under(&out)
        .into_iter()
        .map(|f| (f.clone(), std::fs::read(out.join(&f)).unwrap()))
        .collect();
    // The scenario's re-simulation fails after the baseline's stages ran again.
    std::fs::write(
        dir.join("stiff.toml"),
        "base = \"small.toml\"\nname = \"stiff\"\n[vehicle]\nltv_model = \"broken.toml\"\n",
    )
    .unwrap();
    std::fs::write(dir.join("broken.toml"), "not a model").unwrap();
    // 2005: of this 150-case sample only 2005 alone has every head-on pairing the baseline's
    // fleet-mix scenarios reweight, so the baseline's stages pass and the scenario's fails.
    let r = fsm(&["run", "small.toml", "--years", "2005"], dir)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&r.stderr);
    assert!(!r.status.success());
    assert!(stderr.contains("broken.toml"), "{stderr}");
    // the failing stage says so, and the run says the folder is unchanged
    assert!(stderr.contains("stiff vehicle  FAILED"), "{stderr}");
    assert!(stderr.contains("nothing of this run was kept"), "{stderr}");
    let after: Vec<(String, Vec<u8>)> = common::files_under(&out)
        .into_iter()
        .map(|f| (f.clone(), std::fs::read(out.join(&f)).unwrap()))
        .collect();
    assert!(before == after, "a failed run changed the folder");
    assert!(!dir.join(".out.fsm-staging").exists());
    common::check_consistent(&out).unwrap();
}
