//! `field_design.parquet`: the design behind every design-based SE and interval of a sample's
//! field tables (`field_mais`, `field_dose`, `field_belt_ratio`): which strata, how many strata
//! and clusters, how single-cluster strata are treated and the t intervals' degrees of freedom.
//! The report states it beside the intervals; the R check (`tests/r/field_se_check.R`)
//! rebuilds the same design.

use polars::prelude::*;
use std::collections::HashSet;

use super::dose::Sample;
use super::input::Occupants;

/// One row of `field_design.parquet`.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct DesignRow {
    pub(crate) sample: &'static str,
    pub(crate) years: String,
    pub(crate) variance_strata: &'static str,
    pub(crate) lonely_psu: &'static str,
    pub(crate) strata: usize,
    pub(crate) clusters: usize,
    /// Distinct (year, PSU) among the clusters.
    pub(crate) psus: usize,
    pub(crate) lonely_strata: usize,
    pub(crate) unknown_stratif_rows: usize,
    pub(crate) df: usize,
}

/// The design of one sample (its occupants).
pub(crate) fn design_row(sample: &Sample, occ: &Occupants) -> DesignRow {
    let strata = occ.strata();
    let psus: HashSet<(i64, i64)> = occ.clusters.iter().map(|c| (c.year, c.psu)).collect();
    DesignRow {
        sample: sample.name,
        years: sample.years.to_string(),
        variance_strata: occ.design.strata.as_str(),
        lonely_psu: occ.design.lonely.as_str(),
        strata: strata.n,
        clusters: strata.n_clusters(),
        psus: psus.len(),
        lonely_strata: strata.sizes().iter().filter(|&&n| n == 1).count(),
        unknown_stratif_rows: occ.rows.iter().filter(|o| !o.stratif_known).count(),
        df: strata.df(),
    }
}

pub(crate) fn to_frame(rows: &[DesignRow]) -> PolarsResult<DataFrame> {
    let int = |f: fn(&DesignRow) -> usize| rows.iter().map(|r| f(r) as i64).collect::<Vec<_>>();
    df!(
        "sample" => rows.iter().map(|r| r.sample).collect::<Vec<_>>(),
        "years" => rows.iter().map(|r| r.years.as_str()).collect::<Vec<_>>(),
        "variance_strata" => rows.iter().map(|r| r.variance_strata).collect::<Vec<_>>(),
        "lonely_psu" => rows.iter().map(|r| r.lonely_psu).collect::<Vec<_>>(),
        "strata" => int(|r| r.strata),
        "clusters" => int(|r| r.clusters),
        "psus" => int(|r| r.psus),
        "lonely_strata" => int(|r| r.lonely_strata),
        "unknown_stratif_rows" => int(|r| r.unknown_stratif_rows),
        "df" => int(|r| r.df),
    )
}
