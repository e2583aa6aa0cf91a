//! One column of a table as a plain vector, for assertions: the readers every test module
//! shares. The numeric and `opt_strs` readers cast to the vector's type first (so an integer
//! column reads as `f64` too); `strs` and `all_strs` need a string column. The `all_*` readers
//! also assert that the column has no nulls, naming it.

use polars::prelude::*;

fn cast(df: &DataFrame, c: &str, to: &DataType) -> Column {
    df.column(c)
        .unwrap_or_else(|e| panic!("column `{c}`: {e}"))
        .cast(to)
        .unwrap_or_else(|e| panic!("column `{c}` as {to}: {e}"))
}

fn no_nulls<T>(c: &str, v: Vec<Option<T>>) -> Vec<T> {
    v.into_iter()
        .enumerate()
        .map(|(i, x)| x.unwrap_or_else(|| panic!("column `{c}`: null at row {i}")))
        .collect()
}

/// A numeric column as `f64`, nulls kept.
pub fn f64s(df: &DataFrame, c: &str) -> Vec<Option<f64>> {
    cast(df, c, &DataType::Float64)
        .f64()
        .unwrap()
        .iter()
        .collect()
}

/// A numeric column as `i64`, nulls kept.
pub fn i64s(df: &DataFrame, c: &str) -> Vec<Option<i64>> {
    cast(df, c, &DataType::Int64)
        .i64()
        .unwrap()
        .iter()
        .collect()
}

/// Any column as text, nulls kept.
pub fn opt_strs(df: &DataFrame, c: &str) -> Vec<Option<String>> {
    cast(df, c, &DataType::String)
        .str()
        .unwrap()
        .iter()
        .map(|v| v.map(str::to_string))
        .collect()
}

/// A string column, a null read as "".
pub fn strs(df: &DataFrame, c: &str) -> Vec<String> {
    string_column(df, c)
        .iter()
        .map(|v| v.unwrap_or("").to_string())
        .collect()
}

/// A numeric column without nulls, as `f64`.
pub fn all_f64s(df: &DataFrame, c: &str) -> Vec<f64> {
    no_nulls(c, f64s(df, c))
}

/// A numeric column without nulls, as `i64`.
pub fn all_i64s(df: &DataFrame, c: &str) -> Vec<i64> {
    no_nulls(c, i64s(df, c))
}

/// A string column without nulls.
pub fn all_strs(df: &DataFrame, c: &str) -> Vec<String> {
    no_nulls(
        c,
        string_column(df, c)
            .iter()
            .map(|v| v.map(str::to_string))
            .collect(),
    )
}

fn string_column<'a>(df: &'a DataFrame, c: &str) -> &'a StringChunked {
    df.column(c)
        .unwrap_or_else(|e| panic!("column `{c}`: {e}"))
        .str()
        .unwrap_or_else(|e| panic!("column `{c}` is not text: {e}"))
}
