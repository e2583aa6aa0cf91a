//! Model against field: for every group and AIS level of `field_mais`, the model's share and
//! count beside the field's weighted share with its design-based standard error and 95% interval,
//! their difference, and whether the model lies inside the interval.

use polars::prelude::*;
use std::path::Path;

use super::{tables, HarmError};
use crate::table::Columns;

const FIELD_COLUMNS: [&str; 17] = [
    "sample",
    "years",
    "mode",
    "vehicle",
    "partner",
    "mais",
    "share",
    "share_se",
    "ci_lo",
    "ci_hi",
    "annual_occupants",
    "rows",
    "unknown_share",
    "at_least_share",
    "at_least_se",
    "at_least_ci_lo",
    "at_least_ci_hi",
];

/// Columns of `validation.parquet`, in order.
pub const VALIDATION_COLUMNS: [&str; 25] = [
    "sample",
    "years",
    "fit_relation",
    "mode",
    "vehicle",
    "partner",
    "mais",
    "model_share",
    "model_occupants",
    "field_share",
    "field_se",
    "ci_lo",
    "ci_hi",
    "difference",
    "z",
    "in_interval",
    "field_annual_occupants",
    "field_rows",
    "field_unknown_share",
    "model_at_least",
    "field_at_least",
    "field_at_least_se",
    "at_least_ci_lo",
    "at_least_ci_hi",
    "at_least_in_interval",
];

/// The model's share of MAIS ≥ each row's level within the row's group (null where the model
/// lacks a level of the group).
fn at_least(df: &DataFrame) -> Result<Vec<Option<f64>>, HarmError> {
    let path = Path::new("validation.parquet");
    let c = Columns::new(df, path);
    let (m, v, w) = (c.str("mode")?, c.str("vehicle")?, c.str("partner")?);
    let mais = c.i64("mais")?;
    let share = c.f64("model_share")?;
    let group = |i: usize| (m[i].clone(), v[i].clone(), w[i].clone());
    Ok((0..df.height())
        .map(|i| {
            let level = mais[i]?;
            (0..df.height())
                .filter(|&j| group(j) == group(i) && mais[j].is_some_and(|k| k >= level))
                .map(|j| share[j])
                .sum::<Option<f64>>()
        })
        .collect())
}

/// Join one sample's rows of the field table with the harm table of that sample's case weights.
/// Every field row of the sample is kept; a field group the model does not have (a grid
/// without that vehicle class, say) gets null model columns and a null `in_interval`, which the
/// report lists. `fit_relation` says how the sample's years stand to the fit years of the
/// field-fitted quantities. A share counts as inside its interval within
/// [`INTERVAL_TOLERANCE`](super::dose::INTERVAL_TOLERANCE).
pub fn validation_table(
    harm: &DataFrame,
    field_mais: &DataFrame,
    sample: &str,
    fit_relation: &str,
) -> Result<DataFrame, HarmError> {
    let path = Path::new(tables::FIELD_MAIS);
    let cols = Columns::new(field_mais, path);
    for c in ["sample", "years", "mode", "vehicle", "partner"] {
        cols.str(c)?;
    }
    cols.i64("mais")?;
    for c in &FIELD_COLUMNS[6..] {
        cols.f64(c)?;
    }
    let tol = super::dose::INTERVAL_TOLERANCE;
    let field = field_mais
        .clone()
        .lazy()
        .filter(col("sample").eq(lit(sample.to_string())))
        .select([
            col("sample"),
            col("years"),
            lit(fit_relation.to_string()).alias("fit_relation"),
            col("mode"),
            col("vehicle"),
            col("partner"),
            col("mais").cast(DataType::Int32),
            col("share").cast(DataType::Float64).alias("field_share"),
            col("share_se").cast(DataType::Float64).alias("field_se"),
            col("ci_lo").cast(DataType::Float64),
            col("ci_hi").cast(DataType::Float64),
            col("annual_occupants")
                .cast(DataType::Float64)
                .alias("field_annual_occupants"),
            col("rows").cast(DataType::Int64).alias("field_rows"),
            col("unknown_share")
                .cast(DataType::Float64)
                .alias("field_unknown_share"),
            col("at_least_share")
                .cast(DataType::Float64)
                .alias("field_at_least"),
            col("at_least_se")
                .cast(DataType::Float64)
                .alias("field_at_least_se"),
            col("at_least_ci_lo").cast(DataType::Float64),
            col("at_least_ci_hi").cast(DataType::Float64),
        ])
        .with_row_index("field_row", None);
    let model = harm.clone().lazy().select([
        col("mode"),
        col("vehicle"),
        col("partner"),
        col("mais").cast(DataType::Int32),
        col("share").alias("model_share"),
        col("expected_occupants").alias("model_occupants"),
    ]);
    let keys = || [col("mode"), col("vehicle"), col("partner"), col("mais")];
    let out = field
        .join(model, keys(), keys(), JoinArgs::new(JoinType::Left))
        .sort(["field_row"], Default::default())
        .with_columns([(col("model_share") - col("field_share")).alias("difference")])
        .with_columns([
            when(col("field_se").gt(lit(0.0)))
                .then(col("difference") / col("field_se"))
                .otherwise(lit(NULL).cast(DataType::Float64))
                .alias("z"),
            (col("model_share")
                .gt_eq(col("ci_lo") - lit(tol))
                .and(col("model_share").lt_eq(col("ci_hi") + lit(tol))))
            .alias("in_interval"),
        ])
        .collect()?;
    let model_at_least = at_least(&out)?;
    let out = out
        .lazy()
        .with_column(lit(Series::new("model_at_least".into(), model_at_least)))
        .with_column(
            (col("model_at_least")
                .gt_eq(col("at_least_ci_lo") - lit(tol))
                .and(col("model_at_least").lt_eq(col("at_least_ci_hi") + lit(tol))))
            .alias("at_least_in_interval"),
        )
        .select(
            VALIDATION_COLUMNS
                .iter()
                .map(|c| col(*c))
                .collect::<Vec<_>>(),
        )
        .collect()?;
    Ok(out)
}
