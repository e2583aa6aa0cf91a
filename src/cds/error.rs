//! Errors of the ingest stage. A file that cannot be read as a table at all stops the stage with
//! an error naming the file, line and column; a row that merely cannot be used is quarantined
//! instead (see [`super::quarantine`]).

use polars::prelude::PolarsError;
use std::path::PathBuf;

use crate::delimited::ExportError;

#[derive(Debug, thiserror::Error)]
pub enum CdsError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{dir}: no {table} table for accident year {year} (looked for {table}{year}.csv, .parquet, .sas7bdat or .xpt, or {table}.* in a folder named for {year}; any case)")]
    MissingTable {
        dir: PathBuf,
        table: &'static str,
        year: u16,
    },
    #[error("{dir}: more than one {table} table for {year}: {}", files.iter().map(|f| f.display().to_string()).collect::<Vec<_>>().join(", "))]
    AmbiguousTable {
        dir: PathBuf,
        table: &'static str,
        year: u16,
        files: Vec<PathBuf>,
    },
    /// A `*.csv` table that is not a well-formed export: the scanner's structural faults (not
    /// valid UTF-8, empty, a ragged row, an unclosed quote), each naming file, line and column.
    #[error(transparent)]
    Export(ExportError),
    /// The scanner's line accounting does not add up: a bug of the scanner, not the file's.
    #[error("ingest: {0}")]
    ExportBug(#[source] ExportError),
    #[error("{path}: the {table} table of accident year {year} has a header but no data rows; if the year is meant to have no data, list it in `input.allow_empty_years`")]
    EmptyTable {
        path: PathBuf,
        table: &'static str,
        year: u16,
    },
    #[error("{path}: accident year {year} has no in-scope occupant ({summary}); if that is expected, list the year in `input.allow_empty_years`")]
    EmptyYear {
        path: PathBuf,
        year: u16,
        summary: String,
    },
    #[error("{path}, line 1: required column `{column}` is missing")]
    MissingColumn { path: PathBuf, column: String },
    #[error(
        "{path}, line {line}, column `{column}`: wrong type: expected {expected}, found {found}"
    )]
    WrongType {
        path: PathBuf,
        line: u64,
        column: String,
        expected: &'static str,
        found: String,
    },
    #[error("{path}: {source}")]
    Polars {
        path: PathBuf,
        #[source]
        source: PolarsError,
    },
    #[error(transparent)]
    Sas(#[from] super::sas::SasError),
    #[error("ingest: {0}")]
    Internal(String),
    /// Writing the synthetic sample's files.
    #[error("ingest: {0}")]
    Write(#[source] crate::table::TableError),
    #[error("subset settings: {0}")]
    Settings(String),
    #[error("subset settings: {0}")]
    MissingCodes(#[source] super::sas::missing::MissingTableError),
    #[error("ledger does not balance for {table} {year}: read {read}, accounted {accounted}")]
    Unbalanced {
        table: String,
        year: i32,
        read: i64,
        accounted: i64,
    },
}

impl CdsError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        CdsError::Io {
            path: path.into(),
            source,
        }
    }
    pub(crate) fn polars(path: impl Into<PathBuf>, source: PolarsError) -> Self {
        CdsError::Polars {
            path: path.into(),
            source,
        }
    }
}

/// The scanner's faults of a file are the file's ([`CdsError::Export`]); its own accounting that
/// does not add up is a bug ([`CdsError::ExportBug`]).
impl From<ExportError> for CdsError {
    fn from(e: ExportError) -> Self {
        match e {
            ExportError::Unbalanced { .. } => CdsError::ExportBug(e),
            e => CdsError::Export(e),
        }
    }
}

/// Polars errors of the in-memory pipeline (not tied to one file).
impl From<PolarsError> for CdsError {
    fn from(e: PolarsError) -> Self {
        CdsError::Internal(e.to_string())
    }
}
