//! `fsm fit-occupant --training tests.csv`: real test results in place of the surrogate; and
//! `fsm fit-occupant --check`: the surrogate-vs-target table of a parameter table (and of a
//! calibration table of one's own).

use std::fmt::Write;
use std::path::Path;
use std::process::Command;

fn fit(csv: &str) -> (std::process::Output, tempfile::TempDir) {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("tests.csv"), csv).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_fsm"))
        .args(["fit-occupant", "--training"])
        .arg(dir.path().join("tests.csv"))
        .arg("--out")
        .arg(dir.path().join("fits.parquet"))
        .output()
        .unwrap();
    (out, dir)
}

/// `fsm fit-occupant --check <option> <file>` from the crate root.
fn check_with(option: &str, file: &Path) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_fsm"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(["fit-occupant", "--check", option])
        .arg(file)
        .output()
        .unwrap()
}

const HEADER: &str = "vehicle,size,seat,belt,airbag,delta_v_kph,peak_g,t_peak_ms,peak_disp_m,t_peak_disp_ms,hic15,hic36,chest_g,chest_d_mm\n";

#[test]
fn fits_test_results_and_recovers_a_known_law() {
    // 12 tests of one configuration obeying chest_g = 5 + 0.6·delta_v + 0.2·peak_g exactly.
    let mut csv = String::from(HEADER);
    for k in 0..12 {
        let dv = 30.0 + 5.0 * k as f64;
        let pg = 20.0 + ((k * 7) % 11) as f64;
        let tp = 40.0 + ((k * 3) % 5) as f64;
        let d = 0.3 + 0.02 * ((k * 5) % 7) as f64;
        let td = 60.0 + ((k * 2) % 9) as f64;
        let chest = 5.0 + 0.6 * dv + 0.2 * pg;
        writeln!(
            csv,
            "car,m50,driver,belted,available,{dv},{pg},{tp},{d},{td},{},{},{chest},{}",
            300.0 + 10.0 * dv,
            400.0 + 12.0 * dv,
            20.0 + 0.3 * dv
        )
        .unwrap();
    }
    let (out, dir) = fit(&csv);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let df = fsm::table::read_parquet(dir.path().join("fits.parquet")).unwrap();
    assert_eq!(df.height(), 4);
    let c = fsm::table::Columns::new(&df, std::path::Path::new("fits.parquet"));
    let target = c.str("target").unwrap();
    let row = target
        .iter()
        .position(|t| t.as_deref() == Some("chest_g"))
        .unwrap();
    let b_dv = c.f64_required("b_delta_v_kph").unwrap()[row];
    let b_pg = c.f64_required("b_peak_g").unwrap()[row];
    assert!(
        (b_dv - 0.6).abs() < 1e-8 && (b_pg - 0.2).abs() < 1e-8,
        "{b_dv} {b_pg}"
    );
    assert!(c.f64_required("r2").unwrap()[row] > 1.0 - 1e-12);
    assert!(String::from_utf8_lossy(&out.stdout).contains("| chest_g |"));
}

#[test]
fn bad_training_files_name_the_problem() {
    let bad_level = format!("{HEADER}car,m51,driver,belted,available,1,1,1,1,1,1,1,1,1\n");
    let (out, _d) = fit(&bad_level);
    assert!(!out.status.success());
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(
        e.contains("size") && e.contains("m51") && e.contains("row 1"),
        "{e}"
    );

    let too_few = format!("{HEADER}car,m50,driver,belted,available,1,1,1,1,1,1,1,1,1\n");
    let (out, _d) = fit(&too_few);
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success()
            && e.contains("car/m50/driver/belted/available")
            && e.contains("at least 7"),
        "{e}"
    );

    let negative = format!("{HEADER}car,m50,driver,belted,available,1,1,1,1,1,-5,1,1,1\n");
    let (out, _d) = fit(&negative);
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && e.contains("hic15") && e.contains("row 1"),
        "{e}"
    );
}

#[test]
fn check_prints_the_target_table_and_changes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let table = dir.path().join("surrogate.toml");
    let shipped = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("pipelines/tables/occupant_surrogate.toml"),
    )
    .unwrap();
    std::fs::write(&table, &shipped).unwrap();
    let run = |t: &Path| check_with("--table", t);
    let out = run(&table);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.starts_with("| check | condition | surrogate | target |"));
    // one row per check of occupant::calibrate::checks, recomputed here
    let n = fsm::occupant::calibrate::checks(
        &fsm::occupant::SurrogateParams::embedded(),
        &fsm::dummy::DummyTable::embedded(),
        &fsm::occupant::stage::calibration_pulses(
            &fsm::vehicle::VehicleSettings::default(),
            &Path::new(env!("CARGO_MANIFEST_DIR")).join("pipelines"),
        )
        .unwrap(),
    )
    .unwrap()
    .len();
    assert_eq!(
        stdout.lines().filter(|l| l.starts_with("| ")).count(),
        1 + n
    );
    assert!(String::from_utf8_lossy(&out.stderr).contains(&format!("of {n} checks outside")));
    assert_eq!(std::fs::read_to_string(&table).unwrap(), shipped);

    // a table missing a key is an error naming the file and the key
    std::fs::write(&table, shipped.replace("bag_residual_m", "bag_residue_m")).unwrap();
    let out = run(&table);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("surrogate.toml") && err.contains("bag_residue_m"),
        "{err}"
    );
}

/// `table` (a calibration table's text) with the band of `target` set to [low, high], its other
/// lines kept.
fn with_band(table: &str, target: &str, low: f64, high: f64) -> String {
    let header = format!("[targets.{target}]");
    let mut inside = false;
    let mut set = (false, false);
    let lines: Vec<String> = table
        .lines()
        .map(|l| {
            if l.starts_with('[') {
                inside = l == header;
            } else if inside && l.starts_with("low = ") {
                set.0 = true;
                return format!("low = {low:?}");
            } else if inside && l.starts_with("high = ") {
                set.1 = true;
                return format!("high = {high:?}");
            }
            l.to_string()
        })
        .collect();
    assert_eq!(set, (true, true), "no band {header} in the table");
    lines.join("\n") + "\n"
}

/// `--calibration FILE` replaces the shipped bands and knobs: a band moved away from the
/// surrogate's value turns its check into a miss, and a range for a parameter that is not a
/// knob is an error naming the file and the parameter.
#[test]
fn a_calibration_table_of_ones_own_sets_the_bands() {
    let dir = tempfile::tempdir().unwrap();
    let cal = dir.path().join("cal.toml");
    let shipped = include_str!("../pipelines/tables/occupant_calibration.toml");
    let check = |file: &Path| check_with("--calibration", file);
    // the shipped table as a file: every check passes but the declared misses
    std::fs::write(&cal, shipped).unwrap();
    let out = check(&cal);
    assert!(out.status.success());
    let declared = shipped.matches("\nknown_miss = ").count();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.starts_with(&format!("{declared} of "))
            && err.contains(&format!("({declared} of them known misses")),
        "{err}"
    );
    // the driver's bagged HIC36 band moved to 100-200: that check (alone) now fails
    let moved = with_band(shipped, "driver_bag_hic36", 100.0, 200.0);
    assert_ne!(moved, shipped);
    std::fs::write(&cal, &moved).unwrap();
    let out = check(&cal);
    assert!(out.status.success());
    let stdout = String::from_utf8_lossy(&out.stdout);
    // a miss not declared in the table ends its row with a bare "no"
    let failing: Vec<&str> = stdout.lines().filter(|l| l.ends_with("**no** |")).collect();
    assert_eq!(failing.len(), 1, "{stdout}");
    assert_eq!(
        stdout
            .lines()
            .filter(|l| l.contains("**no** (known miss:"))
            .count(),
        declared
    );
    assert!(failing[0].contains("hic36") && failing[0].contains("100–200"));
    // an unknown knob
    std::fs::write(
        &cal,
        format!("{shipped}\n[knobs.\"belt.colour\"]\nlow = 1.0\nhigh = 2.0\nbasis = \"x\"\n"),
    )
    .unwrap();
    let out = check(&cal);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("cal.toml") && err.contains("belt.colour"),
        "{err}"
    );
}
