//! What the harm tables carry for their readers beyond the sums: the pipeline they belong to
//! (`scenario`), harm in fatal equivalents, and the per-case table the harm stage summed.

use polars::prelude::*;

use super::inputs::{s_columns, CASE_KEYS};
use super::HarmError;

/// Name of the column that says which pipeline (the run's, or a scenario's) a row belongs to.
pub(crate) const SCENARIO: &str = "scenario";
/// Harm in fatal equivalents: expected occupants × the level's harm weight.
pub(crate) const FATAL_EQUIVALENTS: &str = "harm_fatal_equivalents";

/// `df` with a first column `scenario` = `name` (replaced if present).
pub(crate) fn with_scenario(df: DataFrame, name: &str) -> Result<DataFrame, HarmError> {
    let mut df = df.drop_many([SCENARIO]);
    let n = df.height();
    df.insert_column(0, Column::new(SCENARIO.into(), vec![name; n]))?;
    Ok(df)
}

/// A harm-shaped table (`mais`, `expected_occupants`) with `harm_fatal_equivalents` =
/// expected_occupants × `weights[mais]` after `expected_deaths` (or at the end).
pub(crate) fn with_fatal_equivalents(
    df: DataFrame,
    weights: &[f64],
) -> Result<DataFrame, HarmError> {
    let cols = crate::table::Columns::new(&df, std::path::Path::new("harm.parquet"));
    let mais = cols.i64("mais")?;
    let occ = cols.f64("expected_occupants")?;
    let fe: Vec<Option<f64>> = mais
        .iter()
        .zip(&occ)
        .map(|(k, o)| {
            let w = weights.get(usize::try_from((*k)?).ok()?)?;
            Some(o.as_ref()? * w)
        })
        .collect();
    let mut df = df.drop_many([FATAL_EQUIVALENTS]);
    let at = df
        .get_column_index("expected_deaths")
        .map_or(df.width(), |i| i + 1);
    df.insert_column(at, Column::new(FATAL_EQUIVALENTS.into(), fe))?;
    Ok(df)
}

/// The per-case table of joined cases (`harm_cases.parquet`): case id and keys, the adjusted
/// weight and annual occupants, s0..s6 and (when present) d0..d6, in case order.
pub(crate) fn cases_table(joined: &DataFrame) -> Result<DataFrame, HarmError> {
    let mut names: Vec<String> = vec!["case_id".into()];
    names.extend(CASE_KEYS.iter().map(|k| k.to_string()));
    names.extend(["p".to_string(), "annual_occupants".to_string()]);
    names.extend(s_columns());
    names.extend(
        super::AIS_LEVELS
            .map(|k| format!("d{k}"))
            .filter(|d| joined.column(d).is_ok()),
    );
    Ok(joined
        .select(names)?
        .sort(["case_id"], Default::default())?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fatal_equivalents_weigh_each_level() {
        let df = df!(
            "mais" => [0i32, 3, 6],
            "expected_occupants" => [10.0, 2.0, 1.0],
            "expected_deaths" => [0.0, 0.1, 0.9],
        )
        .unwrap();
        let w = [0.0, 0.002, 0.0155, 0.0575, 0.1875, 0.7625, 1.0];
        let out = with_scenario(with_fatal_equivalents(df, &w).unwrap(), "base").unwrap();
        let fe: Vec<Option<f64>> = out
            .column(FATAL_EQUIVALENTS)
            .unwrap()
            .f64()
            .unwrap()
            .iter()
            .collect();
        assert_eq!(fe, vec![Some(0.0), Some(2.0 * 0.0575), Some(1.0)]);
        assert_eq!(out.get_column_names()[0].as_str(), SCENARIO);
        assert_eq!(out.get_column_names()[4].as_str(), FATAL_EQUIVALENTS);
    }
}
