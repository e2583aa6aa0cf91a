//! The columns the ingest uses from each table and their conversion from a raw frame (any
//! reader, any stored type) to one typed frame: integer codes as `i32`, measurements as `f64`,
//! letter codes as text.
//!
//! A key or weight value that does not convert (text in a number column, a fraction in a code
//! column) makes its row unusable: the row keeps its place with the first such column recorded
//! in [`Q_REASON`] / [`Q_COLUMN`] / [`Q_VALUE`], so the quarantine can name it. Any other value
//! that does not convert becomes unknown for that field only, with the reason and the value as
//! read in the row's [`fault_column`] / [`fault_value_column`] (the row is kept; the value as
//! read stays in every row until `quarantine::mark_values` keeps it only where a value was
//! set unknown). A column in
//! which *no* value converts is not a bad row but the wrong type of column: an error for the file.

use polars::prelude::*;
use std::path::Path;

use super::read::{TableKind, LINE};
use super::sas::missing_column;
use super::CdsError;

/// The reason of a value that does not convert to its column's type.
pub(crate) const UNPARSEABLE: &str = "unparseable";

/// Quarantine columns carried through the pipeline (null while a row is usable).
pub(crate) const Q_REASON: &str = "__q_reason";
pub(crate) const Q_COLUMN: &str = "__q_column";
pub(crate) const Q_VALUE: &str = "__q_value";

/// How a column is stored once typed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// An integer code or count (`i32`).
    Int,
    /// A measurement or weight (`f64`).
    Float,
    /// A letter code.
    Text,
}

impl Kind {
    fn describe(self) -> &'static str {
        match self {
            Kind::Int => "an integer",
            Kind::Float => "a number",
            Kind::Text => "text",
        }
    }
    pub(crate) fn dtype(self) -> DataType {
        match self {
            Kind::Int => DataType::Int32,
            Kind::Float => DataType::Float64,
            Kind::Text => DataType::String,
        }
    }
}

/// The NASS columns read from each table.
pub fn columns(table: TableKind) -> &'static [(&'static str, Kind)] {
    use Kind::*;
    match table {
        TableKind::Gv => &[
            ("PSU", Int),
            ("CASENO", Int),
            ("VEHNO", Int),
            ("BODYTYPE", Int),
            ("DVTOTAL", Float),
            ("DVEST", Int),
            ("RATWGT", Float),
        ],
        TableKind::Ve => &[
            ("PSU", Int),
            ("CASENO", Int),
            ("VEHNO", Int),
            ("GAD1", Text),
            ("DOF1", Int),
            ("OBJCONT1", Int),
            ("EXTENT1", Int),
            ("RATWGT", Float),
        ],
        TableKind::Oa => &[
            ("PSU", Int),
            ("CASENO", Int),
            ("VEHNO", Int),
            ("OCCNO", Int),
            ("SEATPOS", Int),
            ("AGE", Int),
            ("SEX", Int),
            ("HEIGHT", Int),
            ("MANUSE", Int),
            ("BAGAVAIL", Int),
            ("MAIS", Int),
            ("DEATH", Int),
            ("RATWGT", Float),
            ("STRATIF", Text),
        ],
    }
}

/// Columns of [`columns`] a file may lack: every row's value is then unknown, and the ledger
/// says so (`set_unknown`, rule [`COLUMN_ABSENT`]). OA.STRATIF, the case stratum, is in every
/// NASS CDS OA table of 2004–2011 but not in every table a user may bring, and only the
/// stratified variance reads it (`[validation] variance_strata`).
pub fn optional_columns(table: TableKind) -> &'static [&'static str] {
    match table {
        TableKind::Oa => &["STRATIF"],
        TableKind::Gv | TableKind::Ve => &[],
    }
}

/// The ledger rule of an optional column a file does not have.
pub(crate) const COLUMN_ABSENT: &str = "column_absent";

/// Key columns of a table's rows (within a year).
pub(crate) fn keys(table: TableKind) -> &'static [&'static str] {
    match table {
        TableKind::Gv | TableKind::Ve => &["PSU", "CASENO", "VEHNO"],
        TableKind::Oa => &["PSU", "CASENO", "VEHNO", "OCCNO"],
    }
}

/// Columns whose unusable value makes the whole row unusable: the keys and the weight. Every
/// other column of [`columns`] is a value column: a bad value there is only unknown.
pub(crate) fn row_columns(table: TableKind) -> Vec<&'static str> {
    let mut v = keys(table).to_vec();
    v.push("RATWGT");
    v
}

/// The value columns of `table` (see [`row_columns`]), with their kind.
pub(crate) fn value_columns(table: TableKind) -> Vec<(&'static str, Kind)> {
    let rows = row_columns(table);
    columns(table)
        .iter()
        .copied()
        .filter(|(n, _)| !rows.contains(n))
        .collect()
}

/// Why a value column's value was set unknown (null while the value is usable or missing).
pub(crate) fn fault_column(name: &str) -> String {
    format!("__vf_{name}")
}

/// The value as read, where [`fault_column`] is set.
pub(crate) fn fault_value_column(name: &str) -> String {
    format!("__vv_{name}")
}

/// The raw value as text (for the quarantine), whatever its stored type. Readers deliver text
/// trimmed (see [`super::read::RawReader`]): Polars' whitespace strip is slow.
fn raw_text(name: &str, dtype: &DataType) -> Expr {
    match dtype {
        DataType::String => col(name),
        _ => col(name).cast(DataType::String),
    }
}

/// The typed value: null when missing or not convertible.
fn typed(name: &str, kind: Kind, dtype: &DataType) -> Expr {
    let c = col(name);
    match (kind, dtype) {
        (Kind::Text, DataType::String) => when(c.clone().eq(lit(""))).then(lit(NULL)).otherwise(c),
        (Kind::Text, _) => c.cast(DataType::String),
        (Kind::Int, d) if d.is_integer() => c.cast(DataType::Int32),
        (Kind::Int, _) | (Kind::Float, _) => {
            let x = match dtype {
                DataType::String => c.cast(DataType::Float64),
                _ => c.cast(DataType::Float64),
            };
            let finite = x.clone().is_finite();
            match kind {
                Kind::Float => when(finite).then(x).otherwise(lit(NULL)),
                _ => {
                    // Integral and within i32 (no `floor`/`abs` features: compare with a
                    // truncating cast instead).
                    let whole = x
                        .clone()
                        .eq(x.clone().cast(DataType::Int64).cast(DataType::Float64))
                        .and(x.clone().lt_eq(lit(f64::from(i32::MAX))))
                        .and(x.clone().gt_eq(lit(f64::from(i32::MIN))));
                    when(finite.and(whole))
                        .then(x.cast(DataType::Int32))
                        .otherwise(lit(NULL))
                }
            }
        }
    }
}

/// The SAS missing code of a number column (`X__missing`, see [`super::sas::missing`]): as the
/// SAS reader gives it, null for formats without codes (CSV, Parquet).
fn missing_code(name: &str, schema: &Schema) -> Expr {
    let code = missing_column(name);
    match schema.get(&code) {
        Some(_) => col(code.as_str()).cast(DataType::String),
        None => lit(NULL).cast(DataType::String),
    }
    .alias(code)
}

fn convertible(kind: Kind, dtype: &DataType) -> bool {
    match kind {
        Kind::Text => {
            dtype.is_primitive_numeric() || matches!(dtype, DataType::String | DataType::Null)
        }
        Kind::Int | Kind::Float => {
            dtype.is_primitive_numeric() || matches!(dtype, DataType::String | DataType::Null)
        }
    }
}

/// Index of a row's source file in the slice given to [`type_frames`].
pub(crate) const SRC: &str = "__src";

/// Convert a raw frame of `table` read from `path` to typed columns, marking rows whose values
/// do not convert. Errors when a column is of the wrong type as a whole.
pub(crate) fn type_frame(
    path: &Path,
    table: TableKind,
    raw: DataFrame,
) -> Result<DataFrame, CdsError> {
    let mut raw = raw;
    let n = raw.height();
    raw.with_column(Column::new_scalar(SRC.into(), Scalar::from(0u32), n))
        .map_err(|e| CdsError::polars(path, e))?;
    let mut out = type_frames(&[path.to_path_buf()], table, raw)?;
    out.drop_in_place(SRC)
        .map_err(|e| CdsError::polars(path, e))?;
    Ok(out)
}

/// [`type_frame`] for the raw frames of several files of one table stacked together (one Polars
/// query instead of one per file); `raw` has [`SRC`], the row's index into `paths`. Columns
/// other than the table's own pass through.
pub(crate) fn type_frames(
    paths: &[std::path::PathBuf],
    table: TableKind,
    raw: DataFrame,
) -> Result<DataFrame, CdsError> {
    let first = paths.first().cloned().unwrap_or_default();
    let spec = columns(table);
    let schema = raw.schema().clone();
    let dtype_of = |name: &str| schema.get(name).cloned().unwrap_or(DataType::Null);
    for &(name, kind) in spec {
        let d = dtype_of(name);
        if !convertible(kind, &d) {
            return Err(CdsError::WrongType {
                path: first.clone(),
                line: 1,
                column: name.to_string(),
                expected: kind.describe(),
                found: format!("a column of type {d}"),
            });
        }
    }
    let own: Vec<&str> = spec.iter().map(|(n, _)| *n).collect();
    let passthrough: Vec<String> = schema
        .iter_names()
        .map(|n| n.to_string())
        // SAS missing-code columns are rebuilt for every number column by `missing_code`.
        .filter(|n| !own.contains(&n.as_str()) && !n.ends_with(super::sas::MISSING_SUFFIX))
        .collect();
    // Three flat steps (typed values, failure flags, first failure) keep the expression
    // trees shallow: nesting the conversions inside the when-chains is slow to optimise.
    let mut step1: Vec<Expr> = passthrough.iter().map(|n| col(n.as_str())).collect();
    let mut step2: Vec<Expr> = Vec::new();
    for &(name, kind) in spec {
        let d = dtype_of(name);
        step1.push(typed(name, kind, &d).cast(kind.dtype()).alias(name));
        step1.push(raw_text(name, &d).alias(format!("__raw_{name}")));
        if kind != Kind::Text {
            step1.push(missing_code(name, &schema));
        }
        let raw_c = col(format!("__raw_{name}"));
        step2.push(
            raw_c
                .clone()
                .is_not_null()
                .and(raw_c.neq(lit("")))
                .and(col(name).is_null())
                .alias(format!("__fail_{name}")),
        );
    }
    let null_s = || lit(NULL).cast(DataType::String);
    let (mut reason, mut column, mut value) = (null_s(), null_s(), null_s());
    let row_cols = row_columns(table);
    let mut faults: Vec<Expr> = Vec::new();
    for &(name, _) in spec {
        if row_cols.contains(&name) {
            continue;
        }
        faults.push(
            when(col(format!("__fail_{name}")))
                .then(lit(UNPARSEABLE))
                .otherwise(null_s())
                .alias(fault_column(name)),
        );
        // The value as read, for every row: the range and code checks downstream keep it
        // where they set the value unknown (`quarantine::mark_values` clears the rest).
        faults.push(col(format!("__raw_{name}")).alias(fault_value_column(name)));
    }
    for &(name, _) in spec.iter().rev().filter(|(n, _)| row_cols.contains(n)) {
        let cond = col(format!("__fail_{name}"));
        reason = when(cond.clone()).then(lit(UNPARSEABLE)).otherwise(reason);
        column = when(cond.clone()).then(lit(name)).otherwise(column);
        value = when(cond)
            .then(col(format!("__raw_{name}")))
            .otherwise(value);
    }
    let mut names: Vec<String> = passthrough.clone();
    names.extend(own.iter().map(|n| n.to_string()));
    names.extend([Q_REASON, Q_COLUMN, Q_VALUE].map(String::from));
    for &(name, _) in spec.iter().filter(|(n, _)| !row_cols.contains(n)) {
        names.push(fault_column(name));
        names.push(fault_value_column(name));
    }
    names.extend(
        spec.iter()
            .filter(|(_, k)| *k != Kind::Text)
            .map(|(n, _)| missing_column(n)),
    );
    let out = raw
        .lazy()
        .select(step1)
        .with_columns(step2)
        .with_columns(
            [
                reason.alias(Q_REASON),
                column.alias(Q_COLUMN),
                value.alias(Q_VALUE),
            ]
            .into_iter()
            .chain(faults)
            .collect::<Vec<_>>(),
        )
        .collect()
        .map_err(|e| CdsError::polars(&first, e))?;

    reject_unconvertible_columns(&out, paths, spec)?;
    out.select(names).map_err(|e| CdsError::polars(&first, e))
}

/// A column of a file where values are present but none converts is the wrong type, not bad
/// rows: the error names the file and its first failing row. `out` is the typed query's result,
/// with each column's failure flags and raw text.
fn reject_unconvertible_columns(
    out: &DataFrame,
    paths: &[std::path::PathBuf],
    spec: &[(&str, Kind)],
) -> Result<(), CdsError> {
    let first = paths.first().cloned().unwrap_or_default();
    let src: Vec<u32> = out
        .column(SRC)
        .and_then(|c| c.u32().map(|c| c.iter().map(|v| v.unwrap_or(0)).collect()))
        .map_err(|e| CdsError::polars(&first, e))?;
    let lines: Vec<i64> = out
        .column(LINE)
        .and_then(|c| c.i64().map(|c| c.iter().map(|v| v.unwrap_or(0)).collect()))
        .map_err(|e| CdsError::polars(&first, e))?;
    for &(name, kind) in spec {
        let flag = out
            .column(&format!("__fail_{name}"))
            .and_then(|c| c.bool().cloned())
            .map_err(|e| CdsError::polars(&first, e))?;
        let ok = out
            .column(name)
            .map(|c| c.is_not_null())
            .map_err(|e| CdsError::polars(&first, e))?;
        // Per file: (rows failing, rows converted, first failing row).
        let mut per: Vec<(usize, usize, Option<usize>)> = vec![(0, 0, None); paths.len()];
        for (i, (f, o)) in flag.iter().zip(ok.iter()).enumerate() {
            let e = &mut per[src[i] as usize];
            if f == Some(true) {
                e.0 += 1;
                e.2.get_or_insert(i);
            }
            if o == Some(true) {
                e.1 += 1;
            }
        }
        if let Some((k, &(_, _, Some(row)))) = per
            .iter()
            .enumerate()
            .find(|(_, (fail, ok, _))| *fail > 0 && *ok == 0)
        {
            let value = out
                .column(&format!("__raw_{name}"))
                .ok()
                .and_then(|c| c.get(row).ok())
                .map(|v| v.str_value().to_string())
                .unwrap_or_default();
            return Err(CdsError::WrongType {
                path: paths[k].clone(),
                line: lines[row] as u64,
                column: name.to_string(),
                expected: kind.describe(),
                found: format!("`{value}` (no value of the column is {})", kind.describe()),
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ve_frame(dof: Column) -> DataFrame {
        let n = dof.len();
        DataFrame::new_infer_height(vec![
            Column::new(LINE.into(), (1..=n as i64).collect::<Vec<_>>()),
            Column::new("PSU".into(), vec![2i64; n]),
            Column::new("CASENO".into(), (1..=n as i64).collect::<Vec<_>>()),
            Column::new("VEHNO".into(), vec![1.0f64; n]),
            Column::new("GAD1".into(), vec![Some("F"); n]),
            dof,
            Column::new("OBJCONT1".into(), vec![Some("42"); n]),
            Column::new("EXTENT1".into(), vec![Some("2"); n]),
            Column::new("RATWGT".into(), vec![Some("1.5"); n]),
        ])
        .unwrap()
    }

    #[test]
    fn numeric_codes_stored_as_floats_must_be_whole() {
        // SAS readers return integers as f64: 72.0 is code 72, 12.5 is not a code.
        let df = ve_frame(Column::new(
            "DOF1".into(),
            [Some(72.0f64), Some(12.5), None],
        ));
        let t = type_frame(Path::new("ve.sas7bdat"), TableKind::Ve, df).unwrap();
        let dof: Vec<Option<i32>> = t.column("DOF1").unwrap().i32().unwrap().iter().collect();
        assert_eq!(dof, vec![Some(72), None, None]);
        // DOF1 is a value column: the row stays, the value is unknown, the fault is recorded.
        let r: Vec<Option<&str>> = t.column(Q_REASON).unwrap().str().unwrap().iter().collect();
        assert_eq!(r, vec![None, None, None]);
        let f = t
            .column(&fault_column("DOF1"))
            .unwrap()
            .str()
            .unwrap()
            .clone();
        assert_eq!(
            f.iter().collect::<Vec<_>>(),
            vec![None, Some("unparseable"), None]
        );
        let v = t
            .column(&fault_value_column("DOF1"))
            .unwrap()
            .str()
            .unwrap()
            .clone();
        assert_eq!(v.get(1), Some("12.5"));
        let g: Vec<Option<&str>> = t.column("GAD1").unwrap().str().unwrap().iter().collect();
        assert_eq!(g[0], Some("F"));
        // A key that does not convert quarantines the row.
        let mut df = ve_frame(Column::new("DOF1".into(), [Some(1.0f64), None, None]));
        df.with_column(Column::new("VEHNO".into(), [1.0f64, 1.5, 2.0]))
            .unwrap();
        let t = type_frame(Path::new("ve.sas7bdat"), TableKind::Ve, df).unwrap();
        let r: Vec<Option<&str>> = t.column(Q_REASON).unwrap().str().unwrap().iter().collect();
        assert_eq!(r, vec![None, Some("unparseable"), None]);
        let c: Vec<Option<&str>> = t.column(Q_COLUMN).unwrap().str().unwrap().iter().collect();
        assert_eq!(c[1], Some("VEHNO"));
    }

    #[test]
    fn a_column_with_no_convertible_value_is_the_wrong_type() {
        let df = ve_frame(Column::new("DOF1".into(), [Some("x"), Some("y"), None]));
        let e = type_frame(Path::new("ve2005.csv"), TableKind::Ve, df)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("ve2005.csv, line 1, column `DOF1`") && e.contains("`x`"),
            "{e}"
        );
        let df = ve_frame(Column::new("DOF1".into(), [Some(true), Some(false), None]));
        let e = type_frame(Path::new("ve.parquet"), TableKind::Ve, df)
            .unwrap_err()
            .to_string();
        assert!(e.contains("`DOF1`") && e.contains("bool"), "{e}");
    }
}
