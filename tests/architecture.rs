//! The library's layers, held against its imports: a module may use modules on lower floors
//! only, so the stages stay readable from the ground up and none can reach into the one that
//! drives it. `docs/architecture.md` explains the floors; this table is the rule it states.

use std::collections::BTreeMap;
use std::path::Path;

use crate::common;

/// Each top-level module of `src/` and its floor (0 = the ground floor).
const FLOORS: &[(&str, u8)] = &[
    // shared vocabulary and tools, depending on nothing of ours
    ("domain", 0),
    ("years", 0),
    ("dictionary", 0),
    ("chart", 0),
    ("layout", 0),
    ("optim", 0),
    ("delimited", 0),
    // typed tables on disk, the dummy family
    ("table", 1),
    ("dummy", 1),
    // field statistics (ingest, statistics)
    ("cds", 2),
    ("stats", 2),
    ("field_fit", 3),
    // physics and injury, and harm over the field weights
    ("harm", 4),
    ("vehicle", 4),
    ("injury", 4),
    ("occupant", 5),
    ("uncertainty", 5),
    ("report", 6),
    ("pipeline", 7),
    ("cmd", 8),
    ("cli", 9),
];

/// The top-level module a source file belongs to (`src/cds/read/csv.rs` → `cds`).
fn module_of(rel: &Path) -> Option<String> {
    let mut parts = rel.iter().map(|p| p.to_string_lossy().to_string());
    let first = parts.next()?;
    Some(first.trim_end_matches(".rs").to_string())
}

/// `crate::x` paths in code, comments left out (a doc link is not an import).
fn crate_paths(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    for line in text.lines() {
        let code = line.split("//").next().unwrap_or("");
        let mut rest = code;
        while let Some(i) = rest.find("crate::") {
            let after = &rest[i + "crate::".len()..];
            let name: String = after
                .chars()
                .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                .collect();
            if !name.is_empty() {
                out.push(name);
            }
            rest = after;
        }
    }
    out
}

fn rust_files(dir: &Path, out: &mut Vec<std::path::PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

#[test]
fn no_module_imports_a_module_above_it() {
    let floors: BTreeMap<&str, u8> = FLOORS.iter().copied().collect();
    let src = common::project_path("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    let mut upward = Vec::new();
    let mut unknown = Vec::new();
    for f in &files {
        let rel = f.strip_prefix(&src).unwrap();
        let Some(module) = module_of(rel) else {
            continue;
        };
        if module == "lib" || module == "main" {
            continue;
        }
        let Some(&floor) = floors.get(module.as_str()) else {
            unknown.push(rel.display().to_string());
            continue;
        };
        for used in crate_paths(&std::fs::read_to_string(f).unwrap()) {
            if used == module {
                continue;
            }
            match floors.get(used.as_str()) {
                Some(&to) if to >= floor => upward.push(format!(
                    "{} ({module}, floor {floor}) uses crate::{used} (floor {to})",
                    rel.display()
                )),
                Some(_) => {}
                None => unknown.push(format!("{} uses crate::{used}", rel.display())),
            }
        }
    }
    assert!(
        unknown.is_empty(),
        "modules missing from the floor table (add them to FLOORS and docs/architecture.md):\n{}",
        unknown.join("\n")
    );
    assert!(
        upward.is_empty(),
        "imports that run sideways or up:\n{}",
        upward.join("\n")
    );
}

#[test]
fn the_check_sees_imports_and_skips_comments() {
    let text = "use crate::stats::x;\n// crate::pipeline in a comment\nlet a = crate::chart::f(crate::layout::B);\n";
    assert_eq!(crate_paths(text), vec!["stats", "chart", "layout"]);
    assert_eq!(
        module_of(Path::new("cds/read/csv.rs")).as_deref(),
        Some("cds")
    );
    assert_eq!(module_of(Path::new("chart.rs")).as_deref(), Some("chart"));
}
