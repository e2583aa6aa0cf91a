//! Fleet mix: the case weights for an LTV fleet share s, by the odds rule. Each vehicle class's
//! involvement in a mode keeps its baseline rate relative to its fleet share: with f(ltv) = s and
//! f(car) = 1 − s, p'(v | single) ∝ p(v | single) · f(v)/f₀(v) and, for head-on pairs,
//! p'(v, w | headon) ∝ p(v, w | headon) · f(v) f(w) / (f₀(v) f₀(w)), normalised within the mode —
//! so the odds p(LTV | mode)/p(car | mode) scale with [s/(1−s)] / [s₀/(1−s₀)]. p(mode), the
//! total N and every other factor stay as in the baseline; at s = s₀ the weights are unchanged.

use polars::prelude::*;

use super::aggregate::harm_table;
use super::inputs::join_cases;
use super::{FleetMixSettings, HarmError};
use crate::domain::{Label, Mode, VehicleClass};
use crate::layout;

/// The baseline LTV fleet share when none is set: the case-weighted share of LTV subject
/// vehicles (Σ p over vehicle = ltv), i.e. the LTV share of involved vehicles by occupants.
pub fn baseline_ltv_share(cw: &DataFrame) -> Result<f64, HarmError> {
    let v = cw.column("vehicle")?.str()?;
    let p = cw.column("p")?.f64()?;
    let s = v
        .iter()
        .zip(p.iter())
        .filter(|(v, _)| *v == Some(VehicleClass::Ltv.as_str()))
        .map(|(_, p)| p.unwrap_or(0.0));
    Ok(crate::table::stable_sum(s))
}

fn class_share(class: Expr, s: f64) -> Expr {
    when(class.eq(lit(VehicleClass::Ltv.as_str())))
        .then(lit(s))
        .otherwise(lit(1.0 - s))
}

/// Reweight checked case weights to LTV fleet share `s` from baseline share `s0` ∈ (0, 1).
pub fn reweight_fleet_mix(cw: &DataFrame, s: f64, s0: f64) -> Result<DataFrame, HarmError> {
    if !(s0 > 0.0 && s0 < 1.0) {
        return Err(HarmError::Settings(format!(
            "the baseline LTV share is {s0}; the fleet-mix rule needs it strictly between 0 and 1 \
             (set `harm.fleet_mix.baseline_ltv_share`, or use case weights with both classes)"
        )));
    }
    if !(0.0..=1.0).contains(&s) {
        return Err(HarmError::Settings(format!(
            "LTV share {s} is not in [0, 1]"
        )));
    }
    let total = crate::table::stable_sum(cw.column("annual_occupants")?.f64()?.iter().flatten());
    let subject = class_share(col("vehicle"), s) / class_share(col("vehicle"), s0);
    let partner = class_share(col("partner"), s) / class_share(col("partner"), s0);
    let factor = when(col("mode").eq(lit(Mode::HeadOn.to_string())))
        .then(subject.clone() * partner)
        .otherwise(subject);
    let mut df = cw
        .clone()
        .lazy()
        .with_columns([factor.alias("__f")])
        .with_columns([(col("p") * col("__f")).alias("__pf")])
        .collect()?;
    // Mode sums in row order (deterministic; see GroupSums).
    let sums = crate::table::GroupSums::new(&df, &["mode"], &["p", "__pf"])?;
    df.with_column(Column::new("__mode_mass".into(), sums.per_row(0)))?;
    df.with_column(Column::new("__mode_weighted".into(), sums.per_row(1)))?;
    let modes = df.column("mode")?.str()?;
    let mass = df.column("__mode_mass")?.f64()?;
    let weighted = df.column("__mode_weighted")?.f64()?;
    for ((m, a), b) in modes.iter().zip(mass.iter()).zip(weighted.iter()) {
        if a.unwrap_or(0.0) > 0.0 && b.unwrap_or(0.0) <= 0.0 {
            return Err(HarmError::input(
                layout::CASE_WEIGHTS,
                format!(
                    "mode {}: at an LTV share of {s} no vehicle pairing of the baseline keeps any weight",
                    m.unwrap_or_default()
                ),
            ));
        }
    }
    let new_p = when(col("__mode_weighted").gt(lit(0.0)))
        .then(col("p") * col("__f") * col("__mode_mass") / col("__mode_weighted"))
        .otherwise(lit(0.0));
    super::weights::replace_p(df, new_p, total, cw)
}

/// Columns of `fleet_mix.parquet`, in order.
pub(crate) const FLEET_MIX_COLUMNS: [&str; 10] = [
    "ltv_share",
    "is_baseline",
    "mode",
    "vehicle",
    "partner",
    "mais",
    "expected_occupants",
    "share",
    "group_occupants",
    "expected_deaths",
];

/// The sweep's LTV shares in order, each with whether it is the baseline share `s0` (added
/// when the sweep does not hold it).
pub(crate) fn sweep_steps(ltv_shares: &[f64], s0: f64) -> Vec<(f64, bool)> {
    let mut steps: Vec<(f64, bool)> = ltv_shares
        .iter()
        .map(|&s| (s, (s - s0).abs() < 1e-12))
        .collect();
    if !steps.iter().any(|s| s.1) {
        steps.push((s0, true));
    }
    steps.sort_by(|a, b| a.0.total_cmp(&b.0));
    steps
}

/// The harm table at every LTV share of the sweep, plus the baseline share itself (flagged
/// `is_baseline`; if the sweep already holds it, that step is flagged instead of added).
pub fn fleet_mix_sweep(
    cw: &DataFrame,
    hv: &DataFrame,
    settings: &FleetMixSettings,
) -> Result<DataFrame, HarmError> {
    let s0 = match settings.baseline_ltv_share {
        Some(s) => s,
        None => baseline_ltv_share(cw)?,
    };
    let steps = sweep_steps(&settings.ltv_shares, s0);
    let mut frames = Vec::with_capacity(steps.len());
    for (s, is_baseline) in steps {
        let w = reweight_fleet_mix(cw, s, s0)?;
        let h = harm_table(&join_cases(&w, hv)?)?;
        frames.push(
            h.lazy()
                .with_columns([
                    lit(s).alias("ltv_share"),
                    lit(is_baseline).alias("is_baseline"),
                ])
                .select(
                    FLEET_MIX_COLUMNS
                        .iter()
                        .map(|c| col(*c))
                        .collect::<Vec<_>>(),
                ),
        );
    }
    Ok(concat(frames, UnionArgs::default())?.collect()?)
}
