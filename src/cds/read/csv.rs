//! The ingest's reader of `*.csv` tables: NHTSA's SAS exports, scanned by
//! [`crate::delimited::export`] (structure check, the needed columns, line accounting), with SAS
//! missing values written as `NA` (and empty fields) read as null. Values stay text here; typing
//! happens downstream for every format.

use polars::prelude::*;
use std::borrow::Cow;
use std::path::Path;

use super::{match_columns, RawReader, RawTable, LINE};
use crate::cds::codebook::MISSING_TOKENS;
use crate::cds::CdsError;
use crate::delimited::{read_export, unquote};

/// Reader of `*.csv` tables.
pub struct CsvReader;

impl RawReader for CsvReader {
    fn extensions(&self) -> &'static [&'static str] {
        &["csv"]
    }

    fn read(&self, path: &Path, columns: &[&str]) -> Result<DataFrame, CdsError> {
        Ok(self.read_table(path, columns)?.frame)
    }

    fn read_table(&self, path: &Path, columns: &[&str]) -> Result<RawTable, CdsError> {
        let bytes = std::fs::read(path).map_err(|e| CdsError::io(path, e))?;
        let export = read_export(path, &bytes, |header| match_columns(path, header, columns))?;
        let mut out = Vec::with_capacity(columns.len() + 1);
        for (k, name) in columns.iter().enumerate() {
            let values: Vec<Option<Cow<str>>> = export.raw_column(k).map(value).collect();
            let values: Vec<Option<&str>> = values.iter().map(|v| v.as_deref()).collect();
            out.push(Column::new((*name).into(), values));
        }
        out.push(Column::new(LINE.into(), export.record_lines));
        let frame = DataFrame::new_infer_height(out).map_err(|e| CdsError::polars(path, e))?;
        Ok(RawTable {
            frame,
            lines: Some(export.lines),
        })
    }
}

/// A field's value: quotes removed, missing tokens as `None`.
fn value(field: &str) -> Option<Cow<'_, str>> {
    let v = unquote(field);
    if MISSING_TOKENS.contains(&v.trim()) {
        None
    } else {
        Some(v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn missing_tokens_are_null_and_quotes_come_off() {
        assert_eq!(value("NA"), None);
        assert_eq!(value("\"\""), None);
        assert_eq!(value(" NA "), None);
        assert_eq!(value("\"a\"\"b\"").as_deref(), Some("a\"b"));
        assert_eq!(value("\"NAME\"").as_deref(), Some("NAME"));
    }

    #[test]
    fn structure_errors_keep_the_ingest_messages() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("oa2005.csv");
        std::fs::write(&p, b"\"\",\"A\",\"B\"\n\"1\",1,2\n\"2\",1\n").unwrap();
        let e = CsvReader.read(&p, &["A", "B"]).unwrap_err();
        assert!(
            matches!(
                e,
                CdsError::Export(crate::delimited::ExportError::RaggedRow { line: 3, ref column, .. })
                    if column == "B"
            ),
            "{e}"
        );
        std::fs::write(&p, b"\"\",\"A\",\"B\"\n\"1\",x,\xff\n").unwrap();
        let e = CsvReader.read(&p, &["A"]).unwrap_err().to_string();
        assert!(e.contains("line 2, column B: not valid UTF-8"), "{e}");
        let e = CsvReader.read(&p, &["C"]).unwrap_err().to_string();
        assert!(e.contains("required column `C` is missing"), "{e}");
    }
}
