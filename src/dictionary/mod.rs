//! The data dictionary (`columns.toml` beside this file): every output table's columns with type,
//! unit and meaning. One source for three things: the column tables of [`DOC_PATH`]
//! ([`doc_block`], [`bless_doc`]), each Parquet file's key-value metadata ([`metadata`])
//! and the types the run writes ([`conform`]: documented integer widths, no unsigned types, no
//! ±inf or NaN, the roll-up flags). A column the dictionary does not list is written as it is
//! (a test fails on it), so a new column never breaks a run.

use polars::prelude::*;
use serde::Deserialize;
use std::sync::OnceLock;

const SOURCE: &str = include_str!("columns.toml");
/// Where the dictionary lives (for messages).
pub const SOURCE_PATH: &str = "src/dictionary/columns.toml";
/// The document whose column tables are generated from the dictionary (for messages and tests).
pub const DOC_PATH: &str = "docs/data-dictionary.md";

/// Errors of the dictionary: its own file, or a table that cannot take its documented types.
#[derive(Debug, thiserror::Error)]
pub enum DictionaryError {
    #[error("{SOURCE_PATH}: {0}")]
    Source(String),
    #[error("{SOURCE_PATH}: {0}")]
    Toml(#[source] toml::de::Error),
    #[error("{file}: column `{column}` cannot be written as {dtype}: {message}")]
    Cast {
        file: String,
        column: String,
        dtype: &'static str,
        message: String,
    },
    #[error("{file}: column `{column}` cannot be written as {dtype}: {source}")]
    CastFailed {
        file: String,
        column: String,
        dtype: &'static str,
        #[source]
        source: PolarsError,
    },
    #[error("{file}: {source}")]
    Polars {
        file: String,
        #[source]
        source: PolarsError,
    },
}

/// A column's documented type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ColumnType {
    String,
    Int32,
    Int64,
    Float64,
    Bool,
}

impl ColumnType {
    pub fn name(self) -> &'static str {
        match self {
            ColumnType::String => "string",
            ColumnType::Int32 => "int32",
            ColumnType::Int64 => "int64",
            ColumnType::Float64 => "float64",
            ColumnType::Bool => "bool",
        }
    }
    fn parse(s: &str) -> Option<Self> {
        [
            ColumnType::String,
            ColumnType::Int32,
            ColumnType::Int64,
            ColumnType::Float64,
            ColumnType::Bool,
        ]
        .into_iter()
        .find(|t| t.name() == s)
    }
    pub(crate) fn dtype(self) -> DataType {
        match self {
            ColumnType::String => DataType::String,
            ColumnType::Int32 => DataType::Int32,
            ColumnType::Int64 => DataType::Int64,
            ColumnType::Float64 => DataType::Float64,
            ColumnType::Bool => DataType::Boolean,
        }
    }
    /// Whether a Polars type is this documented type as written.
    pub fn matches(self, dt: &DataType) -> bool {
        *dt == self.dtype()
    }
}

#[derive(Debug, Clone)]
pub struct ColumnDoc {
    pub(crate) name: String,
    pub dtype: ColumnType,
    /// Empty when the value has no unit.
    pub(crate) unit: String,
    pub(crate) description: String,
}

/// How a table's roll-up rows are recognised (the `grouping` and `is_rollup` columns).
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Rollup {
    /// mode, vehicle, partner with `all` for a marginalised column; the finest groups are
    /// single × vehicle (partner `all` by convention) and head-on × vehicle × partner.
    CrashGroup,
    /// Any of these columns `all` makes the row a margin.
    Margins(Vec<String>),
}

#[derive(Debug, Clone)]
pub struct TableDoc {
    pub file: String,
    pub stage: String,
    pub description: String,
    pub(crate) rollup: Option<Rollup>,
    pub columns: Vec<ColumnDoc>,
}

impl TableDoc {
    pub fn column(&self, name: &str) -> Option<&ColumnDoc> {
        self.columns.iter().find(|c| c.name == name)
    }
}

#[derive(Debug, Clone)]
pub struct Dictionary {
    pub(crate) schema_version: u32,
    pub tables: Vec<TableDoc>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawDictionary {
    schema_version: u32,
    table: Vec<RawTable>,
}

#[derive(Deserialize)]
#[serde(untagged)]
enum RawRollup {
    Kind(String),
    Margins(Vec<String>),
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTable {
    file: String,
    stage: String,
    description: String,
    #[serde(default)]
    rollup: Option<RawRollup>,
    columns: Vec<[String; 4]>,
}

/// Roll-up flag columns the dictionary's `rollup` tables carry.
pub(crate) const GROUPING: &str = "grouping";
pub(crate) const IS_ROLLUP: &str = "is_rollup";
const ALL: &str = "all";

impl Dictionary {
    /// Parse a dictionary text (the embedded one: [`dictionary`]).
    pub fn parse(text: &str) -> Result<Self, DictionaryError> {
        let raw: RawDictionary = toml::from_str(text).map_err(DictionaryError::Toml)?;
        let mut tables = Vec::with_capacity(raw.table.len());
        for t in raw.table {
            let bad = |m: String| DictionaryError::Source(format!("table `{}`: {m}", t.file));
            let mut columns: Vec<ColumnDoc> = Vec::with_capacity(t.columns.len());
            for [name, ty, unit, description] in t.columns.iter().cloned() {
                let dtype = ColumnType::parse(&ty)
                    .ok_or_else(|| bad(format!("column `{name}`: unknown type `{ty}`")))?;
                if columns.iter().any(|c| c.name == name) {
                    return Err(bad(format!("column `{name}` listed twice")));
                }
                if description.trim().is_empty() {
                    return Err(bad(format!("column `{name}` has no description")));
                }
                columns.push(ColumnDoc {
                    name,
                    dtype,
                    unit,
                    description,
                });
            }
            let rollup = match t.rollup {
                None => None,
                Some(RawRollup::Kind(k)) if k == "crash_group" => Some(Rollup::CrashGroup),
                Some(RawRollup::Kind(k)) => {
                    return Err(bad(format!(
                        "rollup `{k}`: expected \"crash_group\" or a list of columns"
                    )))
                }
                Some(RawRollup::Margins(m)) => Some(Rollup::Margins(m)),
            };
            if rollup.is_some() {
                for c in [GROUPING, IS_ROLLUP] {
                    if !columns.iter().any(|d| d.name == c) {
                        return Err(bad(format!("a rollup table must document `{c}`")));
                    }
                }
            }
            tables.push(TableDoc {
                file: t.file,
                stage: t.stage,
                description: t.description,
                rollup,
                columns,
            });
        }
        Ok(Dictionary {
            schema_version: raw.schema_version,
            tables,
        })
    }

    /// The entry of an output file, by its file name (a scenario folder's tables share their
    /// run-folder entries).
    pub fn table(&self, path: &str) -> Option<&TableDoc> {
        let name = path.rsplit('/').next().unwrap_or(path);
        self.tables.iter().find(|t| t.file == name)
    }
}

/// The embedded dictionary. Its parse is checked by a unit test; should it ever fail, every
/// table is written undocumented rather than failing a run.
pub fn dictionary() -> Option<&'static Dictionary> {
    static D: OnceLock<Option<Dictionary>> = OnceLock::new();
    D.get_or_init(|| Dictionary::parse(SOURCE).ok()).as_ref()
}

/// `df` in its documented form for output file `path`: documented columns cast to their
/// types, ±inf and NaN of float columns as null, and for roll-up tables the `grouping` and
/// `is_rollup` columns (recomputed if present). Undocumented columns pass unchanged.
pub(crate) fn conform(path: &str, df: DataFrame) -> Result<DataFrame, DictionaryError> {
    let Some(doc) = dictionary().and_then(|d| d.table(path)) else {
        return Ok(df);
    };
    conform_to(doc, path, df)
}

pub(crate) fn conform_to(
    doc: &TableDoc,
    path: &str,
    df: DataFrame,
) -> Result<DataFrame, DictionaryError> {
    let pe = |source: PolarsError| DictionaryError::Polars {
        file: path.to_string(),
        source,
    };
    let mut df = df;
    if let Some(r) = &doc.rollup {
        df = with_rollup(r, df).map_err(pe)?;
    }
    let mut columns: Vec<Column> = Vec::with_capacity(df.width());
    for c in df.columns() {
        let name = c.name().to_string();
        let Some(cd) = doc.column(&name) else {
            columns.push(c.clone());
            continue;
        };
        let cast_err = |message: String| DictionaryError::Cast {
            file: path.to_string(),
            column: name.clone(),
            dtype: cd.dtype.name(),
            message,
        };
        let mut out = if cd.dtype.matches(c.dtype()) {
            c.clone()
        } else {
            let ok = match cd.dtype {
                ColumnType::Int32 | ColumnType::Int64 => c.dtype().is_integer(),
                ColumnType::Float64 => c.dtype().is_primitive_numeric(),
                ColumnType::String => matches!(c.dtype(), DataType::String),
                ColumnType::Bool => matches!(c.dtype(), DataType::Boolean),
            };
            if !ok {
                return Err(cast_err(format!("it is {}", c.dtype())));
            }
            // strict: an integer that does not fit is an error, never a silent null
            c.strict_cast(&cd.dtype.dtype())
                .map_err(|source| DictionaryError::CastFailed {
                    file: path.to_string(),
                    column: name.clone(),
                    dtype: cd.dtype.name(),
                    source,
                })?
        };
        if cd.dtype == ColumnType::Float64 {
            out = finite_or_null(&out).map_err(pe)?;
        }
        columns.push(out);
    }
    DataFrame::new(df.height(), columns).map_err(pe)
}

/// A float column with ±inf and NaN replaced by null.
fn finite_or_null(c: &Column) -> PolarsResult<Column> {
    let ca = c.f64()?;
    if ca.iter().all(|v| v.is_none_or(f64::is_finite)) {
        return Ok(c.clone());
    }
    let out: Float64Chunked = ca
        .iter()
        .map(|v| v.filter(|x| x.is_finite()))
        .collect::<Float64Chunked>()
        .with_name(c.name().clone());
    Ok(out.into_column())
}

/// Add (or recompute) `grouping` and `is_rollup`, placed after the last group column.
fn with_rollup(r: &Rollup, df: DataFrame) -> PolarsResult<DataFrame> {
    let keys: Vec<String> = match r {
        Rollup::CrashGroup => vec!["mode".into(), "vehicle".into(), "partner".into()],
        Rollup::Margins(m) => m.clone(),
    };
    if keys.iter().any(|k| df.column(k).is_err()) {
        return Ok(df);
    }
    let values: Vec<Vec<Option<String>>> = keys
        .iter()
        .map(|k| {
            let c = df.column(k)?.cast(&DataType::String)?;
            Ok(c.str()?.iter().map(|v| v.map(str::to_string)).collect())
        })
        .collect::<PolarsResult<_>>()?;
    let n = df.height();
    let (mut grouping, mut rollup) = (Vec::with_capacity(n), Vec::with_capacity(n));
    // Row-major walk over column-major values: the row index is the natural loop variable.
    #[allow(clippy::needless_range_loop)]
    for i in 0..n {
        let is_all = |j: usize| values[j][i].as_deref() == Some(ALL);
        let split: Vec<&str> = (0..keys.len())
            .filter(|&j| !is_all(j))
            .map(|j| keys[j].as_str())
            .collect();
        grouping.push(if split.is_empty() {
            "total".to_string()
        } else {
            split.join("+")
        });
        rollup.push(match r {
            // single-vehicle groups have partner `all` by convention and are the finest
            Rollup::CrashGroup => {
                is_all(0) || is_all(1) || (values[0][i].as_deref() == Some("headon") && is_all(2))
            }
            Rollup::Margins(_) => (0..keys.len()).any(is_all),
        });
    }
    let mut df = df.drop_many([GROUPING, IS_ROLLUP]);
    // after the last group column (the dictionary's documented order)
    let at = keys
        .iter()
        .filter_map(|k| df.get_column_index(k))
        .max()
        .map_or(0, |i| i + 1);
    df.insert_column(at, Column::new(GROUPING.into(), grouping))?;
    df.insert_column(at + 1, Column::new(IS_ROLLUP.into(), rollup))?;
    Ok(df)
}

/// Metadata key of a column's documentation.
pub fn column_key(name: &str) -> String {
    format!("fsm:column:{name}")
}

/// The key-value metadata of output file `path` holding `df`: the table's name, description and
/// dictionary version, and for each documented column of `df` a JSON object {type, unit,
/// description} under `fsm:column:<name>`.
pub(crate) fn metadata(path: &str, df: &DataFrame) -> Vec<(String, String)> {
    let Some(d) = dictionary() else {
        return Vec::new();
    };
    let Some(doc) = d.table(path) else {
        return Vec::new();
    };
    let mut kv = vec![
        ("fsm:table".to_string(), doc.file.clone()),
        ("fsm:description".to_string(), doc.description.clone()),
        (
            "fsm:schema_version".to_string(),
            d.schema_version.to_string(),
        ),
        (
            "fsm:tool_version".to_string(),
            env!("CARGO_PKG_VERSION").to_string(),
        ),
    ];
    for c in df.get_column_names() {
        if let Some(cd) = doc.column(c.as_str()) {
            kv.push((column_key(c.as_str()), column_json(cd)));
        }
    }
    kv
}

/// The metadata value of a documented column.
pub fn column_json(c: &ColumnDoc) -> String {
    serde_json::json!({
        "type": c.dtype.name(),
        "unit": c.unit,
        "description": c.description,
    })
    .to_string()
}

fn md_cell(s: &str) -> String {
    s.replace('|', "\\|")
}

/// The documentation block of a table: a Markdown table of its columns.
pub fn doc_block(t: &TableDoc) -> String {
    let mut m = String::from("| column | type | unit | meaning |\n|---|---|---|---|\n");
    for c in &t.columns {
        m.push_str(&format!(
            "| `{}` | {} | {} | {} |\n",
            c.name,
            c.dtype.name(),
            if c.unit.is_empty() {
                "—".to_string()
            } else {
                md_cell(&c.unit)
            },
            md_cell(&c.description)
        ));
    }
    m
}

fn begin_marker(file: &str) -> String {
    format!("<!-- dictionary: {file} -->")
}
const END_MARKER: &str = "<!-- /dictionary -->";

/// `doc` (Markdown) with every dictionary block rewritten from the dictionary; also the tables
/// that have no block in it and the blocks of tables the dictionary does not list.
pub fn bless_doc(d: &Dictionary, doc: &str) -> (String, Vec<String>, Vec<String>) {
    let mut out = String::with_capacity(doc.len());
    let mut rest = doc;
    let mut seen: Vec<String> = Vec::new();
    let mut unknown = Vec::new();
    while let Some(i) = rest.find("<!-- dictionary: ") {
        out.push_str(&rest[..i]);
        let after = &rest[i..];
        let Some(close) = after.find("-->") else {
            out.push_str(after);
            rest = "";
            break;
        };
        let file = after["<!-- dictionary: ".len()..close].trim().to_string();
        let Some(end) = after.find(END_MARKER) else {
            out.push_str(after);
            rest = "";
            break;
        };
        out.push_str(&begin_marker(&file));
        out.push('\n');
        match d.tables.iter().find(|t| t.file == file) {
            Some(t) => out.push_str(&doc_block(t)),
            None => {
                unknown.push(file.clone());
                out.push_str(after[close + 3..end].trim_start_matches('\n'));
            }
        }
        out.push_str(END_MARKER);
        seen.push(file);
        rest = &after[end + END_MARKER.len()..];
    }
    out.push_str(rest);
    let missing = d
        .tables
        .iter()
        .filter(|t| !seen.contains(&t.file))
        .map(|t| t.file.clone())
        .collect();
    (out, missing, unknown)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_embedded_dictionary_parses_and_types_agree_across_tables() {
        let d = Dictionary::parse(SOURCE).unwrap();
        assert!(d.tables.len() >= 25);
        // one type per column name across tables (a key joins as one type everywhere); the
        // exceptions are `age` (years in `occupants`, the case's age band in the per-case tables)
        let mut types: std::collections::BTreeMap<&str, (ColumnType, &str)> = Default::default();
        for t in &d.tables {
            for c in &t.columns {
                if c.name == "age" && t.file == "occupants.parquet" {
                    continue;
                }
                // and `value` of the quarantine: the offending value as read, text of any type
                if c.name == "value" && t.file == "quarantine.parquet" {
                    continue;
                }
                let prev = types.entry(&c.name).or_insert((c.dtype, &t.file));
                assert_eq!(
                    prev.0,
                    c.dtype,
                    "`{}` is {} in {} but {} in {}",
                    c.name,
                    prev.0.name(),
                    prev.1,
                    c.dtype.name(),
                    t.file
                );
            }
        }
        assert_eq!(types["case_id"].0, ColumnType::Int64);
        assert!(dictionary().is_some());
    }

    #[test]
    fn conform_casts_nulls_non_finite_and_flags_rollups() {
        let doc = Dictionary::parse(SOURCE).unwrap();
        let harm = doc.table("scenarios/x/harm.parquet").unwrap();
        let df = df!(
            "mode" => ["all", "single", "headon", "headon"],
            "vehicle" => ["all", "car", "car", "ltv"],
            "partner" => ["all", "all", "all", "car"],
            "mais" => [3u32, 3, 3, 3],
            "expected_occupants" => [1.0, f64::INFINITY, f64::NAN, 2.0],
            "extra" => [1u8, 2, 3, 4],
        )
        .unwrap();
        let out = conform_to(harm, "harm.parquet", df).unwrap();
        assert_eq!(out.column("mais").unwrap().dtype(), &DataType::Int32);
        // undocumented columns pass as they are
        assert_eq!(out.column("extra").unwrap().dtype(), &DataType::UInt8);
        let e: Vec<Option<f64>> = out
            .column("expected_occupants")
            .unwrap()
            .f64()
            .unwrap()
            .iter()
            .collect();
        assert_eq!(e, vec![Some(1.0), None, None, Some(2.0)]);
        let g: Vec<Option<&str>> = out
            .column(GROUPING)
            .unwrap()
            .str()
            .unwrap()
            .iter()
            .collect();
        assert_eq!(
            g,
            vec![
                Some("total"),
                Some("mode+vehicle"),
                Some("mode+vehicle"),
                Some("mode+vehicle+partner")
            ]
        );
        let r: Vec<Option<bool>> = out
            .column(IS_ROLLUP)
            .unwrap()
            .bool()
            .unwrap()
            .iter()
            .collect();
        assert_eq!(r, vec![Some(true), Some(false), Some(true), Some(false)]);
        assert_eq!(out.get_column_names()[3].as_str(), GROUPING);
        // idempotent
        let again = conform_to(harm, "harm.parquet", out.clone()).unwrap();
        assert!(again.equals_missing(&out));
        // an integer that does not fit is an error naming the file and column
        let big = df!("mais" => [i64::MAX]).unwrap();
        let e = conform_to(harm, "harm.parquet", big)
            .unwrap_err()
            .to_string();
        assert!(e.contains("harm.parquet") && e.contains("`mais`"), "{e}");
    }
}
