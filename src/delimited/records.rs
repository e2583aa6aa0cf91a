//! Small delimited files of numbers — signals and pulses, a `time,value` column pair or a few
//! named columns — read with the `csv` crate: fields trimmed, quotes removed, blank lines
//! skipped, a UTF-8 byte-order mark ignored, each record with the line it starts on (the
//! crate's `Position`), so a field that is not what the caller asked for is named by file, line
//! and column ([`FieldError`]).

use csv::{ByteRecord, ReaderBuilder, Terminator, Trim};
use std::borrow::Cow;
use std::path::{Path, PathBuf};

use super::{DelimitedError, FieldError, FieldProblem};

/// One record: its fields and the (1-based) line it starts on.
#[derive(Debug, Clone)]
pub(crate) struct Record {
    pub(crate) line: u64,
    fields: ByteRecord,
}

impl Record {
    /// Number of fields.
    pub(crate) fn len(&self) -> usize {
        self.fields.len()
    }

    /// The record's fields as text (invalid UTF-8 replaced): for header names.
    pub(crate) fn texts(&self) -> Vec<String> {
        self.fields
            .iter()
            .map(|f| String::from_utf8_lossy(f).into_owned())
            .collect()
    }
}

/// The records of a file, in order.
#[derive(Debug, Clone)]
pub(crate) struct Records {
    path: PathBuf,
    records: Vec<Record>,
}

impl Records {
    /// Read every record of `path` (any number of fields each; the caller says what it wants).
    pub(crate) fn read(path: &Path) -> Result<Records, DelimitedError> {
        let bytes = std::fs::read(path).map_err(|source| DelimitedError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let text = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(&bytes);
        // Records end at `\n` only (a `\r` before it is trimmed), so lines count as an editor
        // counts them.
        let mut reader = ReaderBuilder::new()
            .has_headers(false)
            .flexible(true)
            .trim(Trim::All)
            .terminator(Terminator::Any(b'\n'))
            .from_reader(text);
        let mut records = Vec::new();
        let mut fields = ByteRecord::new();
        loop {
            let more =
                reader
                    .read_byte_record(&mut fields)
                    .map_err(|source| DelimitedError::Csv {
                        path: path.to_path_buf(),
                        source,
                    })?;
            if !more {
                break;
            }
            // A line of spaces is blank too (the crate skips only empty ones).
            if fields.len() == 1 && fields[0].is_empty() {
                continue;
            }
            let line = fields.position().map_or(0, |p| p.line());
            records.push(Record {
                line,
                fields: fields.clone(),
            });
        }
        Ok(Records {
            path: path.to_path_buf(),
            records,
        })
    }

    pub(crate) fn records(&self) -> &[Record] {
        &self.records
    }

    /// Field `i` of `record` as text; `column` names it in the error of a short row.
    pub(crate) fn text<'r>(
        &self,
        record: &'r Record,
        i: usize,
        column: &str,
    ) -> Result<Cow<'r, str>, DelimitedError> {
        let bytes = record.fields.get(i).ok_or_else(|| {
            self.field_error(
                record,
                column,
                FieldProblem::Missing {
                    found: record.len(),
                },
            )
        })?;
        std::str::from_utf8(bytes)
            .map(Cow::Borrowed)
            .map_err(|_| self.field_error(record, column, FieldProblem::NotUtf8))
    }

    /// Field `i` of `record` as a number (`inf` and `NaN` included: finiteness is the
    /// caller's rule); `column` names it in the error.
    pub(crate) fn number(
        &self,
        record: &Record,
        i: usize,
        column: &str,
    ) -> Result<f64, DelimitedError> {
        let text = self.text(record, i, column)?;
        text.parse().map_err(|_| {
            self.field_error(record, column, FieldProblem::NotANumber(text.into_owned()))
        })
    }

    /// An error of `record`'s field `column`.
    pub(crate) fn field_error(
        &self,
        record: &Record,
        column: &str,
        problem: FieldProblem,
    ) -> DelimitedError {
        DelimitedError::Field {
            path: self.path.clone(),
            field: FieldError {
                line: record.line,
                column: column.to_string(),
                problem,
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn read(text: &[u8]) -> (tempfile::TempDir, Result<Records, DelimitedError>) {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("signal.csv");
        std::fs::write(&p, text).unwrap();
        let r = Records::read(&p);
        (d, r)
    }

    #[test]
    fn records_keep_their_lines_across_blank_lines_and_quoted_breaks() {
        let (_d, r) = read(b"\xEF\xBB\xBF t ,\"a\"\r\n0,1\n\n   \n\"0.5\",\"x\ny\"\n1,2");
        let r = r.unwrap();
        let lines: Vec<u64> = r.records().iter().map(|x| x.line).collect();
        assert_eq!(lines, vec![1, 2, 5, 7]);
        assert_eq!(r.records()[0].texts(), vec!["t", "a"]);
        assert_eq!(r.number(&r.records()[2], 0, "t").unwrap(), 0.5);
        assert_eq!(r.number(&r.records()[3], 1, "a").unwrap(), 2.0);
    }

    #[test]
    fn bad_fields_name_file_line_and_column() {
        let (_d, r) = read(b"t,a\n0,1\n0.1,x\n0.2\n0.3,\xff\n");
        let r = r.unwrap();
        let rec = r.records();
        let e = r.number(&rec[2], 1, "a").unwrap_err().to_string();
        assert!(
            e.contains("signal.csv: line 3, column `a`: `x` is not a number"),
            "{e}"
        );
        let e = r.number(&rec[3], 1, "a").unwrap_err().to_string();
        assert!(e.contains("signal.csv: line 4, column `a`: missing"), "{e}");
        let e = r.number(&rec[4], 1, "a").unwrap_err().to_string();
        assert!(
            e.contains("signal.csv: line 5, column `a`: not valid UTF-8"),
            "{e}"
        );
    }

    #[test]
    fn an_empty_or_blank_file_has_no_records() {
        assert!(read(b"").1.unwrap().records().is_empty());
        assert!(read(b"\n  \n\r\n").1.unwrap().records().is_empty());
        let d = tempfile::tempdir().unwrap();
        let e = Records::read(&d.path().join("none.csv"))
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("cannot read ") && e.contains("none.csv"),
            "{e}"
        );
    }
}
