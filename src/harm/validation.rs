//! Model against field: for every group and AIS level of `field_mais`, the model's share and
//! count beside the field's weighted share with its design-based standard error and 95% interval,
//! their difference, and whether the model lies inside the interval.

use polars::prelude::*;
use std::path::Path;

use super::HarmError;
use crate::layout;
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
pub(crate) const VALIDATION_COLUMNS: [&str; 25] = [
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

/// Absolute tolerance of the interval checks (`in_interval`, `at_least_in_interval`): a model
/// share within this distance of an interval end counts as inside. Model shares are sums of at
/// most a few thousand products (rounding ~1e-15), and the field's interval ends are clipped to
/// [0, 1] exactly, so without it the always-true MAIS ≥ 0 row (model Σ = 1 up to rounding,
/// interval [1, 1]) could fail; 1e-9 is far below any difference the report shows (0.1 %).
pub const INTERVAL_TOLERANCE: f64 = 1e-9;

/// `lo − tol ≤ x ≤ hi + tol` (null when any of them is null).
fn inside(x: &str, lo: &str, hi: &str) -> Expr {
    col(x)
        .gt_eq(col(lo) - lit(INTERVAL_TOLERANCE))
        .and(col(x).lt_eq(col(hi) + lit(INTERVAL_TOLERANCE)))
}

/// The model's share of MAIS ≥ each row's level within the row's group (null where the model
/// lacks a level of the group).
fn at_least(df: &DataFrame) -> Result<Vec<Option<f64>>, HarmError> {
    let path = Path::new("validation.parquet");
    let c = Columns::new(df, path);
    let (m, v, w) = (c.str("mode")?, c.str("vehicle")?, c.str("partner")?);
    let mais = c.i64("mais")?;
    let share = c.f64("model_share")?;
    // Each group's rows in row order, found once (not by comparing every pair's labels).
    type Labels<'a> = (&'a Option<String>, &'a Option<String>, &'a Option<String>);
    let mut groups: std::collections::HashMap<Labels, Vec<usize>> =
        std::collections::HashMap::new();
    for i in 0..df.height() {
        groups.entry((&m[i], &v[i], &w[i])).or_default().push(i);
    }
    Ok((0..df.height())
        .map(|i| {
            let level = mais[i]?;
            let terms = groups[&(&m[i], &v[i], &w[i])]
                .iter()
                .filter(|&&j| mais[j].is_some_and(|k| k >= level))
                .map(|&j| share[j])
                .collect::<Option<Vec<f64>>>()?;
            Some(crate::table::stable_sum(terms))
        })
        .collect())
}

/// Join one sample's rows of the field table with the harm table of that sample's case weights.
/// Every field row of the sample is kept; a field group the model does not have (a grid
/// without that vehicle class, say) gets null model columns and a null `in_interval`, which the
/// report lists. `fit_relation` says how the sample's years stand to the fit years of the
/// field-fitted quantities. A share counts as inside its interval within
/// [`INTERVAL_TOLERANCE`].
pub fn validation_table(
    harm: &DataFrame,
    field_mais: &DataFrame,
    sample: &str,
    fit_relation: &str,
) -> Result<DataFrame, HarmError> {
    let path = Path::new(layout::FIELD_MAIS);
    let cols = Columns::new(field_mais, path);
    for c in ["sample", "years", "mode", "vehicle", "partner"] {
        cols.str(c)?;
    }
    cols.i64("mais")?;
    for c in &FIELD_COLUMNS[6..] {
        cols.f64(c)?;
    }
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
            inside("model_share", "ci_lo", "ci_hi").alias("in_interval"),
        ])
        .collect()?;
    let model_at_least = at_least(&out)?;
    let out = out
        .lazy()
        .with_column(lit(Series::new("model_at_least".into(), model_at_least)))
        .with_column(
            inside("model_at_least", "at_least_ci_lo", "at_least_ci_hi")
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
