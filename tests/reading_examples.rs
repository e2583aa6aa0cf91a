//! The "Reading the outputs" examples of the data dictionary (`docs/data-dictionary.md`) are
//! the files in `examples/read_outputs/`, and they run on a run folder: the Python ones where
//! `duckdb`, `pyarrow` and `pandas` import (`FSM_REQUIRE_READERS=1`, as in `.ci/run`, makes
//! their absence an error), the R one where R's `arrow` loads.

use crate::common;

use std::process::Command;

const EXAMPLES: [&str; 3] = [
    "examples/read_outputs/duckdb_query.py",
    "examples/read_outputs/pyarrow_pandas.py",
    "examples/read_outputs/arrow.R",
];

#[test]
fn the_docs_show_the_example_files() {
    let docs: Vec<(std::path::PathBuf, String)> = common::markdown_docs()
        .into_iter()
        .map(|p| {
            let text = std::fs::read_to_string(&p).unwrap();
            (p, text)
        })
        .collect();
    for f in EXAMPLES {
        let begin = format!("<!-- example: {f} -->\n");
        let (path, at) = docs
            .iter()
            .find_map(|(p, text)| text.find(&begin).map(|at| (p, &text[at..])))
            .unwrap_or_else(|| panic!("no document has an example block for {f}"));
        let rest = &at[begin.len()..];
        let body = rest.split_once('\n').unwrap().1;
        let code = &body[..body.find("```\n<!-- /example -->").expect("closed block")];
        let file = std::fs::read_to_string(common::project_path(f)).unwrap();
        assert_eq!(
            code,
            file,
            "{}'s block of {f} differs from the file",
            path.display()
        );
    }
}

fn available(cmd: &str, args: &[&str]) -> bool {
    Command::new(cmd)
        .args(args)
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false)
}

#[test]
fn the_examples_run_on_a_run_folder() {
    let python = available("python3", &["-c", "import duckdb, pyarrow, pandas"]);
    let r = available("Rscript", &["-e", "library(arrow)"]);
    if !python {
        if std::env::var("FSM_REQUIRE_READERS").as_deref() == Ok("1") {
            panic!("FSM_REQUIRE_READERS=1 but python3 cannot import duckdb, pyarrow and pandas");
        }
        common::skipped(
            "python3 with duckdb, pyarrow and pandas not found (FSM_REQUIRE_READERS=1 fails instead)",
        );
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let pipeline = common::small_pipeline(tmp.path(), 150);
    let st = Command::new(env!("CARGO_BIN_EXE_fsm"))
        .args(["run", "--quiet"])
        .arg(&pipeline)
        .status()
        .unwrap();
    assert!(st.success());
    let out = tmp.path().join("out");
    let run = |cmd: &str, f: &str| {
        let o = Command::new(cmd)
            .arg(common::project_path(f))
            .arg(&out)
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "{f} failed:\n{}\n{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        );
    };
    run("python3", EXAMPLES[0]);
    run("python3", EXAMPLES[1]);
    if r {
        run("Rscript", EXAMPLES[2]);
    } else {
        common::skipped("R with the arrow package not found: the R example was not run");
    }
}
