//! Scenario against reference, the way the paper's Table 2 reads: the change in expected annual
//! occupants at each AIS level for the total environment, single-vehicle car and LTV crashes, and
//! the head-on pairs by subject vehicle (car–car, LTV–LTV, car–LTV with the car as subject,
//! LTV–car with the LTV as subject).

use polars::prelude::*;

use super::{HarmError, ALL};

/// Table 2's columns: (label, mode, vehicle, partner) of the harm-table group.
pub const TABLE2_COLUMNS: [(&str, &str, &str, &str); 7] = [
    ("total", ALL, ALL, ALL),
    ("single_car", "single", "car", ALL),
    ("single_ltv", "single", "ltv", ALL),
    ("car_car", "headon", "car", "car"),
    ("ltv_ltv", "headon", "ltv", "ltv"),
    ("car_ltv", "headon", "car", "ltv"),
    ("ltv_car", "headon", "ltv", "car"),
];

/// Reference of a change table: the baseline as it is, or the baseline's vehicles under the
/// scenario's own case weights (isolates a design change from its weight changes).
pub(crate) const REF_BASELINE: &str = "baseline";
pub(crate) const REF_UNMODIFIED: &str = "unmodified_vehicles";

/// Columns of a change table, in order.
pub(crate) const CHANGE_COLUMNS: [&str; 10] = [
    "column",
    "mode",
    "vehicle",
    "partner",
    "mais",
    "scenario_occupants",
    "reference_occupants",
    "change",
    "scenario_group_occupants",
    "reference_group_occupants",
];

/// Change (scenario − reference) per Table 2 column and AIS level, from two harm tables.
pub fn change_table(scenario: &DataFrame, reference: &DataFrame) -> Result<DataFrame, HarmError> {
    let labels = df!(
        "column" => TABLE2_COLUMNS.iter().map(|c| c.0).collect::<Vec<_>>(),
        "mode" => TABLE2_COLUMNS.iter().map(|c| c.1).collect::<Vec<_>>(),
        "vehicle" => TABLE2_COLUMNS.iter().map(|c| c.2).collect::<Vec<_>>(),
        "partner" => TABLE2_COLUMNS.iter().map(|c| c.3).collect::<Vec<_>>(),
        "order" => (0..TABLE2_COLUMNS.len() as u32).collect::<Vec<_>>(),
    )?;
    let side = |df: &DataFrame, occ: &str, grp: &str| {
        df.clone().lazy().select([
            col("mode"),
            col("vehicle"),
            col("partner"),
            col("mais").cast(DataType::Int32),
            col("expected_occupants").alias(occ),
            col("group_occupants").alias(grp),
        ])
    };
    let keys3 = || [col("mode"), col("vehicle"), col("partner")];
    let keys4 = || [col("mode"), col("vehicle"), col("partner"), col("mais")];
    let out = labels
        .lazy()
        .join(
            side(scenario, "scenario_occupants", "scenario_group_occupants"),
            keys3(),
            keys3(),
            JoinArgs::new(JoinType::Inner),
        )
        .join(
            side(
                reference,
                "reference_occupants",
                "reference_group_occupants",
            ),
            keys4(),
            keys4(),
            JoinArgs::new(JoinType::Inner),
        )
        .with_columns([(col("scenario_occupants") - col("reference_occupants")).alias("change")])
        .sort(["order", "mais"], Default::default())
        .select(CHANGE_COLUMNS.iter().map(|c| col(*c)).collect::<Vec<_>>())
        .collect()?;
    Ok(out)
}

/// Where a weights-only scenario moves occupants: of the annual occupants whose case weight it
/// moves (N Σ max(Δp, 0), equal to N Σ max(−Δp, 0) since Σ Δp = 0), the share at each MAIS level
/// in the cases that lose weight (`share_before`) and in those that gain it (`share_after`), from
/// the same harm vectors. A level rises exactly where `share_after` > `share_before`: e.g. belts
/// that turn MAIS 3+ injuries into MAIS 1–2 raise the MAIS 1–2 counts. `change` = moved ×
/// (after − before) is the scenario's change at that level.
pub fn shift_table(
    reference: &DataFrame,
    scenario: &DataFrame,
    hv: &DataFrame,
) -> Result<DataFrame, HarmError> {
    let side = |df: &DataFrame, p: &str, n: &str| {
        df.clone().lazy().select([
            col("case_id"),
            col("p").alias(p),
            col("annual_occupants").alias(n),
        ])
    };
    let joined = side(reference, "p0", "n0")
        .join(
            side(scenario, "p1", "n1"),
            [col("case_id")],
            [col("case_id")],
            JoinArgs::new(JoinType::Inner),
        )
        .join(
            hv.clone().lazy(),
            [col("case_id")],
            [col("case_id")],
            JoinArgs::new(JoinType::Inner),
        )
        .sort(["case_id"], Default::default())
        .collect()?;
    if joined.height() != reference.height() || joined.height() != scenario.height() {
        return Err(HarmError::input(
            "harm_case_weights.parquet",
            "scenario and reference case weights do not cover the same cases".to_string(),
        ));
    }
    let c = |n: &str| -> Result<Vec<f64>, HarmError> {
        Ok(joined
            .column(n)?
            .f64()?
            .iter()
            .map(|v| v.unwrap_or(0.0))
            .collect())
    };
    let (n0, n1) = (c("n0")?, c("n1")?);
    let s: Vec<Vec<f64>> = super::AIS_LEVELS
        .map(|k| c(&format!("s{k}")))
        .collect::<Result<_, _>>()?;
    let mut moved = 0.0;
    let (mut before, mut after) = (vec![0.0; s.len()], vec![0.0; s.len()]);
    for i in 0..joined.height() {
        let d = n1[i] - n0[i];
        if d > 0.0 {
            moved += d;
        }
        for (k, sk) in s.iter().enumerate() {
            if d > 0.0 {
                after[k] += d * sk[i];
            } else {
                before[k] -= d * sk[i];
            }
        }
    }
    let share = |v: &[f64]| -> Vec<Option<f64>> {
        v.iter().map(|x| (moved > 0.0).then(|| x / moved)).collect()
    };
    let (b, a) = (share(&before), share(&after));
    let change: Vec<f64> = after.iter().zip(&before).map(|(a, b)| a - b).collect();
    Ok(df!(
        "mais" => super::AIS_LEVELS.collect::<Vec<i32>>(),
        "moved_occupants" => vec![moved; s.len()],
        "share_before" => b,
        "share_after" => a,
        "change" => change,
    )?)
}
