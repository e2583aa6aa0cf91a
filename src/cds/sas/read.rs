//! Reading one SAS7BDAT or SAS transport (XPT, version 5/8) table into a raw frame with the
//! `polars-readstat-rs` reader: the requested columns under the requested names (numbers as
//! `f64`, text as `String`, empty text as null — as the CSV reader gives them), the SAS missing
//! code of every numeric column beside it (see [`super::missing`]), and the 1-based record
//! number.
//!
//! The crate reports SAS7BDAT special missing values (`.A`…`.Z`, `._`) as "informative nulls";
//! it reports system missing `.` as a plain null, so a null without a code is `.`. For XPT it
//! drops the codes, so they are read here from the fixed-width records directly (an XPT record
//! is `row_length` bytes at `data_offset`, a missing number is its code byte followed by zeros).

use polars::prelude::*;
use polars_readstat_rs::sas::xpt::{scan_xpt, XptColumnType};
use polars_readstat_rs::{
    read_xpt_metadata, InformativeNullColumns, InformativeNullMode, InformativeNullOpts,
    Sas7bdatReader, ScanOptions,
};
use std::path::{Path, PathBuf};

use super::missing::{missing_column, SasMissing};
use crate::cds::read::{RawReader, LINE};
use crate::cds::CdsError;

/// Suffix the crate gives its informative-null columns (never a NASS name: they are ≤ 8 chars).
const TAG_SUFFIX: &str = "__sas_tag";
/// XPT member header (v5 `MEMBER`, v8 `MEMBV8`): one per data set in the file.
const XPT_MEMBER: [&[u8]; 2] = [
    b"HEADER RECORD*******MEMBER  HEADER RECORD!!!!!!!",
    b"HEADER RECORD*******MEMBV8  HEADER RECORD!!!!!!!",
];
const XPT_LINE: usize = 80;

/// The SAS file formats.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SasFormat {
    Sas7bdat,
    Xport,
}

impl SasFormat {
    /// Lower-case extensions of each format.
    pub(crate) const SAS7BDAT_EXTENSIONS: &'static [&'static str] = &["sas7bdat"];
    pub(crate) const XPORT_EXTENSIONS: &'static [&'static str] = &["xpt"];

    /// The format of `path` by its extension (any case).
    pub fn of(path: &Path) -> Option<Self> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        if Self::SAS7BDAT_EXTENSIONS.contains(&ext.as_str()) {
            Some(SasFormat::Sas7bdat)
        } else if Self::XPORT_EXTENSIONS.contains(&ext.as_str()) {
            Some(SasFormat::Xport)
        } else {
            None
        }
    }

    fn describe(self) -> &'static str {
        match self {
            SasFormat::Sas7bdat => "a SAS7BDAT data set",
            SasFormat::Xport => "a SAS transport (XPT) file",
        }
    }
}

/// Errors reading a SAS file; each names the file.
#[derive(Debug, thiserror::Error)]
pub enum SasError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: not readable as {}: {message}", format.describe())]
    Corrupt {
        path: PathBuf,
        format: SasFormat,
        message: String,
    },
    #[error("{path}: the header gives {expected} rows but {found} could be read (truncated or corrupt file)")]
    RowCount {
        path: PathBuf,
        expected: usize,
        found: usize,
    },
    #[error("{path}: required column `{column}` is missing (the file has {available})")]
    MissingColumn {
        path: PathBuf,
        column: String,
        available: String,
    },
    #[error("{path}: holds {members} data sets; a NASS table file holds one")]
    MultipleMembers { path: PathBuf, members: usize },
    #[error("{path}: not a SAS file name (expected .sas7bdat or .xpt, any case)")]
    NotSas { path: PathBuf },
}

/// Read `columns` (NASS names, any case in the file) of the SAS table at `path`; the record
/// number goes in `line_column`.
pub fn read_sas(path: &Path, columns: &[&str], line_column: &str) -> Result<DataFrame, SasError> {
    match SasFormat::of(path) {
        Some(SasFormat::Sas7bdat) => read_sas7bdat(path, columns, line_column),
        Some(SasFormat::Xport) => read_xport(path, columns, line_column),
        None => Err(SasError::NotSas {
            path: path.to_path_buf(),
        }),
    }
}

/// The ingest's reader of `*.sas7bdat` and `*.xpt` tables (see [`read_sas`]).
pub struct SasReader;

impl RawReader for SasReader {
    fn extensions(&self) -> &'static [&'static str] {
        &["sas7bdat", "xpt"]
    }

    fn read(&self, path: &Path, columns: &[&str]) -> Result<DataFrame, CdsError> {
        Ok(read_sas(path, columns, LINE)?)
    }
}

fn corrupt(path: &Path, format: SasFormat, e: impl std::fmt::Display) -> SasError {
    SasError::Corrupt {
        path: path.to_path_buf(),
        format,
        message: e.to_string(),
    }
}

/// The file's names of `wanted`, matched case-insensitively.
fn match_names(path: &Path, header: &[String], wanted: &[&str]) -> Result<Vec<String>, SasError> {
    wanted
        .iter()
        .map(|w| {
            header
                .iter()
                .find(|h| h.trim().eq_ignore_ascii_case(w))
                .cloned()
                .ok_or_else(|| SasError::MissingColumn {
                    path: path.to_path_buf(),
                    column: (*w).to_string(),
                    available: if header.is_empty() {
                        "no columns".to_string()
                    } else {
                        header.join(", ")
                    },
                })
        })
        .collect()
}

fn read_sas7bdat(path: &Path, columns: &[&str], line: &str) -> Result<DataFrame, SasError> {
    let format = SasFormat::Sas7bdat;
    let reader = Sas7bdatReader::open(path).map_err(|e| corrupt(path, format, e))?;
    let meta = reader.metadata();
    let header: Vec<String> = meta.columns.iter().map(|c| c.name.clone()).collect();
    let names = match_names(path, &header, columns)?;
    let expected = meta.row_count;
    let tags = InformativeNullOpts {
        columns: InformativeNullColumns::Selected(names.clone()),
        mode: InformativeNullMode::SeparateColumn {
            suffix: TAG_SUFFIX.to_string(),
        },
        use_value_labels: false,
    };
    let df = reader
        .read()
        .with_columns(names.clone())
        .preserve_order(true)
        .missing_string_as_null(true)
        .informative_nulls(Some(tags))
        .finish()
        .map_err(|e| corrupt(path, format, e))?;
    if df.height() != expected {
        return Err(SasError::RowCount {
            path: path.to_path_buf(),
            expected,
            found: df.height(),
        });
    }
    let mut out = Vec::with_capacity(2 * columns.len() + 1);
    for (name, want) in names.iter().zip(columns) {
        let value = df
            .column(name)
            .map_err(|e| corrupt(path, format, e))?
            .clone();
        let numeric = !matches!(value.dtype(), DataType::String);
        let tag = numeric
            .then(|| df.column(&format!("{name}{TAG_SUFFIX}")).ok().cloned())
            .flatten();
        if numeric {
            let codes =
                sas7bdat_codes(&value, tag.as_ref()).map_err(|e| corrupt(path, format, e))?;
            out.push(value.with_name((*want).into()));
            out.push(Column::new(missing_column(want).into(), codes));
        } else {
            out.push(value.with_name((*want).into()));
        }
    }
    out.push(record_numbers(line, df.height()));
    DataFrame::new_infer_height(out).map_err(|e| corrupt(path, format, e))
}

/// The SAS missing code of each row of a numeric column: the crate's informative-null tag, or
/// `.` for a null without one.
fn sas7bdat_codes(value: &Column, tag: Option<&Column>) -> PolarsResult<Vec<Option<String>>> {
    let is_null = value.is_null();
    let tags = tag.map(|t| t.str().cloned()).transpose()?;
    Ok(is_null
        .iter()
        .enumerate()
        .map(|(i, null)| {
            if null != Some(true) {
                return None;
            }
            let code = tags
                .as_ref()
                .and_then(|t| t.get(i))
                .and_then(SasMissing::parse)
                .unwrap_or(SasMissing::SYSTEM);
            Some(code.code())
        })
        .collect())
}

fn read_xport(path: &Path, columns: &[&str], line: &str) -> Result<DataFrame, SasError> {
    let format = SasFormat::Xport;
    let bytes = std::fs::read(path).map_err(|source| SasError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    if bytes.len() % XPT_LINE != 0 {
        return Err(corrupt(
            path,
            format,
            format!(
                "{} bytes is not a whole number of {XPT_LINE}-byte records (truncated?)",
                bytes.len()
            ),
        ));
    }
    let meta = read_xpt_metadata(path).map_err(|e| corrupt(path, format, e))?;
    // Header records start on 80-byte boundaries.
    let members = bytes
        .chunks_exact(XPT_LINE)
        .filter(|r| XPT_MEMBER.iter().any(|m| r.starts_with(m)))
        .count();
    if members > 1 {
        return Err(SasError::MultipleMembers {
            path: path.to_path_buf(),
            members,
        });
    }
    let header: Vec<String> = meta.columns.iter().map(|c| c.name.clone()).collect();
    let names = match_names(path, &header, columns)?;
    let opts = ScanOptions {
        preserve_order: Some(true),
        missing_string_as_null: Some(true),
        ..ScanOptions::default()
    };
    let df = scan_xpt(path, opts)
        .and_then(|lf| {
            lf.select(names.iter().map(|n| col(n.as_str())).collect::<Vec<_>>())
                .collect()
        })
        .map_err(|e| corrupt(path, format, e))?;
    let rows = df.height();
    let data = usize::try_from(meta.data_offset).unwrap_or(usize::MAX);
    if meta.row_length == 0 || data.saturating_add(rows * meta.row_length) > bytes.len() {
        return Err(corrupt(
            path,
            format,
            "records run past the end of the file",
        ));
    }
    let mut out = Vec::with_capacity(2 * columns.len() + 1);
    for (name, want) in names.iter().zip(columns) {
        let value = df
            .column(name)
            .map_err(|e| corrupt(path, format, e))?
            .clone();
        let spec = meta
            .columns
            .iter()
            .find(|c| &c.name == name)
            .ok_or_else(|| corrupt(path, format, format!("column {name} has no layout")))?;
        let numeric = spec.col_type == XptColumnType::Numeric;
        out.push(value.clone().with_name((*want).into()));
        if !numeric {
            continue;
        }
        let (start, width) = (spec.row_offset, spec.storage_width);
        if width == 0 || start + width > meta.row_length {
            return Err(corrupt(
                path,
                format,
                format!("column {name} lies outside the record"),
            ));
        }
        let codes: Vec<Option<String>> = value
            .is_null()
            .iter()
            .enumerate()
            .map(|(r, null)| {
                (null == Some(true)).then(|| {
                    let at = data + r * meta.row_length + start;
                    xpt_missing(&bytes[at..at + width])
                        .unwrap_or(SasMissing::SYSTEM)
                        .code()
                })
            })
            .collect();
        out.push(Column::new(missing_column(want).into(), codes));
    }
    out.push(record_numbers(line, rows));
    DataFrame::new_infer_height(out).map_err(|e| corrupt(path, format, e))
}

/// The missing code of an XPT number: a code byte (`.`, `A`–`Z`, `_`) then zero bytes.
fn xpt_missing(cell: &[u8]) -> Option<SasMissing> {
    let (&first, rest) = cell.split_first()?;
    if !rest.iter().all(|&b| b == 0) || first.is_ascii_lowercase() {
        return None;
    }
    SasMissing::from_tag(first)
}

fn record_numbers(name: &str, n: usize) -> Column {
    Column::new(name.into(), (1..=n as i64).collect::<Vec<_>>())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn formats_by_extension_any_case() {
        assert_eq!(
            SasFormat::of(Path::new("a/GV.SAS7BDAT")),
            Some(SasFormat::Sas7bdat)
        );
        assert_eq!(
            SasFormat::of(Path::new("oa2005.Xpt")),
            Some(SasFormat::Xport)
        );
        assert_eq!(SasFormat::of(Path::new("oa2005.csv")), None);
        assert_eq!(SasFormat::of(Path::new("sas7bdat")), None);
    }

    #[test]
    fn xpt_missing_codes() {
        assert_eq!(xpt_missing(b".\0\0\0\0\0\0\0"), Some(SasMissing::SYSTEM));
        assert_eq!(
            xpt_missing(b"U\0\0\0\0\0\0\0").map(|c| c.code()),
            Some(".U".into())
        );
        assert_eq!(xpt_missing(b"_\0\0").map(|c| c.code()), Some("._".into()));
        // A number whose first byte happens to be a letter has non-zero mantissa bytes.
        assert_eq!(xpt_missing(b"A\x10\0\0\0\0\0\0"), None);
        assert_eq!(xpt_missing(b"a\0\0\0\0\0\0\0"), None);
        assert_eq!(xpt_missing(b""), None);
    }

    #[test]
    fn unreadable_files_name_the_file() {
        let dir = tempfile::tempdir().unwrap();
        for name in ["gv2005.sas7bdat", "GV2005.XPT"] {
            let p = dir.path().join(name);
            std::fs::write(&p, vec![b'x'; 800]).unwrap();
            let e = read_sas(&p, &["PSU"], "__line").unwrap_err().to_string();
            assert!(e.contains(name) && e.contains("not readable as"), "{e}");
        }
        let p = dir.path().join("gv2005.csv");
        assert!(matches!(
            read_sas(&p, &[], "__line"),
            Err(SasError::NotSas { .. })
        ));
    }
}
