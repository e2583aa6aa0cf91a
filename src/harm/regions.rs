//! How much of the field's injury the simulated body regions account for:
//! `region_coverage.parquet`. For each region r the harm vectors carry (head, chest) and for
//! their combination into MAIS, the model's share of all occupants with AIS_r ≥ k (k = 1..6),
//! N Σ_i p_i P_i(AIS_r ≥ k) / N, beside the field's share of MAIS ≥ k (sample `all`, all
//! occupants): `coverage` = model / field says how much of the field's MAIS k+ the region alone,
//! or the simulated regions together, can explain.

use polars::prelude::*;
use std::collections::HashMap;
use std::path::Path;

use super::{HarmError, ALL};
use crate::layout;
use crate::table::Columns;

/// The regions of `harm_vectors` (every `<region>_p0..6` column family) and their combination
/// `s0..6`, named `mais`.
fn regions(harm_vectors: &DataFrame) -> Vec<(String, String)> {
    let mut out: Vec<(String, String)> = harm_vectors
        .get_column_names()
        .iter()
        .filter_map(|c| c.as_str().strip_suffix("_p0"))
        .map(|r| (r.to_string(), format!("{r}_p")))
        .collect();
    out.push(("mais".into(), "s".into()));
    out
}

/// The coverage table from the run's (adjusted) case weights, its raw harm vectors and the
/// field's all-occupant MAIS shares.
pub(crate) fn region_coverage(
    cw: &DataFrame,
    harm_vectors: &DataFrame,
    field_mais: &DataFrame,
) -> Result<DataFrame, HarmError> {
    let cols = Columns::new(cw, Path::new(layout::CASE_WEIGHTS));
    let ids = cols.i64("case_id")?;
    let n = cols.f64_required("annual_occupants")?;
    let weight: HashMap<i64, f64> = ids
        .iter()
        .zip(&n)
        .filter_map(|(i, n)| i.map(|i| (i, *n)))
        .collect();
    let total: f64 = n.iter().sum();
    let hv = Columns::new(harm_vectors, Path::new(layout::HARM_VECTORS));
    let hv_ids = hv.i64("case_id")?;
    let fm = Columns::new(field_mais, Path::new(layout::FIELD_MAIS));
    let (sample, mode, veh, partner) = (
        fm.str("sample")?,
        fm.str("mode")?,
        fm.str("vehicle")?,
        fm.str("partner")?,
    );
    let (level, at_least) = (fm.i64("mais")?, fm.f64("at_least_share")?);
    let field = |k: i64| -> Option<f64> {
        (0..field_mais.height())
            .find(|&r| {
                sample[r].as_deref() == Some("all")
                    && mode[r].as_deref() == Some(ALL)
                    && veh[r].as_deref() == Some(ALL)
                    && partner[r].as_deref() == Some(ALL)
                    && level[r] == Some(k)
            })
            .and_then(|r| at_least[r])
    };
    let (mut region, mut mais, mut model, mut occ, mut fshare, mut cov) =
        (vec![], vec![], vec![], vec![], vec![], vec![]);
    for (name, prefix) in regions(harm_vectors) {
        let p: Vec<Vec<f64>> = (0..=6)
            .map(|k| hv.f64_required(&format!("{prefix}{k}")))
            .collect::<Result<_, _>>()?;
        for k in 1..=6usize {
            let mut sum = 0.0;
            for (r, id) in hv_ids.iter().enumerate() {
                let w = id.and_then(|i| weight.get(&i)).copied().ok_or_else(|| {
                    HarmError::input(
                        layout::HARM_VECTORS,
                        format!("row {}: case {id:?} has no case weight", r + 1),
                    )
                })?;
                let ge: f64 = p[k..].iter().map(|col| col[r]).sum();
                sum += w * ge;
            }
            let share = if total > 0.0 { sum / total } else { f64::NAN };
            let f = field(k as i64);
            region.push(name.clone());
            mais.push(k as i32);
            model.push(share);
            occ.push(sum);
            fshare.push(f);
            cov.push(f.filter(|f| *f > 0.0).map(|f| share / f));
        }
    }
    Ok(df!(
        "region" => region,
        "mais" => mais,
        "model_share" => model,
        "model_occupants" => occ,
        "field_share" => fshare,
        "coverage" => cov,
    )?)
}
