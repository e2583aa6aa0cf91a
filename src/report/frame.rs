//! Reading report inputs defensively: columns by name with a message instead of a panic (a table
//! from another stage may not be what the report expects), number formatting, and a generic
//! DataFrame → table rendering for tables whose columns the report does not interpret (the row
//! ledger, the PDF fits).

use polars::prelude::*;

use super::document::Table;

/// A `[[verdict.criteria]]` entry that cannot be judged as written (the verdict's; here so that
/// [`Unavailable`] can carry it).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct InvalidCriterion(pub String);

/// Why a part of the report cannot be shown: the report prints it as a note in its place.
#[derive(Debug, thiserror::Error)]
pub(crate) enum Unavailable {
    #[error("`{rel}` is not in {dir}")]
    Missing {
        rel: String,
        dir: std::path::PathBuf,
    },
    #[error("`{rel}` could not be read: {source}")]
    Unreadable {
        rel: String,
        #[source]
        source: crate::table::TableError,
    },
    #[error("`{rel}`: {source}")]
    Text {
        rel: String,
        #[source]
        source: std::io::Error,
    },
    #[error("column `{0}` is missing")]
    MissingColumn(String),
    #[error("column `{column}` is not {expected} ({dtype})")]
    WrongType {
        column: String,
        expected: &'static str,
        dtype: String,
    },
    #[error("column `{column}`: {source}")]
    Column {
        column: String,
        #[source]
        source: PolarsError,
    },
    #[error("{table}: {source}")]
    Table {
        table: &'static str,
        #[source]
        source: PolarsError,
    },
    #[error(transparent)]
    Occupant(#[from] crate::occupant::OccupantError),
    #[error(transparent)]
    Criterion(#[from] InvalidCriterion),
    /// What the report found wrong in a table it could read.
    #[error("{0}")]
    Note(String),
}

impl From<String> for Unavailable {
    fn from(note: String) -> Self {
        Unavailable::Note(note)
    }
}

impl From<&str> for Unavailable {
    fn from(note: &str) -> Self {
        Unavailable::Note(note.to_string())
    }
}

pub(crate) type Res<T> = Result<T, Unavailable>;

fn column<'a>(df: &'a DataFrame, c: &str) -> Res<&'a Column> {
    df.column(c)
        .map_err(|_| Unavailable::MissingColumn(c.to_string()))
}

fn column_err(c: &str) -> impl Fn(PolarsError) -> Unavailable + '_ {
    move |source| Unavailable::Column {
        column: c.to_string(),
        source,
    }
}

fn wrong_type(c: &str, expected: &'static str, col: &Column) -> Unavailable {
    Unavailable::WrongType {
        column: c.to_string(),
        expected,
        dtype: col.dtype().to_string(),
    }
}

pub(crate) fn strs(df: &DataFrame, c: &str) -> Res<Vec<String>> {
    let col = column(df, c)?;
    let s = col.cast(&DataType::String).map_err(column_err(c))?;
    let ca = s.str().map_err(column_err(c))?;
    Ok(ca.iter().map(|v| v.unwrap_or("").to_string()).collect())
}

pub(crate) fn f64s(df: &DataFrame, c: &str) -> Res<Vec<Option<f64>>> {
    let col = column(df, c)?;
    let s = col
        .cast(&DataType::Float64)
        .map_err(|_| wrong_type(c, "numeric", col))?;
    let ca = s.f64().map_err(column_err(c))?;
    Ok(ca.iter().collect())
}

pub(crate) fn bools(df: &DataFrame, c: &str) -> Res<Vec<Option<bool>>> {
    let col = column(df, c)?;
    let ca = col.bool().map_err(|_| wrong_type(c, "boolean", col))?;
    Ok(ca.iter().collect())
}

/// Whole numbers as the charts label them (one formatting for figures and tables).
pub(crate) use crate::chart::count;

/// A signed whole number: `+1,234`, `−56`, `0`.
pub(crate) fn signed_count(x: f64) -> String {
    let c = count(x);
    if x.round() > 0.0 {
        format!("+{c}")
    } else {
        c
    }
}

/// A share as a percentage with two decimals.
pub(crate) fn pct(x: f64) -> String {
    format!("{:.2}%", 100.0 * x)
}

pub(crate) fn opt_pct(x: Option<f64>) -> String {
    x.map(pct).unwrap_or_else(|| "—".into())
}

/// A number of unknown meaning: whole numbers as counts, others with 4 significant digits.
pub(crate) fn number(x: f64) -> String {
    if !x.is_finite() {
        return x.to_string();
    }
    if x.fract() == 0.0 && x.abs() < 1e15 {
        return count(x);
    }
    let a = x.abs();
    if a >= 1000.0 {
        count(x)
    } else if a == 0.0 {
        "0".into()
    } else {
        let decimals = (3 - a.log10().floor() as i32).clamp(0, 8) as usize;
        format!("{x:.decimals$}")
    }
}

/// Integer columns that name things (years, keys, levels) rather than count them: written
/// without thousands separators (`2005`, not `2,005`).
const IDENTIFIERS: [&str; 12] = [
    "year",
    "psu",
    "caseno",
    "vehno",
    "occno",
    "line",
    "case_id",
    "speed_index",
    "mais",
    "chi2_df",
    "n_params",
    "rank",
];

/// One cell: yes/no for booleans (as every table of the report), counts with separators.
pub(crate) fn cell_text(v: AnyValue, identifier: bool) -> String {
    match v {
        AnyValue::Null => String::new(),
        AnyValue::Boolean(b) => yes_no(b).into(),
        AnyValue::String(s) => s.to_string(),
        AnyValue::StringOwned(s) => s.to_string(),
        AnyValue::Float64(x) => number(x),
        AnyValue::Float32(x) => number(x as f64),
        v if v.is_integer() => v
            .extract::<i64>()
            .map(|x| {
                if identifier {
                    x.to_string()
                } else {
                    count(x as f64)
                }
            })
            .unwrap_or_default(),
        other => other.to_string(),
    }
}

/// `yes` / `no`, the report's one spelling of a boolean.
pub(crate) fn yes_no(b: bool) -> &'static str {
    if b {
        "yes"
    } else {
        "no"
    }
}

/// Render any DataFrame as a table, at most `max_rows` rows (the caption says when cut).
pub(crate) fn render(df: &DataFrame, caption: &str, max_rows: usize) -> Table {
    let header: Vec<String> = df
        .get_column_names()
        .iter()
        .map(|c| c.to_string())
        .collect();
    let numeric: Vec<bool> = df
        .columns()
        .iter()
        .map(|c| c.dtype().is_primitive_numeric())
        .collect();
    let ident: Vec<bool> = header
        .iter()
        .map(|h| IDENTIFIERS.contains(&h.as_str()))
        .collect();
    let n = df.height().min(max_rows);
    let rows = (0..n)
        .map(|i| {
            df.columns()
                .iter()
                .enumerate()
                .map(|(j, c)| c.get(i).map(|v| cell_text(v, ident[j])).unwrap_or_default())
                .collect()
        })
        .collect();
    let caption = if df.height() > max_rows {
        format!("{caption} (first {max_rows} of {} rows)", df.height())
    } else {
        caption.to_string()
    };
    Table {
        caption,
        header,
        rows,
        numeric,
        flags: Vec::new(),
    }
}
