//! Rows that cannot be used and values that cannot be: the reasons, the checks that find them,
//! and the `quarantine.parquet` table. Nothing is dropped silently: the ledger counts every
//! quarantined row and every value set unknown, and the quarantine names each one's file, line,
//! column and reason.
//!
//! Only a fault of a row's key, weight or link to its vehicle quarantines the row ([`REASONS`]).
//! A bad value of any other field — one that does not convert, a code the codebook does not
//! define, a number outside the variable's range ([`VALUE_REASONS`]) — makes that field unknown
//! and keeps the row: one implausible delta-V must not remove a vehicle and its occupants.
//!
//! Each row is quarantined once, for the first reason that applies in the order of [`REASONS`]
//! (a key that does not parse hides the checks that would need it).

use polars::prelude::*;

use super::codebook as cb;
use super::read::{TableKind, LINE};
use super::typing::{
    fault_column, fault_value_column, keys, value_columns, Kind, Q_COLUMN, Q_REASON, Q_VALUE,
    UNPARSEABLE,
};
use super::CdsError;

/// Quarantine reasons (the row is out), in precedence order, with their meaning
/// (docs/data-dictionary.md, `quarantine.parquet`).
pub(crate) const REASONS: &[(&str, &str)] = &[
    (
        "unparseable",
        "a key (PSU, CASENO, VEHNO, OCCNO) or RATWGT value does not convert to a number",
    ),
    ("missing_key", "PSU, CASENO, VEHNO or OCCNO is missing"),
    (
        "duplicate_key",
        "another row of the table and year has the same key (all copies are quarantined)",
    ),
    ("missing_weight", "RATWGT is missing (GV, OA)"),
    ("negative_weight", "RATWGT is negative (GV, OA)"),
    (
        "vehicle_missing_from_gv",
        "VE/OA row whose vehicle has no GV row",
    ),
    (
        "vehicle_quarantined_in_gv",
        "VE/OA row whose GV vehicle row is quarantined",
    ),
];

/// Reasons a value is set unknown (the row stays), in precedence order.
pub(crate) const VALUE_REASONS: &[(&str, &str)] = &[
    (
        UNPARSEABLE,
        "the value does not convert to the column's type (text in a number column, a fraction in a code column)",
    ),
    (
        "undefined_code",
        "a code the NASS codebook does not define (GV.DVEST; OA.MANUSE, BAGAVAIL, MAIS, SEX)",
    ),
    (
        "out_of_range",
        "outside the variable's range (GV.DVTOTAL 0-160 km/h; OA.AGE 0-97; OA.HEIGHT 30-220 cm)",
    ),
];

/// Action of a `quarantine.parquet` row: the row is out.
pub(crate) const QUARANTINED: &str = "quarantined";
/// Action of a `quarantine.parquet` row: only this value is unknown; the row is kept.
pub(crate) const SET_UNKNOWN: &str = "set_unknown";

/// One row check: rows where `when` holds are quarantined for `reason`.
pub(crate) struct Check {
    pub(crate) when: Expr,
    pub(crate) reason: &'static str,
    pub(crate) column: &'static str,
    pub(crate) value: Expr,
}

fn text(e: Expr) -> Expr {
    e.cast(DataType::String)
}

/// The checks of a table's own rows (before linking to GV).
pub(crate) fn row_checks(table: TableKind) -> Result<Vec<Check>, CdsError> {
    let mut out = Vec::new();
    let k = keys(table);
    for &key in k {
        out.push(Check {
            when: col(key).is_null(),
            reason: "missing_key",
            column: key,
            value: lit(NULL).cast(DataType::String),
        });
    }
    let mut over: Vec<Expr> = vec![col("year")];
    over.extend(k.iter().map(|c| col(*c)));
    let last = k[k.len() - 1];
    out.push(Check {
        when: len().over(over)?.gt(lit(1)),
        reason: "duplicate_key",
        column: last,
        value: text(col(last)),
    });
    if table != TableKind::Ve {
        out.push(Check {
            when: col("RATWGT").is_null(),
            reason: "missing_weight",
            column: "RATWGT",
            value: lit(NULL).cast(DataType::String),
        });
        out.push(Check {
            when: col("RATWGT").lt(lit(0.0)),
            reason: "negative_weight",
            column: "RATWGT",
            value: text(col("RATWGT")),
        });
    }
    Ok(out)
}

/// A value check: values of `column` where `when` holds are set unknown for `reason`.
pub(crate) struct ValueCheck {
    pub(crate) column: &'static str,
    pub(crate) reason: &'static str,
    pub(crate) when: Expr,
}

/// The code and range checks of a table's value columns (conversion is checked in typing).
pub(crate) fn value_checks(table: TableKind) -> Vec<ValueCheck> {
    let undefined = |name: &'static str, codes: &[i32]| ValueCheck {
        column: name,
        reason: "undefined_code",
        when: col(name)
            .is_not_null()
            .and(super::subset::in_codes(col(name), codes).not()),
    };
    let range = |name: &'static str, lo: f64, hi: f64| ValueCheck {
        column: name,
        reason: "out_of_range",
        when: col(name)
            .cast(DataType::Float64)
            .lt(lit(lo))
            .or(col(name).cast(DataType::Float64).gt(lit(hi))),
    };
    match table {
        TableKind::Gv => vec![
            undefined("DVEST", cb::DVEST_CODES),
            range(
                "DVTOTAL",
                *cb::DVTOTAL_RANGE_KPH.start(),
                *cb::DVTOTAL_RANGE_KPH.end(),
            ),
        ],
        TableKind::Ve => vec![],
        TableKind::Oa => vec![
            undefined("MANUSE", cb::MANUSE_CODES),
            undefined("BAGAVAIL", cb::BAGAVAIL_CODES),
            undefined("MAIS", cb::MAIS_CODES),
            undefined("SEX", cb::SEX_CODES),
            range(
                "AGE",
                f64::from(*cb::AGE_RANGE.start()),
                f64::from(*cb::AGE_RANGE.end()),
            ),
            range(
                "HEIGHT",
                f64::from(*cb::HEIGHT_RANGE_CM.start()),
                f64::from(*cb::HEIGHT_RANGE_CM.end()),
            ),
        ],
    }
}

/// The (reason, column) pairs of value faults a table can have, in ledger order.
pub(crate) fn value_fault_kinds(table: TableKind) -> Vec<(&'static str, &'static str)> {
    let mut out: Vec<(&str, &str)> = value_columns(table)
        .into_iter()
        .filter(|(_, k)| *k != Kind::Text)
        .map(|(n, _)| (UNPARSEABLE, n))
        .collect();
    for (reason, _) in &VALUE_REASONS[1..] {
        out.extend(
            value_checks(table)
                .into_iter()
                .filter(|c| c.reason == *reason)
                .map(|c| (c.reason, c.column)),
        );
    }
    out
}

/// Set values failing [`value_checks`] unknown, recording the reason and the value as read in
/// the column's fault columns (a value already faulted, i.e. unparseable, keeps that reason).
pub(crate) fn mark_values(lf: LazyFrame, table: TableKind) -> LazyFrame {
    let checks = value_checks(table);
    let mut exprs = Vec::new();
    for (name, kind) in value_columns(table) {
        let (vf, vv) = (fault_column(name), fault_value_column(name));
        let mine: Vec<&ValueCheck> = checks.iter().filter(|c| c.column == name).collect();
        if mine.is_empty() {
            // The value as read only where it did not convert.
            exprs.push(
                when(col(vf.as_str()).is_not_null())
                    .then(col(vv.as_str()))
                    .otherwise(lit(NULL).cast(DataType::String))
                    .alias(vv.as_str()),
            );
            continue;
        }
        let already = col(vf.as_str()).is_not_null();
        let mut reason = col(vf.as_str());
        let mut any = lit(false);
        for c in mine.iter().rev() {
            let cond = c.when.clone().fill_null(lit(false));
            reason = when(already.clone().not().and(cond.clone()))
                .then(lit(c.reason))
                .otherwise(reason);
            any = any.or(cond);
        }
        let fresh = already.clone().not().and(any);
        exprs.push(reason.alias(vf.as_str()));
        exprs.push(
            when(already.clone().or(fresh.clone()))
                .then(col(vv.as_str()))
                .otherwise(lit(NULL).cast(DataType::String))
                .alias(vv.as_str()),
        );
        exprs.push(
            when(fresh)
                .then(lit(NULL))
                .otherwise(col(name))
                .cast(kind.dtype())
                .alias(name),
        );
    }
    lf.with_columns(exprs)
}

/// The fault columns of a table's value columns, for carrying them through the stage.
pub(crate) fn fault_columns(table: TableKind) -> Vec<String> {
    value_columns(table)
        .into_iter()
        .flat_map(|(n, _)| [fault_column(n), fault_value_column(n)])
        .collect()
}

/// Checks of a VE/OA row against the GV vehicle table, after a left join that added
/// `gv_usable` (null: no GV row; false: the GV row is quarantined).
pub(crate) fn link_checks() -> Vec<Check> {
    vec![
        Check {
            when: col("gv_usable").is_null(),
            reason: "vehicle_missing_from_gv",
            column: "VEHNO",
            value: text(col("VEHNO")),
        },
        Check {
            when: col("gv_usable").not(),
            reason: "vehicle_quarantined_in_gv",
            column: "VEHNO",
            value: text(col("VEHNO")),
        },
    ]
}

/// Mark rows failing `checks` (a row already marked keeps its earlier reason).
pub(crate) fn apply(lf: LazyFrame, checks: Vec<Check>) -> LazyFrame {
    let null_s = || lit(NULL).cast(DataType::String);
    let (mut reason, mut column, mut value) = (null_s(), null_s(), null_s());
    for c in checks.into_iter().rev() {
        let cond = c.when.fill_null(lit(false));
        reason = when(cond.clone()).then(lit(c.reason)).otherwise(reason);
        column = when(cond.clone()).then(lit(c.column)).otherwise(column);
        value = when(cond).then(text(c.value)).otherwise(value);
    }
    let marked = col(Q_REASON).is_not_null();
    lf.with_columns([
        when(marked.clone())
            .then(col(Q_REASON))
            .otherwise(reason)
            .alias(Q_REASON),
        when(marked.clone())
            .then(col(Q_COLUMN))
            .otherwise(column)
            .alias(Q_COLUMN),
        when(marked)
            .then(col(Q_VALUE))
            .otherwise(value)
            .alias(Q_VALUE),
    ])
}

/// `quarantine.parquet` from the row-status frames of the three tables: one row per quarantined
/// row (action `quarantined`) and one per value set unknown (action `set_unknown`), in file and
/// line order.
pub(crate) fn table(statuses: &[(TableKind, &DataFrame)]) -> Result<DataFrame, CdsError> {
    let mut parts = Vec::new();
    for (t, df) in statuses {
        let occno = || {
            if *t == TableKind::Oa {
                col("OCCNO")
            } else {
                lit(NULL).cast(DataType::Int32)
            }
        };
        let row = |action: &str, column: Expr, reason: Expr, value: Expr| {
            vec![
                lit(t.name()).alias("table"),
                col("year"),
                col("file"),
                col(LINE).alias("line"),
                lit(action.to_string()).alias("action"),
                column.cast(DataType::String).alias("column"),
                reason.cast(DataType::String).alias("reason"),
                value.cast(DataType::String).alias("value"),
                col("PSU").alias("psu"),
                col("CASENO").alias("caseno"),
                col("VEHNO").alias("vehno"),
                occno().alias("occno"),
                col("RATWGT").alias("ratwgt"),
            ]
        };
        let mut mine = vec![(*df)
            .clone()
            .lazy()
            .filter(col(Q_REASON).is_not_null())
            .select(row(QUARANTINED, col(Q_COLUMN), col(Q_REASON), col(Q_VALUE)))];
        for (name, _) in value_columns(*t) {
            let vf = fault_column(name);
            mine.push(
                (*df)
                    .clone()
                    .lazy()
                    .filter(col(vf.as_str()).is_not_null())
                    .select(row(
                        SET_UNKNOWN,
                        lit(name),
                        col(vf.as_str()),
                        col(fault_value_column(name).as_str()),
                    )),
            );
        }
        parts.push(concat(mine, UnionArgs::default())?.sort(
            ["year", "file", "line", "action", "column"],
            SortMultipleOptions::default().with_maintain_order(true),
        ));
    }
    Ok(concat(parts, UnionArgs::default())?.collect()?)
}
