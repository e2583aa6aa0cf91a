//! The bad-input corpus (`tests/bad_inputs/cases/*.toml`, one file per fault) through the
//! binary: every case must fail with a non-zero exit and the error it names (file, line,
//! column or setting), print each cause once, write no outputs, and never panic or die on a
//! signal. One test runs them all and reports every case that misbehaves.
//!
//! A case starts from a copy of `tests/bad_inputs/base/` (raw tables of accident year 2005, a
//! pipeline writing to `out/`, a vehicle model and an acceleration signal, all valid) and
//! changes it:
//!
//! ```toml
//! fault = "what is wrong"
//! args = ["ingest", "p.toml"]            # default; run in the case folder
//! expect = ["gv2005.csv", "line 3"]      # all in stderr
//! once = ["os error 2"]                  # in stderr exactly once (optional)
//! exit = 4                               # default: bad input (docs/exit-codes.md)
//! [[edit]]                               # applied in order, each on one `file`
//! file = "raw/gv2005.csv"
//! keep_lines = 1                         # or: content, append, replace = [old, new],
//!                                        # set_field = { line, column, value[, hex] },
//!                                        # remove = true, mkdir = true
//! ```

use serde::Deserialize;
use std::path::{Path, PathBuf};
use std::process::Command;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Case {
    fault: String,
    #[serde(default = "default_args")]
    args: Vec<String>,
    expect: Vec<String>,
    #[serde(default)]
    once: Vec<String>,
    #[serde(default = "default_exit")]
    exit: i32,
    #[serde(default)]
    edit: Vec<Edit>,
}

fn default_args() -> Vec<String> {
    vec!["ingest".into(), "p.toml".into()]
}

fn default_exit() -> i32 {
    4
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Edit {
    file: String,
    keep_lines: Option<usize>,
    content: Option<String>,
    append: Option<String>,
    replace: Option<[String; 2]>,
    set_field: Option<SetField>,
    #[serde(default)]
    remove: bool,
    #[serde(default)]
    mkdir: bool,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SetField {
    line: usize,
    column: String,
    #[serde(default)]
    value: String,
    /// The new value as hex bytes (for bytes that are not UTF-8).
    hex: Option<String>,
}

fn corpus() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/bad_inputs")
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap().flatten() {
        let dest = to.join(e.file_name());
        if e.path().is_dir() {
            copy_dir(&e.path(), &dest);
        } else {
            std::fs::copy(e.path(), dest).unwrap();
        }
    }
}

fn hex(s: &str) -> Vec<u8> {
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap())
        .collect()
}

fn apply(dir: &Path, e: &Edit) -> Result<(), String> {
    let path = dir.join(&e.file);
    if e.remove {
        return std::fs::remove_file(&path).map_err(|x| x.to_string());
    }
    if e.mkdir {
        return std::fs::create_dir_all(&path).map_err(|x| x.to_string());
    }
    if let Some(c) = &e.content {
        if let Some(p) = path.parent() {
            std::fs::create_dir_all(p).unwrap();
        }
        std::fs::write(&path, c).map_err(|x| x.to_string())?;
    }
    let mut bytes = std::fs::read(&path).map_err(|x| format!("{}: {x}", path.display()))?;
    if let Some(n) = e.keep_lines {
        let mut kept = 0;
        let cut = bytes
            .iter()
            .position(|b| {
                kept += usize::from(*b == b'\n');
                kept == n
            })
            .map_or(bytes.len(), |i| i + 1);
        bytes.truncate(cut);
    }
    if let Some([old, new]) = &e.replace {
        let text = String::from_utf8(bytes).map_err(|x| x.to_string())?;
        if !text.contains(old.as_str()) {
            return Err(format!("{}: `{old}` not found", e.file));
        }
        bytes = text.replacen(old.as_str(), new, 1).into_bytes();
    }
    if let Some(f) = &e.set_field {
        let text = String::from_utf8(bytes).map_err(|x| x.to_string())?;
        let lines: Vec<&str> = text.split('\n').collect();
        let header: Vec<&str> = lines[0].split(',').collect();
        let k = header
            .iter()
            .position(|h| h.trim_matches('"') == f.column)
            .ok_or_else(|| format!("{}: no column {}", e.file, f.column))?;
        let mut out: Vec<u8> = Vec::new();
        for (i, l) in lines.iter().enumerate() {
            if i > 0 {
                out.push(b'\n');
            }
            if i + 1 == f.line {
                let fields: Vec<&str> = l.split(',').collect();
                for (j, v) in fields.iter().enumerate() {
                    if j > 0 {
                        out.push(b',');
                    }
                    match (&f.hex, j == k) {
                        (Some(h), true) => out.extend(hex(h)),
                        (None, true) => out.extend(f.value.as_bytes()),
                        _ => out.extend(v.as_bytes()),
                    }
                }
            } else {
                out.extend(l.as_bytes());
            }
        }
        bytes = out;
    }
    if let Some(a) = &e.append {
        bytes.extend(a.as_bytes());
    }
    std::fs::write(&path, bytes).map_err(|x| x.to_string())
}

/// Parquet tables or a manifest under `out/`: a failed command must not have written any.
fn outputs(dir: &Path) -> Vec<String> {
    let mut found = Vec::new();
    let mut stack = vec![dir.join("out")];
    while let Some(d) = stack.pop() {
        let Ok(rd) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in rd.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            if e.path().is_dir() {
                stack.push(e.path());
            } else if name.ends_with(".parquet") || name == "manifest.json" {
                found.push(e.path().display().to_string());
            }
        }
    }
    found
}

fn run_case(name: &str, case: &Case) -> Result<(), String> {
    let tmp = tempfile::tempdir().map_err(|e| e.to_string())?;
    let dir = tmp.path().join("case");
    copy_dir(&corpus().join("base"), &dir);
    for e in &case.edit {
        apply(&dir, e).map_err(|m| format!("edit failed: {m}"))?;
    }
    let out = Command::new(env!("CARGO_BIN_EXE_fsm"))
        .args(&case.args)
        .current_dir(&dir)
        .env("RUST_BACKTRACE", "0")
        .output()
        .map_err(|e| e.to_string())?;
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    let mut problems = Vec::new();
    match out.status.code() {
        None => problems.push(format!("killed by a signal ({:?})", out.status)),
        Some(c) if c != case.exit => problems.push(format!("exit {c}, expected {}", case.exit)),
        _ => {}
    }
    if stderr.contains("panicked") || stderr.contains("RUST_BACKTRACE") {
        problems.push("panicked".into());
    }
    for want in &case.expect {
        if !stderr.contains(want.as_str()) {
            problems.push(format!("stderr lacks `{want}`"));
        }
    }
    for want in &case.once {
        let n = stderr.matches(want.as_str()).count();
        if n != 1 {
            problems.push(format!("`{want}` printed {n} times, expected once"));
        }
    }
    if case.exit != 0 {
        let written = outputs(&dir);
        if !written.is_empty() {
            problems.push(format!("outputs written: {written:?}"));
        }
    }
    if problems.is_empty() {
        Ok(())
    } else {
        Err(format!(
            "{name} ({}): {}\n--- stderr ---\n{stderr}",
            case.fault,
            problems.join("; ")
        ))
    }
}

#[test]
fn every_bad_input_gives_its_error_without_panic() {
    let mut names: Vec<PathBuf> = std::fs::read_dir(corpus().join("cases"))
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    names.sort();
    assert!(names.len() >= 40, "the corpus has {} cases", names.len());
    // The unchanged base is valid: the corpus's faults are the edits, not the fixture.
    let ok = Case {
        fault: "none".into(),
        args: default_args(),
        expect: vec!["ingest".into()],
        once: vec![],
        exit: 0,
        edit: vec![],
    };
    run_case("base", &ok).unwrap();

    let mut failures = Vec::new();
    for path in &names {
        let name = path.file_stem().unwrap().to_string_lossy().into_owned();
        let text = std::fs::read_to_string(path).unwrap();
        let case: Case = match toml::from_str(&text) {
            Ok(c) => c,
            Err(e) => {
                failures.push(format!("{name}: case file does not parse: {e}"));
                continue;
            }
        };
        if let Err(f) = run_case(&name, &case) {
            failures.push(f);
        }
    }
    eprintln!("{} bad-input cases run", names.len());
    assert!(
        failures.is_empty(),
        "{} of {} cases misbehaved:\n\n{}",
        failures.len(),
        names.len(),
        failures.join("\n\n")
    );
}
