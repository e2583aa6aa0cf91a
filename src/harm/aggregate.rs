//! Harm by group: expected annual occupants at each AIS level, Σ_i N p_i s_ik over the cases of a
//! group, for the total environment, by mode, by vehicle, by mode × vehicle and, for head-on
//! crashes, by subject vehicle × partner. Marginalised columns hold `all` (the field tables'
//! convention, so single-vehicle groups have partner `all`).

use polars::prelude::*;

use super::inputs::s_columns;
use super::{HarmError, AIS_LEVELS, ALL};

/// One grouping of the harm table: the columns kept, and an optional row filter.
struct Grouping {
    keys: &'static [&'static str],
    headon_only: bool,
}

const GROUPINGS: [Grouping; 5] = [
    Grouping {
        keys: &[],
        headon_only: false,
    },
    Grouping {
        keys: &["mode"],
        headon_only: false,
    },
    Grouping {
        keys: &["vehicle"],
        headon_only: false,
    },
    Grouping {
        keys: &["mode", "vehicle"],
        headon_only: false,
    },
    Grouping {
        keys: &["mode", "vehicle", "partner"],
        headon_only: true,
    },
];

const GROUP_COLUMNS: [&str; 3] = ["mode", "vehicle", "partner"];

/// Columns of `harm.parquet`, in order.
pub const HARM_COLUMNS: [&str; 8] = [
    "mode",
    "vehicle",
    "partner",
    "mais",
    "expected_occupants",
    "share",
    "group_occupants",
    "expected_deaths",
];

/// The harm table of joined cases (case keys, `annual_occupants`, s0..s6, and optionally
/// d0..d6 = P(death | MAIS k) of each case), long format: one row per group and AIS level with
/// `expected_occupants`, `share` (of the group's occupants; null for a group with none),
/// `group_occupants` and `expected_deaths` (deaths among the occupants at that level; null
/// without d columns).
pub fn harm_table(cases: &DataFrame) -> Result<DataFrame, HarmError> {
    let has_death = cases.column("d0").is_ok();
    let mut per_case: Vec<Expr> = s_columns()
        .iter()
        .map(|c| (col("annual_occupants") * col(c.as_str())).alias(format!("c{}", &c[1..])))
        .collect();
    for k in AIS_LEVELS {
        per_case.push(if has_death {
            (col("annual_occupants")
                * col(format!("s{k}").as_str())
                * col(format!("d{k}").as_str()))
            .alias(format!("e{k}"))
        } else {
            lit(NULL).cast(DataType::Float64).alias(format!("e{k}"))
        });
    }
    let base = cases.clone().lazy().with_columns(per_case);
    let mut wide = Vec::new();
    for (gi, g) in GROUPINGS.iter().enumerate() {
        let mut lf = base.clone();
        if g.headon_only {
            lf = lf.filter(col("mode").eq(lit(crate::domain::Mode::HeadOn.to_string())));
        }
        let mut aggs: Vec<Expr> = AIS_LEVELS
            .map(|k| col(format!("c{k}").as_str()).sum())
            .collect();
        aggs.extend(AIS_LEVELS.map(|k| {
            let e = col(format!("e{k}").as_str());
            if has_death {
                e.sum()
            } else {
                e.first()
            }
        }));
        aggs.push(col("annual_occupants").sum().alias("group_occupants"));
        let lf = if g.keys.is_empty() {
            lf.select(aggs)
        } else {
            lf.group_by(g.keys.iter().map(|k| col(*k)).collect::<Vec<_>>())
                .agg(aggs)
        };
        let mut fill: Vec<Expr> = GROUP_COLUMNS
            .iter()
            .filter(|c| !g.keys.contains(c))
            .map(|c| lit(ALL).alias(*c))
            .collect();
        fill.push(lit(gi as u32).alias("grouping"));
        let mut order: Vec<Expr> = ["grouping", "mode", "vehicle", "partner"]
            .iter()
            .map(|c| col(*c))
            .collect();
        order.extend(AIS_LEVELS.map(|k| col(format!("c{k}").as_str())));
        order.extend(AIS_LEVELS.map(|k| col(format!("e{k}").as_str())));
        order.push(col("group_occupants"));
        wide.push(lf.with_columns(fill).select(order));
    }
    let wide = concat(wide, UnionArgs::default())?;
    let mut long = Vec::new();
    for k in AIS_LEVELS {
        let c = format!("c{k}");
        long.push(
            wide.clone().select([
                col("grouping"),
                col("mode"),
                col("vehicle"),
                col("partner"),
                lit(k).alias("mais"),
                col(c.as_str()).alias("expected_occupants"),
                when(col("group_occupants").gt(lit(0.0)))
                    .then(col(c.as_str()) / col("group_occupants"))
                    .otherwise(lit(NULL).cast(DataType::Float64))
                    .alias("share"),
                col("group_occupants"),
                col(format!("e{k}").as_str()).alias("expected_deaths"),
            ]),
        );
    }
    // Stable order: groupings as listed above, groups by their labels, then AIS level.
    let out = concat(long, UnionArgs::default())?
        .sort(
            ["grouping", "mode", "vehicle", "partner", "mais"],
            Default::default(),
        )
        .select(HARM_COLUMNS.iter().map(|c| col(*c)).collect::<Vec<_>>())
        .collect()?;
    Ok(out)
}
