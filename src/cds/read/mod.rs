//! Raw CDS tables: finding `gvYYYY` / `veYYYY` / `oaYYYY` files in a folder and reading them into
//! raw frames. A raw frame holds the columns the ingest needs, under their NASS names, in
//! whatever type the source has (text for CSV, numbers for Parquet or SAS), plus [`LINE`]: the
//! line (CSV) or record number (other formats) a person would look up in the source. Typing and
//! validation happen once, downstream, for every format ([`super::typing`]).
//!
//! A format is a [`RawReader`]; [`READERS`] lists them. Another format (SAS7BDAT, XPT) plugs in
//! by implementing the trait and adding itself to the list. [`layout`] finds the tables in
//! NHTSA's per-year folders.

mod csv;
pub(crate) mod layout;
mod parquet;

pub use self::csv::CsvReader;
pub(crate) use self::parquet::ParquetReader;
pub(crate) use crate::delimited::LineCounts;

use polars::prelude::DataFrame;
use std::path::{Path, PathBuf};

use super::CdsError;

/// Name of the source line/record number column of a raw frame.
pub(crate) const LINE: &str = "__line";

/// The three NASS CDS tables the ingest reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum TableKind {
    /// General Vehicle: one row per vehicle.
    Gv,
    /// Vehicle Exterior: one row per inspected vehicle.
    Ve,
    /// Occupant Assessment: one row per occupant.
    Oa,
}

impl TableKind {
    pub const ALL: [TableKind; 3] = [TableKind::Gv, TableKind::Ve, TableKind::Oa];

    /// File-name prefix and the `table` value of the ledger and quarantine.
    pub fn name(self) -> &'static str {
        match self {
            TableKind::Gv => "gv",
            TableKind::Ve => "ve",
            TableKind::Oa => "oa",
        }
    }
}

/// A raw frame and, for text formats, where each line of the file went.
#[derive(Debug, Clone)]
pub struct RawTable {
    pub frame: DataFrame,
    pub lines: Option<LineCounts>,
}

/// A reader of one file format.
pub trait RawReader: Send + Sync {
    /// Lower-case file extensions (without the dot) this reader handles.
    fn extensions(&self) -> &'static [&'static str];
    /// Read `columns` (NASS names, matched case-insensitively and returned under these names)
    /// and [`LINE`]. Text values come trimmed, with missing values (`NA`, empty) as null. A missing column, a malformed file or a value that cannot be represented is
    /// an error naming the file, line and column.
    fn read(&self, path: &Path, columns: &[&str]) -> Result<DataFrame, CdsError>;
    /// [`Self::read`] with the file's line accounting (text formats; `None` for record formats).
    fn read_table(&self, path: &Path, columns: &[&str]) -> Result<RawTable, CdsError> {
        Ok(RawTable {
            frame: self.read(path, columns)?,
            lines: None,
        })
    }
}

/// The formats the ingest reads, in order of preference.
pub(crate) static READERS: &[&dyn RawReader] =
    &[&CsvReader, &ParquetReader, &crate::cds::sas::SasReader];

/// One raw table file.
#[derive(Debug, Clone)]
pub(crate) struct SourceFile {
    pub(crate) table: TableKind,
    pub(crate) year: u16,
    pub(crate) path: PathBuf,
    reader: usize,
}

impl SourceFile {
    pub(crate) fn reader(&self) -> &'static dyn RawReader {
        READERS[self.reader]
    }

    pub(crate) fn read_table(&self, columns: &[&str]) -> Result<RawTable, CdsError> {
        self.reader().read_table(&self.path, columns)
    }
}

/// Parse `gv2005.csv`, `OA2011.Parquet`, … into (table, year, reader index).
fn classify(name: &str) -> Option<(TableKind, u16, usize)> {
    let lower = name.to_ascii_lowercase();
    let (stem, ext) = lower.rsplit_once('.')?;
    let reader = READERS.iter().position(|r| r.extensions().contains(&ext))?;
    if stem.len() != 6 || !stem.is_char_boundary(2) {
        return None;
    }
    let (prefix, digits) = stem.split_at(2);
    let table = TableKind::ALL.into_iter().find(|t| t.name() == prefix)?;
    if !digits.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    Some((table, digits.parse().ok()?, reader))
}

/// The files of `years` in `dir`, ordered by year then table (GV, VE, OA).
pub(crate) fn find_files(dir: &Path, years: &[u16]) -> Result<Vec<SourceFile>, CdsError> {
    let entries = std::fs::read_dir(dir).map_err(|e| CdsError::io(dir, e))?;
    let mut found: Vec<SourceFile> = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|e| CdsError::io(dir, e))?;
        let Some(name) = entry.file_name().to_str().map(str::to_string) else {
            continue;
        };
        if let Some((table, year, reader)) = classify(&name) {
            if years.contains(&year) {
                found.push(SourceFile {
                    table,
                    year,
                    path: entry.path(),
                    reader,
                });
            }
        }
    }
    // NHTSA's per-year folders (`2005/GV.SAS7BDAT`, …).
    for f in layout::year_folder_files(dir, years)? {
        let ext = f.extension.as_str();
        if let Some(reader) = READERS.iter().position(|r| r.extensions().contains(&ext)) {
            found.push(SourceFile {
                table: f.table,
                year: f.year,
                path: f.path,
                reader,
            });
        }
    }
    let mut out = Vec::new();
    for &year in years {
        for table in TableKind::ALL {
            let mut hits: Vec<&SourceFile> = found
                .iter()
                .filter(|f| f.table == table && f.year == year)
                .collect();
            hits.sort_by(|a, b| a.path.cmp(&b.path));
            match hits.as_slice() {
                [] => {
                    return Err(CdsError::MissingTable {
                        dir: dir.to_path_buf(),
                        table: table.name(),
                        year,
                    })
                }
                [one] => out.push((*one).clone()),
                many => {
                    return Err(CdsError::AmbiguousTable {
                        dir: dir.to_path_buf(),
                        table: table.name(),
                        year,
                        files: many.iter().map(|f| f.path.clone()).collect(),
                    })
                }
            }
        }
    }
    Ok(out)
}

/// Match required column names case-insensitively against a file's header.
pub(crate) fn match_columns(
    path: &Path,
    header: &[String],
    wanted: &[&str],
) -> Result<Vec<usize>, CdsError> {
    wanted
        .iter()
        .map(|w| {
            header
                .iter()
                .position(|h| h.trim().eq_ignore_ascii_case(w))
                .ok_or_else(|| CdsError::MissingColumn {
                    path: path.to_path_buf(),
                    column: (*w).to_string(),
                })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn file_names_are_case_insensitive_and_strict() {
        assert_eq!(classify("gv2005.csv"), Some((TableKind::Gv, 2005, 0)));
        assert_eq!(classify("OA2011.CSV"), Some((TableKind::Oa, 2011, 0)));
        assert_eq!(classify("Ve2004.parquet"), Some((TableKind::Ve, 2004, 1)));
        assert_eq!(classify("gv2005.csv.bak"), None);
        assert_eq!(classify("gv05.csv"), None);
        assert_eq!(classify("xx2005.csv"), None);
        assert_eq!(classify("codebook-2015.csv"), None);
    }

    #[test]
    fn missing_and_ambiguous_tables_are_errors() {
        let dir = tempfile::tempdir().unwrap();
        for f in ["gv2005.csv", "ve2005.csv"] {
            std::fs::write(dir.path().join(f), "x\n").unwrap();
        }
        let e = find_files(dir.path(), &[2005]).unwrap_err().to_string();
        assert!(e.contains("no oa table for accident year 2005"), "{e}");
        std::fs::write(dir.path().join("oa2005.csv"), "x\n").unwrap();
        assert_eq!(find_files(dir.path(), &[2005]).unwrap().len(), 3);
        std::fs::write(dir.path().join("OA2005.parquet"), "x").unwrap();
        let e = find_files(dir.path(), &[2005]).unwrap_err().to_string();
        assert!(e.contains("more than one oa table"), "{e}");
    }
}
