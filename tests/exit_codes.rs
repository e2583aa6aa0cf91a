//! The exit statuses of `docs/exit-codes.md`, each from the binary: 0 success, 1 another
//! failure, 2 a usage error, 3 a failed required criterion under `--check`, 4 a bad input (for
//! every command that reads a file or takes a value with a range), 5 an output folder locked by
//! another run; and a closed stdout (`fsm … | head -1`) ends quietly with 0.

use crate::common;

use std::path::Path;
use std::process::{Command, Output, Stdio};

fn fsm(args: &[&str], dir: &Path) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_fsm"));
    c.args(args).current_dir(dir).env("RUST_BACKTRACE", "0");
    c
}

fn output(args: &[&str], dir: &Path) -> Output {
    fsm(args, dir).output().unwrap()
}

fn stderr(r: &Output) -> String {
    String::from_utf8_lossy(&r.stderr).into_owned()
}

/// Run `args` in `dir`: it must end with `status`, with `error: …` and `names` on stderr.
fn expect(args: &[&str], dir: &Path, status: i32, names: &str) -> Output {
    let r = output(args, dir);
    let err = stderr(&r);
    assert_eq!(r.status.code(), Some(status), "{args:?}: {err}");
    assert!(
        err.contains("error: ") && err.contains(names),
        "{args:?}: {err}"
    );
    r
}

/// The vehicle model and the pipeline file of the bad-input corpus, copied into `dir`.
fn car(dir: &Path) {
    for f in ["car.toml", "p.toml"] {
        std::fs::copy(
            common::project_path(&format!("tests/bad_inputs/base/{f}")),
            dir.join(f),
        )
        .unwrap();
    }
}

#[test]
fn success_other_failure_usage_and_bad_input_have_their_own_status() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    car(dir);

    let ok = output(&["simulate", "car.toml", "--speed", "56"], dir);
    assert_eq!(ok.status.code(), Some(0), "{}", stderr(&ok));
    assert!(stderr(&ok).is_empty(), "{}", stderr(&ok));

    // Writing an output that cannot be written is a failure, not the input's fault.
    let write = output(
        &[
            "simulate",
            "car.toml",
            "--speed",
            "56",
            "--out",
            "car.toml/p.csv",
        ],
        dir,
    );
    let err = stderr(&write);
    assert_eq!(write.status.code(), Some(1), "{err}");
    assert!(
        err.starts_with("error: ") && err.contains("car.toml/p.csv"),
        "{err}"
    );

    let usage = output(&["simulate", "car.toml", "--no-such-flag"], dir);
    assert_eq!(usage.status.code(), Some(2), "{}", stderr(&usage));

    // Bad inputs: a flag's value, a model file, a pipeline file, a raw data folder.
    for (args, names) in [
        (
            &["simulate", "car.toml", "--speed=-5"][..],
            "--speed -5 km/h",
        ),
        (
            &["simulate", "nope.toml", "--speed", "56"],
            "cannot read nope.toml",
        ),
        (&["run", "missing.toml"], "missing.toml"),
        (
            &["ingest", "p.toml", "--raw", "no-raw"],
            "no-raw does not exist",
        ),
    ] {
        expect(args, dir, 4, names);
    }
}

#[test]
fn a_signal_file_metrics_cannot_use_is_a_bad_input() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let good = "time_s,accel_g\n0,0\n0.001,20\n0.002,40\n0.003,60\n0.004,40\n";
    std::fs::write(dir.join("good.csv"), good).unwrap();
    let ok = output(&["metrics", "good.csv"], dir);
    assert_eq!(ok.status.code(), Some(0), "{}", stderr(&ok));
    for (csv, names) in [
        (None, "cannot read signal.csv"),
        (Some(""), "signal.csv: empty file"),
        (
            Some("time_s,accel_g\n0,0\n0.001,twenty\n"),
            "signal.csv: line 3, column `accel_g`: `twenty` is not a number",
        ),
        (
            Some("time_s,accel_g\n0,0\n0.001,20,7\n"),
            "signal.csv: line 3: expected 2 fields, found 3",
        ),
        (
            Some("time_s,accel_g\n0,0\n0.001\n"),
            "signal.csv: line 3, column `accel_g`: missing",
        ),
        (
            Some("time_s\n0\n0.001\n"),
            "signal.csv: line 1: expected two columns",
        ),
        (
            Some("time_s,accel_g\n0,0\n0.001,NaN\n"),
            "signal.csv: line 3: sample 1: acceleration is not a finite number (NaN)",
        ),
        (
            Some("time_s,accel_g\n0,0\n0.001,1e300\n"),
            "signal.csv: line 3, column `accel_g`: 1e300 g is beyond any crash signal",
        ),
        (
            Some("time_s,accel_g\n0,0\n0.001,20\n0.001,30\n"),
            "signal.csv: line 4: sample 2: time 0.001 s does not increase",
        ),
        (
            Some("0,12\n"),
            "signal.csv: a signal needs at least two samples, got 1",
        ),
    ] {
        let path = dir.join("signal.csv");
        match csv {
            Some(text) => std::fs::write(&path, text).unwrap(),
            None => {
                let _ = std::fs::remove_file(&path);
            }
        }
        let r = expect(&["metrics", "signal.csv"], dir, 4, names);
        assert!(r.stdout.is_empty(), "{csv:?} printed {:?}", r.stdout);
    }
}

#[test]
fn other_commands_tell_a_bad_argument_or_input_file_from_a_failure() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    car(dir);
    let pulse = "t_s,accel_g\n0,0\n0.001,10\n0.002,20\n0.003,10\n0.004,0\n";
    std::fs::write(dir.join("pulse.csv"), pulse).unwrap();
    // A `--pulse` that is not FILE@KPH is malformed: a usage error, as the parser gives.
    for (arg, names) in [
        ("pulse.csv", "expected FILE@KPH"),
        ("pulse.csv@fast", "`fast` is not a speed in km/h"),
    ] {
        let args = [
            "extract", "--pulse", arg, "--model", "car.toml", "--out", "o.toml",
        ];
        let r = expect(&args, dir, 2, names);
        assert!(stderr(&r).contains("'--pulse <FILE@KPH>'"), "{arg}");
    }
    // Values out of range and input files that cannot be used are bad inputs.
    for (args, names) in [
        (
            &[
                "extract",
                "--pulse",
                "pulse.csv@-5",
                "--model",
                "car.toml",
                "--out",
                "o.toml",
            ][..],
            "test speed -5 km/h must be positive",
        ),
        (
            &[
                "extract",
                "--pulse",
                "none.csv@56",
                "--model",
                "car.toml",
                "--out",
                "o.toml",
            ],
            "cannot read none.csv",
        ),
        (
            &["converge", "p.toml", "--speeds", "7,1"],
            "--speeds: 1 is not a number of speeds from 2 to 60",
        ),
        (
            &["fit-occupant", "--training", "pulse.csv"],
            "pulse.csv: column `vehicle` is missing",
        ),
        (
            &["fit-occupant", "--check", "--table", "none.toml"],
            "reading none.toml",
        ),
        (
            &["fit-occupant", "--check", "--calibration", "car.toml"],
            "car.toml",
        ),
    ] {
        expect(args, dir, 4, names);
    }
    assert!(!dir.join("o.toml").exists() && !dir.join("out").exists());
}

#[test]
fn a_failed_required_criterion_under_check_exits_3() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let p = common::small_pipeline(dir, 150);
    // A required criterion on the check years, which this run (no fit_years) cannot judge.
    let t = std::fs::read_to_string(&p).unwrap();
    let base = t.split("\n[verdict]").next().unwrap().to_string();
    std::fs::write(
        &p,
        format!(
            "{base}\n[verdict]\n[[verdict.criteria]]\nname = \"held-out\"\ntitle = \"AIS 3+ on \
             the check years\"\ntable = \"validation\"\nsample = \"check\"\ngroups = [\"all\"]\n\
             levels = [\"3+\"]\nrequired = true\n"
        ),
    )
    .unwrap();
    let r = output(&["run", "small.toml", "--check", "--quiet"], dir);
    let err = stderr(&r);
    assert_eq!(r.status.code(), Some(3), "{err}");
    assert!(
        err.contains("required validation criteria failed (held-out)"),
        "{err}"
    );
    let r = output(&["run", "small.toml", "--quiet"], dir);
    assert_eq!(r.status.code(), Some(0), "{}", stderr(&r));
}

#[test]
fn an_output_folder_locked_by_another_run_exits_5_under_no_wait() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    common::small_pipeline(dir, 150);
    // This process holds the folder's run lock, as a running `fsm run` would.
    let lock = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(dir.join(".out.fsm-lock"))
        .unwrap();
    lock.try_lock().unwrap();
    let r = output(&["ingest", "small.toml", "--no-wait"], dir);
    let err = stderr(&r);
    assert_eq!(r.status.code(), Some(5), "{err}");
    assert!(err.contains("is being written by another fsm run"), "{err}");
    lock.unlock().unwrap();
    let r = output(&["ingest", "small.toml", "--no-wait", "--quiet"], dir);
    assert_eq!(r.status.code(), Some(0), "{}", stderr(&r));
}

/// `args` with stdout a pipe whose read end is closed before the command starts, so its first
/// write fails with EPIPE (as under `fsm … | head -1` once `head` has exited).
fn into_closed_pipe(args: &[&str], dir: &Path) -> Output {
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    fsm(args, dir)
        .stdout(Stdio::from(writer))
        .stderr(Stdio::piped())
        .output()
        .unwrap()
}

#[test]
fn a_closed_stdout_ends_the_command_quietly_with_status_0() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    car(dir);
    // The JSON of a simulation, a subcommand's help and clap's: each printed into a pipe
    // nobody reads.
    for args in [
        &["simulate", "car.toml", "--speed", "56"][..],
        &["fit-occupant", "--help"],
        &["--help"],
    ] {
        let r = into_closed_pipe(args, dir);
        let err = stderr(&r);
        assert_eq!(r.status.code(), Some(0), "{args:?}: {err}");
        assert!(err.is_empty(), "{args:?} printed on stderr: {err}");
    }
    // The same commands into an open pipe print their output.
    let r = output(&["simulate", "car.toml", "--speed", "56"], dir);
    assert!(String::from_utf8_lossy(&r.stdout).contains("\"delta_v_kph\""));
}
