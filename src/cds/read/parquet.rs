//! Parquet tables with the CSV exports' column names. Values keep their stored types (numbers or
//! text); [`LINE`] is the 1-based record number.

use polars::prelude::*;
use std::fs::File;
use std::path::Path;

use super::{match_columns, RawReader, LINE};
use crate::cds::codebook::MISSING_TOKENS;
use crate::cds::CdsError;

/// Text trimmed, missing tokens as null (the reader contract); other types unchanged.
fn trimmed(c: Column) -> Column {
    match c.str() {
        Ok(ca) => {
            let v: StringChunked = ca
                .iter()
                .map(|v| v.map(str::trim).filter(|s| !MISSING_TOKENS.contains(s)))
                .collect();
            v.into_series().into_column()
        }
        Err(_) => c,
    }
}

/// Reader of `*.parquet` tables.
pub(crate) struct ParquetReader;

impl RawReader for ParquetReader {
    fn extensions(&self) -> &'static [&'static str] {
        &["parquet", "pq"]
    }

    fn read(&self, path: &Path, columns: &[&str]) -> Result<DataFrame, CdsError> {
        let open = || File::open(path).map_err(|e| CdsError::io(path, e));
        let mut reader = polars::prelude::ParquetReader::new(open()?);
        let schema = reader.schema().map_err(|e| CdsError::polars(path, e))?;
        let header: Vec<String> = schema.iter_names().map(|n| n.to_string()).collect();
        let idx = match_columns(path, &header, columns)?;
        let names: Vec<String> = idx.iter().map(|&i| header[i].clone()).collect();
        let mut df = polars::prelude::ParquetReader::new(open()?)
            .with_columns(Some(names.clone()))
            .finish()
            .map_err(|e| CdsError::polars(path, e))?;
        let mut out = Vec::with_capacity(columns.len() + 1);
        for (name, want) in names.iter().zip(columns) {
            let c = df
                .drop_in_place(name)
                .map_err(|e| CdsError::polars(path, e))?;
            out.push(trimmed(c).with_name((*want).into()));
        }
        let n = df.height().max(out.first().map_or(0, |c| c.len()));
        out.push(Column::new(LINE.into(), (1..=n as i64).collect::<Vec<_>>()));
        DataFrame::new_infer_height(out).map_err(|e| CdsError::polars(path, e))
    }
}
