//! Delimited text: the one place the crate reads comma-separated files.
//!
//! - [`export`]: NASS CDS tables as NHTSA's SAS exporter writes them (the ingest's GV/VE/OA
//!   files): one pass over the bytes checks the structure, cuts out the wanted columns and
//!   accounts for every physical line ([`LineCounts`]). A hand-written state machine, not the
//!   `csv` crate: see that module for why.
//! - [`records`]: small files of numbers (signals, pulses: `time,value` columns) through the
//!   `csv` crate, each record with its line, so a bad value is named by file, line and column.
//! - [`read_frame`]: tables with a header row into a Polars frame (training data, fixtures).

pub(crate) mod export;
pub(crate) mod records;

use polars::prelude::*;
use std::path::{Path, PathBuf};

pub use export::ExportError;
pub(crate) use export::{read_export, unquote};
pub(crate) use records::Records;

/// Where the physical lines of a text file went (header = 1 + its quoted line breaks).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LineCounts {
    /// Lines of the file: its newlines, plus one for a last line without a newline.
    pub physical: u64,
    /// Lines of the header row.
    pub(crate) header: u64,
    /// Records, each counted on its first line (= rows read).
    pub records: u64,
    /// Further lines of records whose quoted fields hold line breaks.
    pub(crate) continuation: u64,
    /// Blank lines after the last record.
    pub blank: u64,
}

impl LineCounts {
    /// Every line is one of the kinds.
    pub fn balances(&self) -> bool {
        self.physical == self.header + self.records + self.continuation + self.blank
    }
}

/// A small file ([`records`]) that cannot be read as asked; every variant names the file.
#[derive(Debug, thiserror::Error)]
pub(crate) enum DelimitedError {
    #[error("cannot read {path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// One field of a record.
    #[error("{path}: {field}")]
    Field { path: PathBuf, field: FieldError },
    #[error("{path}: {source}")]
    Csv {
        path: PathBuf,
        #[source]
        source: csv::Error,
    },
}

/// A field of a small file that is not what the reader asked for, by line and column.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("line {line}, column `{column}`: {problem}")]
pub(crate) struct FieldError {
    pub(crate) line: u64,
    pub(crate) column: String,
    pub(crate) problem: FieldProblem,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub(crate) enum FieldProblem {
    #[error("`{0}` is not a number")]
    NotANumber(String),
    #[error("missing (the row has {found} fields)")]
    Missing { found: usize },
    #[error("`{0}` is not a finite number")]
    NotFinite(f64),
    #[error("not valid UTF-8")]
    NotUtf8,
}

/// A table with a header row, typed by Polars' inference over all rows; `null_tokens` (when
/// not empty) are read as null in every column.
pub(crate) fn read_frame(path: &Path, null_tokens: &[&str]) -> PolarsResult<DataFrame> {
    let mut options = CsvReadOptions::default()
        .with_has_header(true)
        .with_infer_schema_length(None);
    if !null_tokens.is_empty() {
        let nulls = NullValues::AllColumns(null_tokens.iter().map(|t| (*t).into()).collect());
        options = options.map_parse_options(|o| {
            o.with_null_values(Some(nulls.clone()))
                .with_missing_is_null(true)
        });
    }
    options
        .try_into_reader_with_file_path(Some(path.to_path_buf()))
        .and_then(|r| r.finish())
}
