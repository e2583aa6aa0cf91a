//! `fsm export --csv`: every Parquet table of a run folder (scenarios included) as CSV, with the
//! data dictionary as `dictionary.csv`, for readers without Parquet. In the run folder it is the
//! `export` stage (`csv/`, recorded in the manifest; once exported, `fsm run` keeps it current);
//! elsewhere (`--to DIR`) the files land all together or not at all.

use std::path::{Path, PathBuf};

use super::error::PipelineError;
use super::runner::{Output, Run, StageReport};
use crate::layout;
use crate::table::{csv_bytes, read_parquet};

/// Folder of the CSV copies inside a run folder.
pub(crate) const CSV_DIR: &str = "csv";

/// Parquet tables under `dir` (relative, sorted), the CSV folder and hidden files left out.
pub fn tables_in(dir: &Path) -> Vec<String> {
    fn walk(root: &Path, d: &Path, out: &mut Vec<String>) {
        let Ok(rd) = std::fs::read_dir(d) else {
            return;
        };
        for e in rd.flatten() {
            let p = e.path();
            let name = e.file_name().to_string_lossy().into_owned();
            if name.starts_with('.') {
                continue;
            }
            if p.is_dir() {
                if d == root && name == CSV_DIR {
                    continue;
                }
                walk(root, &p, out);
            } else if name.ends_with(".parquet") {
                if let Ok(rel) = p.strip_prefix(root) {
                    out.push(rel.display().to_string());
                }
            }
        }
    }
    let mut out = Vec::new();
    walk(dir, dir, &mut out);
    out.sort();
    out
}

fn field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// The dictionary as CSV: table, column, type, unit, description.
pub(crate) fn dictionary_csv() -> Vec<u8> {
    let mut out = String::from("table,column,type,unit,description\n");
    if let Some(d) = crate::dictionary::dictionary() {
        for t in &d.tables {
            for c in &t.columns {
                out.push_str(&format!(
                    "{},{},{},{},{}\n",
                    field(&t.file),
                    field(&c.name),
                    c.dtype.name(),
                    field(&c.unit),
                    field(&c.description)
                ));
            }
        }
    }
    out.into_bytes()
}

/// Every table of `dir` as (CSV name relative to the CSV folder, bytes), and the dictionary.
pub(crate) fn csv_files(dir: &Path) -> Result<Vec<(String, Vec<u8>)>, PipelineError> {
    let mut out = Vec::new();
    for rel in tables_in(dir) {
        let path = dir.join(&rel);
        let mut df = read_parquet(&path)?;
        let bytes = csv_bytes(&mut df).map_err(|e| crate::table::TableError::polars(&path, e))?;
        out.push((format!("{}.csv", rel.trim_end_matches(".parquet")), bytes));
    }
    out.push((layout::DICTIONARY_CSV.to_string(), dictionary_csv()));
    Ok(out)
}

/// The export stage in a run folder: `csv/…`.
pub(crate) fn run_export(run: &mut Run) -> Result<StageReport, PipelineError> {
    let dir = run.out_dir().to_path_buf();
    let inputs: Vec<PathBuf> = tables_in(&dir).iter().map(|r| dir.join(r)).collect();
    let version = crate::dictionary::dictionary().map(|d| d.schema_version);
    run.stage("export", &inputs, &("csv", version), |_bar| {
        Ok(csv_files(&dir)?
            .into_iter()
            .map(|(rel, b)| (format!("{CSV_DIR}/{rel}"), Output::File(b)))
            .collect())
    })
}

/// Write the CSV copies of run folder `dir` into `to` (all files or none).
pub(crate) fn export_to(dir: &Path, to: &Path) -> Result<usize, PipelineError> {
    let files = csv_files(dir)?;
    let mut set = crate::table::OutputSet::new();
    for (rel, bytes) in &files {
        set.bytes(to.join(rel), bytes)?;
    }
    set.commit()?;
    Ok(files.len())
}
