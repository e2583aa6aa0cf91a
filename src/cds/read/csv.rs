//! CSV as exported from NHTSA's SAS files: a header row whose first name is empty (the
//! exporter's row index), comma separated, `"` quoted, SAS missing values written as `NA`.
//!
//! One pass over the bytes both checks the structure — UTF-8, quotes closed, every record with
//! as many fields as the header — and cuts out the few columns the ingest needs (the exports
//! have about a hundred). It records each record's first line, so errors and the quarantine
//! name the line a person sees in an editor even when a quoted field holds a line break.
//! Values stay text here; typing happens downstream for every format.
//!
//! Every physical line is accounted for ([`LineCounts`]): the header, each record's first line,
//! the further lines of records whose quoted fields hold line breaks, and blank lines at the end.
//! A last line without a newline is a record like any other.

use polars::prelude::*;
use std::path::Path;

use super::{match_columns, LineCounts, RawReader, RawTable, LINE};
use crate::cds::codebook::MISSING_TOKENS;
use crate::cds::CdsError;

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
        let layout = scan(path, &bytes, |header| match_columns(path, header, columns))?;
        let text = match std::str::from_utf8(&bytes) {
            Ok(t) => t,
            Err(e) => {
                let (line, field) = locate(&bytes, e.valid_up_to());
                return Err(CdsError::NotUtf8 {
                    path: path.to_path_buf(),
                    line,
                    column: layout
                        .header
                        .get(field)
                        .cloned()
                        .unwrap_or_else(|| format!("field {}", field + 1)),
                    offset: e.valid_up_to(),
                });
            }
        };
        let mut out = Vec::with_capacity(columns.len() + 1);
        for (name, spans) in columns.iter().zip(&layout.fields) {
            let values: Vec<Option<std::borrow::Cow<str>>> =
                spans.iter().map(|&(a, b)| value(&text[a..b])).collect();
            let values: Vec<Option<&str>> = values.iter().map(|v| v.as_deref()).collect();
            out.push(Column::new((*name).into(), values));
        }
        out.push(Column::new(LINE.into(), layout.record_lines));
        let frame = DataFrame::new_infer_height(out).map_err(|e| CdsError::polars(path, e))?;
        Ok(RawTable {
            frame,
            lines: Some(layout.lines),
        })
    }
}

/// A field's value: quotes removed (`""` inside is `"`), missing tokens as `None`.
fn value(field: &str) -> Option<std::borrow::Cow<'_, str>> {
    let v: std::borrow::Cow<str> = match field.strip_prefix('"').and_then(|f| f.strip_suffix('"')) {
        Some(inner) if inner.contains("\"\"") => inner.replace("\"\"", "\"").into(),
        Some(inner) => inner.into(),
        None => field.into(),
    };
    if MISSING_TOKENS.contains(&v.trim()) {
        None
    } else {
        Some(v)
    }
}

/// What the structural pass learns about a file.
struct Layout {
    header: Vec<String>,
    /// First line (1-based) of each data record.
    record_lines: Vec<i64>,
    /// Byte spans of the wanted fields, per wanted column, one per record.
    fields: Vec<Vec<(usize, usize)>>,
    /// Where every physical line went.
    lines: LineCounts,
}

/// Check quoting and field counts; return the header, the line of every record and the spans
/// of the columns `pick` chooses from the header.
fn scan(
    path: &Path,
    bytes: &[u8],
    pick: impl FnOnce(&[String]) -> Result<Vec<usize>, CdsError>,
) -> Result<Layout, CdsError> {
    let n = bytes.len();
    let bom = if bytes.starts_with(b"\xEF\xBB\xBF") {
        3
    } else {
        0
    };
    let ragged = |line: i64, found: usize, header: &[String]| {
        let expected = header.len();
        let column = if found < expected {
            header[found].clone()
        } else {
            format!("after `{}`", header.last().cloned().unwrap_or_default())
        };
        CdsError::RaggedRow {
            path: path.to_path_buf(),
            line: line as u64,
            column,
            expected,
            found,
        }
    };

    // Header.
    let mut header: Vec<String> = Vec::new();
    let mut field = Vec::new();
    let mut i = bom;
    let mut in_quotes = false;
    let mut line: i64 = 1;
    while i < n {
        let b = bytes[i];
        i += 1;
        if in_quotes {
            if b == b'"' {
                if i < n && bytes[i] == b'"' {
                    field.push(b'"');
                    i += 1;
                } else {
                    in_quotes = false;
                }
            } else {
                if b == b'\n' {
                    line += 1;
                }
                field.push(b);
            }
            continue;
        }
        match b {
            b'"' => in_quotes = true,
            b',' => header.push(String::from_utf8_lossy(&std::mem::take(&mut field)).into_owned()),
            b'\n' => break,
            b'\r' => {}
            _ => field.push(b),
        }
    }
    if in_quotes {
        return Err(CdsError::UnclosedQuote {
            path: path.to_path_buf(),
            line: 1,
        });
    }
    if header.is_empty() && field.iter().all(|c| c.is_ascii_whitespace()) {
        return Err(CdsError::EmptyFile {
            path: path.to_path_buf(),
            bytes: n,
        });
    }
    let header_lines = line;
    header.push(String::from_utf8_lossy(&field).into_owned());
    let wanted = pick(&header)?;
    let mut slot: Vec<Option<usize>> = vec![None; header.len()];
    for (k, &w) in wanted.iter().enumerate() {
        slot[w] = Some(k);
    }
    let mut fields: Vec<Vec<(usize, usize)>> = vec![Vec::new(); wanted.len()];
    let mut spans: Vec<(usize, usize)> = vec![(0, 0); wanted.len()];

    // Records.
    let mut record_lines = Vec::new();
    let mut continuation: u64 = 0;
    // End of the last record (its newline included): what follows can only be blank lines.
    let mut records_end = i;
    line += 1;
    let mut record_line = line;
    let mut f = 0usize;
    let mut start = i;
    let mut empty = true;
    let close = |f: usize, a: usize, b: usize, spans: &mut Vec<(usize, usize)>| {
        if let Some(Some(k)) = slot.get(f) {
            spans[*k] = (a, b);
        }
    };
    while i < n {
        let b = bytes[i];
        if in_quotes {
            if b == b'"' {
                if i + 1 < n && bytes[i + 1] == b'"' {
                    i += 1;
                } else {
                    in_quotes = false;
                }
            } else if b == b'\n' {
                line += 1;
                continuation += 1;
            }
            i += 1;
            continue;
        }
        match b {
            b'"' => {
                in_quotes = true;
                empty = false;
            }
            b',' => {
                close(f, start, i, &mut spans);
                f += 1;
                start = i + 1;
                empty = false;
            }
            b'\n' => {
                let end = if i > start && bytes[i - 1] == b'\r' {
                    i - 1
                } else {
                    i
                };
                if empty && end == start {
                    // A blank line is allowed only as trailing padding at the end of the file.
                    if bytes[start..].iter().all(|c| c.is_ascii_whitespace()) {
                        break;
                    }
                    return Err(ragged(record_line, 0, &header));
                }
                close(f, start, end, &mut spans);
                if f + 1 != header.len() {
                    return Err(ragged(record_line, f + 1, &header));
                }
                record_lines.push(record_line);
                for (k, s) in spans.iter().enumerate() {
                    fields[k].push(*s);
                }
                line += 1;
                record_line = line;
                f = 0;
                start = i + 1;
                records_end = start;
                empty = true;
            }
            b'\r' => {}
            _ => empty = false,
        }
        i += 1;
    }
    if in_quotes {
        return Err(CdsError::UnclosedQuote {
            path: path.to_path_buf(),
            line: record_line as u64,
        });
    }
    // A last record without a newline, even one cut right after a comma (its last field empty),
    // is read like the others.
    let tail = &bytes[records_end.min(n)..];
    if f > 0 || !tail.iter().all(|c| c.is_ascii_whitespace()) {
        let end = if n > start && bytes[n - 1] == b'\r' {
            n - 1
        } else {
            n
        };
        close(f, start, end.max(start), &mut spans);
        if f + 1 != header.len() {
            return Err(ragged(record_line, f + 1, &header));
        }
        record_lines.push(record_line);
        for (k, s) in spans.iter().enumerate() {
            fields[k].push(*s);
        }
        records_end = n;
    }
    let physical = physical_lines(bytes);
    let blank = physical_lines(&bytes[records_end.min(n)..]);
    let lines = LineCounts {
        physical,
        header: header_lines as u64,
        records: record_lines.len() as u64,
        continuation,
        blank,
    };
    if !lines.balances() {
        return Err(CdsError::Internal(format!(
            "{}: {physical} lines, but header {} + records {} + continuation {continuation} + blank {blank}",
            path.display(),
            lines.header,
            lines.records
        )));
    }
    Ok(Layout {
        header,
        record_lines,
        fields,
        lines,
    })
}

/// Physical lines of `bytes`: its newlines, plus one for a last line without a newline.
fn physical_lines(bytes: &[u8]) -> u64 {
    let newlines = bytes.iter().filter(|&&b| b == b'\n').count() as u64;
    newlines + u64::from(bytes.last().is_some_and(|&b| b != b'\n'))
}

/// Line (1-based) and field index (0-based) of byte `offset`.
fn locate(bytes: &[u8], offset: usize) -> (u64, usize) {
    let mut line = 1u64;
    let mut field = 0usize;
    let mut in_quotes = false;
    let mut i = 0;
    while i < offset.min(bytes.len()) {
        match bytes[i] {
            // `""` inside a quoted field is one quote: skip both
            b'"' if in_quotes && bytes.get(i + 1) == Some(&b'"') => i += 1,
            b'"' => in_quotes = !in_quotes,
            b'\n' => {
                line += 1;
                if !in_quotes {
                    field = 0;
                }
            }
            b',' if !in_quotes => field += 1,
            _ => {}
        }
        i += 1;
    }
    (line, field)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn layout(text: &[u8]) -> Result<Layout, CdsError> {
        scan(Path::new("t.csv"), text, |h| Ok((0..h.len()).collect()))
    }

    #[test]
    fn quoted_commas_and_line_breaks_keep_record_lines() {
        let l = layout(b"\"\",\"A\",\"B\"\n\"1\",\"x,y\",2\n\"2\",\"multi\nline\",3\n\"3\",a,4")
            .unwrap();
        assert_eq!(l.header, vec!["", "A", "B"]);
        assert_eq!(l.record_lines, vec![2, 3, 5]);
        let src = "\"\",\"A\",\"B\"\n\"1\",\"x,y\",2\n\"2\",\"multi\nline\",3\n\"3\",a,4";
        let a: Vec<Option<String>> = l.fields[1]
            .iter()
            .map(|&(s, e)| value(&src[s..e]).map(|v| v.into_owned()))
            .collect();
        assert_eq!(
            a,
            vec![
                Some("x,y".into()),
                Some("multi\nline".into()),
                Some("a".into())
            ]
        );
    }

    #[test]
    fn short_row_names_line_and_first_missing_column() {
        let e = layout(b"\"\",\"A\",\"B\"\n\"1\",1,2\n\"2\",1\n")
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("line 3") && e.contains("column `B`"), "{e}");
    }

    #[test]
    fn unclosed_quote_and_blank_lines() {
        assert!(matches!(
            layout(b"A,B\n1,\"2\n"),
            Err(CdsError::UnclosedQuote { line: 2, .. })
        ));
        assert_eq!(value("NA"), None);
        assert_eq!(value("\"\""), None);
        assert_eq!(value("\"a\"\"b\"").as_deref(), Some("a\"b"));
        assert_eq!(layout(b"A,B\n1,2\n\n\n").unwrap().record_lines, vec![2]);
        assert!(matches!(
            layout(b"A,B\n\n1,2\n"),
            Err(CdsError::RaggedRow { line: 2, .. })
        ));
    }

    #[test]
    fn every_line_is_accounted_for_and_a_last_line_without_newline_is_read() {
        // Cut right after a comma: the record is read, its last field empty.
        let l = layout(b"A,B\n1,2\n3,").unwrap();
        assert_eq!(l.record_lines, vec![2, 3]);
        assert_eq!(l.fields[1].last().map(|&(a, b)| b - a), Some(0));
        assert_eq!(
            l.lines,
            LineCounts {
                physical: 3,
                header: 1,
                records: 2,
                continuation: 0,
                blank: 0
            }
        );
        // Quoted line breaks in the header and a record, CRLF endings, blank lines at the end.
        let l = layout(b"\"A\nx\",B\r\n1,\"a\r\nb\"\r\n2,3\r\n\r\n  \n").unwrap();
        assert_eq!(l.record_lines, vec![3, 5]);
        assert_eq!(
            (l.lines.physical, l.lines.header, l.lines.records),
            (7, 2, 2)
        );
        assert_eq!((l.lines.continuation, l.lines.blank), (1, 2));
        assert!(l.lines.balances());
        // Whitespace without a newline at the end is a blank line, not a record.
        let l = layout(b"A,B\n1,2\n   ").unwrap();
        assert_eq!((l.lines.records, l.lines.blank), (1, 1));
        assert!(matches!(
            layout(b""),
            Err(CdsError::EmptyFile { bytes: 0, .. })
        ));
    }

    #[test]
    fn locate_skips_escaped_quotes() {
        // `"a""b"` is one field: the comma after it starts field 2
        let b = b"A,B,C\n\"a\"\"b\",x,\xff";
        assert_eq!(locate(b, b.len() - 1), (2, 2));
    }

    #[test]
    fn locate_counts_fields_outside_quotes() {
        let b = b"A,B,C\n1,\"a,b\",X";
        assert_eq!(locate(b, b.len() - 1), (2, 2));
    }
}
