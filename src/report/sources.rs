//! The report's inputs: tables and files of a run's output folder, each optional. A table that is
//! missing or unreadable becomes a note in the report, never a failure.

use polars::prelude::DataFrame;
use std::path::{Path, PathBuf};

use super::frame::{Res, Unavailable};
use crate::layout;

pub(crate) struct Sources {
    pub(crate) dir: PathBuf,
}

impl Sources {
    pub(crate) fn new(dir: &Path) -> Self {
        Sources {
            dir: dir.to_path_buf(),
        }
    }

    /// A Parquet table relative to the folder, or why it is not available.
    pub(crate) fn table(&self, rel: &str) -> Res<DataFrame> {
        let path = self.dir.join(rel);
        if !path.exists() {
            return Err(Unavailable::Missing {
                rel: rel.to_string(),
                dir: self.dir.clone(),
            });
        }
        crate::table::read_parquet(&path).map_err(|source| Unavailable::Unreadable {
            rel: rel.to_string(),
            source,
        })
    }

    pub(crate) fn text(&self, rel: &str) -> Res<String> {
        let path = self.dir.join(rel);
        std::fs::read_to_string(&path).map_err(|source| Unavailable::Text {
            rel: rel.to_string(),
            source,
        })
    }

    /// SVG files directly in the folder, sorted by name.
    pub(crate) fn svg_files(&self) -> Vec<String> {
        let mut out: Vec<String> = std::fs::read_dir(&self.dir)
            .map(|rd| {
                rd.filter_map(|e| e.ok())
                    .map(|e| e.file_name().to_string_lossy().into_owned())
                    .filter(|n| n.ends_with(".svg") && !n.starts_with('.'))
                    .collect()
            })
            .unwrap_or_default();
        out.sort();
        out
    }

    /// Scenario folders (`scenarios/<name>/`), sorted.
    pub(crate) fn scenario_dirs(&self) -> Vec<String> {
        let mut out: Vec<String> = std::fs::read_dir(self.dir.join(layout::SCENARIOS_DIR))
            .map(|rd| {
                rd.filter_map(|e| e.ok())
                    .filter(|e| e.path().is_dir())
                    .map(|e| e.file_name().to_string_lossy().into_owned())
                    .collect()
            })
            .unwrap_or_default();
        out.sort();
        out
    }
}
