//! NASS CDS tables as exported from NHTSA's SAS files: a header row whose first name is empty
//! (the exporter's row index), comma separated, `"` quoted.
//!
//! One pass over the bytes both checks the structure — UTF-8, quotes closed, every record with
//! as many fields as the header — and cuts out the few columns the caller needs (the exports
//! have about a hundred) as byte spans, without copying. It records each record's first line,
//! so errors and the ingest's quarantine name the line a person sees in an editor even when a
//! quoted field holds a line break. Values stay text here.
//!
//! Every physical line is accounted for ([`LineCounts`]): the header, each record's first line,
//! the further lines of records whose quoted fields hold line breaks, and blank lines at the end.
//! A last line without a newline is a record like any other.
//!
//! Why not the `csv` crate, which [`super::records`] uses: measured on the 21 real tables of
//! 2005–2011 its record loop is faster than this pass, but it reads a different language. A `"`
//! that does not open a field is text to it, where here it opens a quote (so a stray quote in a
//! damaged file is an error or a ragged row, never a silently accepted value); it skips blank
//! lines anywhere and ends an unclosed quote at the end of the file without a word, where here
//! a blank line is allowed only as padding at the end and an unclosed quote is an error. On
//! 20,000 randomly damaged tables the two disagreed on 4,887 (what is accepted, the records or
//! the line of the error). Keeping this format's rules would need a second pass of our own
//! beside the crate's; one pass that is the rules is simpler.

use std::borrow::Cow;
use std::path::{Path, PathBuf};

use super::LineCounts;

/// A file that is not a well-formed export; every variant names the file and, where it can,
/// the line and column.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    #[error("{path}, line {line}, column {column}: not valid UTF-8 (byte offset {offset})")]
    NotUtf8 {
        path: PathBuf,
        line: u64,
        column: String,
        offset: usize,
    },
    #[error("{path}: the file is empty ({bytes} bytes, no header row)")]
    EmptyFile { path: PathBuf, bytes: usize },
    #[error(
        "{path}, line {line}, column `{column}`: row has {found} fields, the header has {expected}"
    )]
    RaggedRow {
        path: PathBuf,
        line: u64,
        column: String,
        expected: usize,
        found: usize,
    },
    #[error("{path}, line {line}: quoted field is not closed before the end of the file")]
    UnclosedQuote { path: PathBuf, line: u64 },
    /// The line accounting does not add up: a bug of this module, never the file's fault.
    #[error("{path}: {} lines, but header {} + records {} + continuation {} + blank {}", .lines.physical, .lines.header, .lines.records, .lines.continuation, .lines.blank)]
    Unbalanced { path: PathBuf, lines: LineCounts },
}

/// A scanned export: the header, each record's first line, and the picked columns.
#[derive(Debug)]
pub struct Export<'a> {
    /// First line (1-based) of each data record.
    pub(crate) record_lines: Vec<i64>,
    /// Where every physical line went.
    pub(crate) lines: LineCounts,
    text: &'a str,
    /// Byte spans of the picked fields, per picked column, one per record.
    fields: Vec<Vec<(usize, usize)>>,
}

impl<'a> Export<'a> {
    /// The `k`-th picked column's fields as written (quotes still on: see [`unquote`]).
    pub(crate) fn raw_column(&self, k: usize) -> impl Iterator<Item = &'a str> + '_ {
        let text = self.text;
        self.fields
            .get(k)
            .into_iter()
            .flatten()
            .map(move |&(a, b)| &text[a..b])
    }
}

/// Scan `bytes` (the file at `path`) and cut out the columns `pick` chooses from the header, in
/// `pick`'s order. A file that is not a well-formed export is an error naming the line (and
/// column, where there is one).
pub(crate) fn read_export<'a, E: From<ExportError>>(
    path: &Path,
    bytes: &'a [u8],
    pick: impl FnOnce(&[String]) -> Result<Vec<usize>, E>,
) -> Result<Export<'a>, E> {
    let layout = scan(path, bytes, pick)?;
    let text = match std::str::from_utf8(bytes) {
        Ok(t) => t,
        Err(e) => {
            let (line, field) = locate(bytes, e.valid_up_to());
            return Err(ExportError::NotUtf8 {
                path: path.to_path_buf(),
                line,
                column: layout
                    .header
                    .get(field)
                    .cloned()
                    .unwrap_or_else(|| format!("field {}", field + 1)),
                offset: e.valid_up_to(),
            }
            .into());
        }
    };
    Ok(Export {
        record_lines: layout.record_lines,
        lines: layout.lines,
        text,
        fields: layout.fields,
    })
}

/// A field's text: quotes removed (`""` inside is `"`).
pub(crate) fn unquote(field: &str) -> Cow<'_, str> {
    match field.strip_prefix('"').and_then(|f| f.strip_suffix('"')) {
        Some(inner) if inner.contains("\"\"") => inner.replace("\"\"", "\"").into(),
        Some(inner) => inner.into(),
        None => field.into(),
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
fn scan<E: From<ExportError>>(
    path: &Path,
    bytes: &[u8],
    pick: impl FnOnce(&[String]) -> Result<Vec<usize>, E>,
) -> Result<Layout, E> {
    let n = bytes.len();
    let bom = if bytes.starts_with(b"\xEF\xBB\xBF") {
        3
    } else {
        0
    };
    let Header {
        names: header,
        end: mut i,
        lines: header_lines,
    } = read_header(path, bytes, bom)?;
    let mut picked = Picked::new(header.len(), &pick(&header)?);

    // Records.
    let mut in_quotes = false;
    let mut line = header_lines + 1;
    let mut continuation: u64 = 0;
    // End of the last record (its newline included): what follows can only be blank lines.
    let mut records_end = i;
    let mut record_line = line;
    let mut f = 0usize;
    let mut start = i;
    let mut empty = true;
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
                picked.close(f, start, i);
                f += 1;
                start = i + 1;
                empty = false;
            }
            b'\n' => {
                let end = before_cr(bytes, start, i);
                if empty && end == start {
                    // A blank line is allowed only as trailing padding at the end of the file.
                    if bytes[start..].iter().all(|c| c.is_ascii_whitespace()) {
                        break;
                    }
                    return Err(ragged(path, record_line, 0, &header).into());
                }
                picked
                    .end_record(record_line, f, start, end)
                    .map_err(|found| ragged(path, record_line, found, &header))?;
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
        return Err(ExportError::UnclosedQuote {
            path: path.to_path_buf(),
            line: record_line as u64,
        }
        .into());
    }
    // A last record without a newline, even one cut right after a comma (its last field empty),
    // is read like the others.
    let tail = &bytes[records_end.min(n)..];
    if f > 0 || !tail.iter().all(|c| c.is_ascii_whitespace()) {
        let end = before_cr(bytes, start, n);
        picked
            .end_record(record_line, f, start, end.max(start))
            .map_err(|found| ragged(path, record_line, found, &header))?;
        records_end = n;
    }
    let lines = LineCounts {
        physical: physical_lines(bytes),
        header: header_lines as u64,
        records: picked.record_lines.len() as u64,
        continuation,
        blank: physical_lines(&bytes[records_end.min(n)..]),
    };
    balanced(path, lines)?;
    Ok(Layout {
        header,
        record_lines: picked.record_lines,
        fields: picked.fields,
        lines,
    })
}

/// The end of a field ending at `end`, before a `\r` that ends its line (never before `start`).
#[inline]
fn before_cr(bytes: &[u8], start: usize, end: usize) -> usize {
    if end > start && bytes[end - 1] == b'\r' {
        end - 1
    } else {
        end
    }
}

/// Every line is of one kind, or the scan has a bug ([`ExportError::Unbalanced`]).
fn balanced(path: &Path, lines: LineCounts) -> Result<(), ExportError> {
    if lines.balances() {
        Ok(())
    } else {
        Err(ExportError::Unbalanced {
            path: path.to_path_buf(),
            lines,
        })
    }
}

/// The header row: its names, the byte after it and the lines it takes.
struct Header {
    names: Vec<String>,
    end: usize,
    lines: i64,
}

/// The header row from byte `start` (after a byte-order mark) to its newline, quoted line
/// breaks included.
fn read_header(path: &Path, bytes: &[u8], start: usize) -> Result<Header, ExportError> {
    let n = bytes.len();
    let mut header: Vec<String> = Vec::new();
    let mut field = Vec::new();
    let mut i = start;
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
        return Err(ExportError::UnclosedQuote {
            path: path.to_path_buf(),
            line: 1,
        });
    }
    if header.is_empty() && field.iter().all(|c| c.is_ascii_whitespace()) {
        return Err(ExportError::EmptyFile {
            path: path.to_path_buf(),
            bytes: n,
        });
    }
    header.push(String::from_utf8_lossy(&field).into_owned());
    Ok(Header {
        names: header,
        end: i,
        lines: line,
    })
}

/// The picked columns' spans of the records read so far.
struct Picked {
    /// Fields per record (the header's).
    width: usize,
    /// Each header column's place among the picked ones.
    slot: Vec<Option<usize>>,
    /// The picked spans of the record being read.
    spans: Vec<(usize, usize)>,
    /// Per picked column, its span in every record.
    fields: Vec<Vec<(usize, usize)>>,
    /// First line of every record.
    record_lines: Vec<i64>,
}

impl Picked {
    fn new(width: usize, wanted: &[usize]) -> Picked {
        let mut slot: Vec<Option<usize>> = vec![None; width];
        for (k, &w) in wanted.iter().enumerate() {
            slot[w] = Some(k);
        }
        Picked {
            width,
            slot,
            spans: vec![(0, 0); wanted.len()],
            fields: vec![Vec::new(); wanted.len()],
            record_lines: Vec::new(),
        }
    }

    /// Field `f` of the record being read spans bytes `a..b`.
    #[inline]
    fn close(&mut self, f: usize, a: usize, b: usize) {
        if let Some(Some(k)) = self.slot.get(f) {
            self.spans[*k] = (a, b);
        }
    }

    /// The record that starts on `line` ends with field `f`, spanning `a..b`: keep it, or
    /// return its number of fields when that is not the header's.
    #[inline]
    fn end_record(&mut self, line: i64, f: usize, a: usize, b: usize) -> Result<(), usize> {
        self.close(f, a, b);
        if f + 1 != self.width {
            return Err(f + 1);
        }
        self.record_lines.push(line);
        for (k, s) in self.spans.iter().enumerate() {
            self.fields[k].push(*s);
        }
        Ok(())
    }
}

/// A record of `found` fields where the header has others: named by the first missing column,
/// or the last one when there are too many.
fn ragged(path: &Path, line: i64, found: usize, header: &[String]) -> ExportError {
    let expected = header.len();
    let column = if found < expected {
        header[found].clone()
    } else {
        format!("after `{}`", header.last().cloned().unwrap_or_default())
    };
    ExportError::RaggedRow {
        path: path.to_path_buf(),
        line: line as u64,
        column,
        expected,
        found,
    }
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

    fn layout(text: &[u8]) -> Result<Layout, ExportError> {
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
            .map(|&(s, e)| Some(unquote(&src[s..e]).into_owned()))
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
            Err(ExportError::UnclosedQuote { line: 2, .. })
        ));
        assert_eq!(unquote("\"\""), "");
        assert_eq!(unquote("\"a\"\"b\""), "a\"b");
        assert_eq!(unquote("NA"), "NA");
        assert_eq!(layout(b"A,B\n1,2\n\n\n").unwrap().record_lines, vec![2]);
        assert!(matches!(
            layout(b"A,B\n\n1,2\n"),
            Err(ExportError::RaggedRow { line: 2, .. })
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
            Err(ExportError::EmptyFile { bytes: 0, .. })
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
