//! Two runs into one output folder: the second waits for the first (saying so) and both finish;
//! the folder then holds the second run, consistent; `--no-wait` fails at once naming the
//! holder; a lock left by a dead process is taken over.

use crate::common;

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn fsm(args: &[&str], dir: &Path) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_fsm"));
    c.args(args).current_dir(dir).env("RUST_BACKTRACE", "0");
    c
}

fn wait_for(path: &Path) {
    let t0 = Instant::now();
    while !path.exists() {
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "{} never appeared",
            path.display()
        );
        std::thread::sleep(Duration::from_millis(2));
    }
}

#[test]
fn two_runs_into_one_folder_run_one_after_the_other() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    common::small_pipeline(dir, 200);
    let lock = dir.join(".out.fsm-lock");

    let first = fsm(&["run", "small.toml"], dir)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    wait_for(&lock);
    // The lock file exists from the moment the run opens it; its holder record is written
    // just after the lock is taken, so read until the record is complete.
    let t0 = Instant::now();
    let mut holder = String::new();
    while !holder.contains("command = ") && t0.elapsed() < Duration::from_secs(60) {
        holder = std::fs::read_to_string(&lock).unwrap_or_default();
        std::thread::sleep(Duration::from_millis(2));
    }
    assert!(
        holder.contains(&format!("pid = {}", first.id())) && holder.contains("started = \""),
        "{holder}"
    );

    // While the first holds the lock: --no-wait fails at once, naming it.
    let t0 = Instant::now();
    let busy = fsm(&["run", "small.toml", "--years", "2006", "--no-wait"], dir)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&busy.stderr);
    assert_eq!(busy.status.code(), Some(5), "{err}");
    assert!(
        err.contains("is being written by another fsm run")
            && err.contains(&format!("PID {}", first.id())),
        "{err}"
    );
    assert!(t0.elapsed() < Duration::from_secs(10), "--no-wait waited");

    // A second run waits, then runs.
    let second = fsm(&["run", "small.toml", "--years", "2006"], dir)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let a = first.wait_with_output().unwrap();
    let b = second.wait_with_output().unwrap();
    let (ea, eb) = (
        String::from_utf8_lossy(&a.stderr),
        String::from_utf8_lossy(&b.stderr),
    );
    assert!(a.status.success(), "{ea}");
    assert!(b.status.success(), "{eb}");
    assert!(
        eb.contains("waiting: another fsm run") && eb.contains(&format!("PID {}", a_pid(&holder))),
        "{eb}"
    );
    // The folder is the second run, whole: every table matches the manifest.
    let (_, years) = common::check_consistent(&dir.join("out")).unwrap();
    assert_eq!(years, "2006");
    assert!(!lock.exists(), "the lock file goes with the last run");
}

fn a_pid(holder: &str) -> String {
    holder
        .lines()
        .find_map(|l| l.strip_prefix("pid = "))
        .unwrap_or_default()
        .to_string()
}

#[test]
fn a_lock_left_by_a_dead_run_is_taken_over() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    common::small_pipeline(dir, 150);
    // A process that has exited: its PID is in the lock file, but it holds no lock.
    let mut dead = Command::new("true").spawn().unwrap();
    let pid = dead.id();
    dead.wait().unwrap();
    std::fs::write(
        dir.join(".out.fsm-lock"),
        format!("pid = {pid}\nstarted = \"2001-01-01T00:00:00Z\"\ncommand = \"fsm run\"\n"),
    )
    .unwrap();
    let r = fsm(&["ingest", "small.toml", "--no-wait"], dir)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(r.status.success(), "{err}");
    assert!(
        err.contains("taking over the stale lock")
            && err.contains(&format!("PID {pid}"))
            && err.contains("2001-01-01T00:00:00Z"),
        "{err}"
    );
    assert!(!dir.join(".out.fsm-lock").exists());
}
