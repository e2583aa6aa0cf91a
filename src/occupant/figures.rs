//! Figures of the approximating functions' predictions against a reference — the training
//! responses (surrogate runs or test results; the occupant stage) or the surrogate on the
//! grid's own pulses (`fsm approx-check`) — one chart per response, points coloured by
//! restraint, with the line of equality.

use super::approx::{ApproxFunctions, Observation, Target};
use super::OccupantError;
use crate::chart::{LineChart, Series, SeriesKind};
use crate::domain::{Airbag, Belt};

/// File names of the regression-quality figures.
pub(crate) const FIGURES: [&str; 3] = [
    "approx_quality_ln_hic36.svg",
    "approx_quality_chest_g.svg",
    "approx_quality_chest_d_mm.svg",
];

/// The responses charted, in the order of [`FIGURES`] and [`CHECK_FIGURES`].
const CHARTED: [Target; 3] = [Target::LnHic36, Target::ChestG, Target::ChestDmm];

/// File names of the figures of `fsm approx-check`.
pub(crate) const CHECK_FIGURES: [&str; 3] = [
    "approx_check_ln_hic36.svg",
    "approx_check_chest_g.svg",
    "approx_check_chest_d_mm.svg",
];

/// The restraint group of a configuration, the colour of its points.
fn restraint_group(belt: Belt, airbag: Airbag) -> usize {
    match (belt, airbag) {
        (Belt::Belted, Airbag::Available) => 0,
        (Belt::Belted, Airbag::Unavailable) => 1,
        (Belt::Unbelted, Airbag::Available) => 2,
        (Belt::Unbelted, Airbag::Unavailable) => 3,
    }
}

/// The three predicted-vs-training figures as (file name, SVG).
pub(crate) fn quality_figures(
    fns: &ApproxFunctions,
    obs: &[Observation],
) -> Result<Vec<(String, String)>, OccupantError> {
    let mut pairs: [Vec<(usize, f64, f64)>; 3] = Default::default();
    for o in obs {
        let p = fns.predict(&o.cfg, &o.x)?;
        let group = restraint_group(o.cfg.belt, o.cfg.airbag);
        pairs[0].push((group, o.hic36.max(1.0).ln(), p.hic36.ln()));
        pairs[1].push((group, o.chest_g, p.chest_g));
        pairs[2].push((group, o.chest_d_mm, p.chest_d_mm));
    }
    scatter_figures(&pairs, &FIGURES, ("training", "training"), "runs")
}

/// The three predicted-vs-surrogate figures of an `approx_check` table (its rows of ln HIC36,
/// chest g and chest deflection), as (file name, SVG). `path` labels errors.
pub(crate) fn check_figures(
    check: &polars::prelude::DataFrame,
    path: &std::path::Path,
) -> Result<Vec<(String, String)>, OccupantError> {
    let c = crate::table::Columns::new(check, path);
    let belt: Vec<Belt> = c.label("belt")?;
    let airbag: Vec<Airbag> = c.label("airbag")?;
    let target = c.str("target")?;
    let surrogate = c.f64_required("surrogate")?;
    let predicted = c.f64_required("predicted")?;
    let mut pairs: [Vec<(usize, f64, f64)>; 3] = Default::default();
    for r in 0..check.height() {
        let Some(k) = CHARTED
            .iter()
            .position(|t| target[r].as_deref() == Some(t.as_str()))
        else {
            continue;
        };
        pairs[k].push((
            restraint_group(belt[r], airbag[r]),
            surrogate[r],
            predicted[r],
        ));
    }
    scatter_figures(
        &pairs,
        &CHECK_FIGURES,
        ("the surrogate on the grid's pulses:", "surrogate"),
        "comparisons",
    )
}

/// One predicted-against-reference chart per response (ln HIC36, chest g, chest deflection),
/// points (group, reference, predicted) coloured by restraint, with the line of equality;
/// `reference` names it in the title and on the axis.
fn scatter_figures(
    pairs: &[Vec<(usize, f64, f64)>; 3],
    files: &[&str; 3],
    (in_title, on_axis): (&str, &str),
    counted: &str,
) -> Result<Vec<(String, String)>, OccupantError> {
    let labels = [
        "belted, air bag",
        "belted, no air bag",
        "unbelted, air bag",
        "unbelted, no air bag",
    ];
    let axes = [
        ("ln HIC36", "ln HIC36"),
        ("chest g (3 ms clip)", "chest g"),
        ("chest deflection (mm)", "chest deflection"),
    ];
    let mut out = Vec::new();
    for (k, pts) in pairs.iter().enumerate() {
        let (lo, hi) = pts
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), p| {
                (l.min(p.1).min(p.2), h.max(p.1).max(p.2))
            });
        let (lo, hi) = if lo.is_finite() { (lo, hi) } else { (0.0, 1.0) };
        let mut series: Vec<Series> = labels
            .iter()
            .enumerate()
            .map(|(g, label)| {
                Series::new(
                    *label,
                    SeriesKind::Points,
                    pts.iter()
                        .filter(|p| p.0 == g)
                        .map(|p| (p.1, p.2))
                        .collect(),
                    g,
                )
            })
            .filter(|s| !s.points.is_empty())
            .collect();
        series.push(Series::new(
            "equality",
            SeriesKind::Dashed,
            vec![(lo, lo), (hi, hi)],
            5,
        ));
        let chart = LineChart {
            title: format!(
                "Approximating functions: predicted vs {in_title} {} ({} {counted})",
                axes[k].1,
                pts.len()
            ),
            x_label: format!("{on_axis} {}", axes[k].0),
            y_label: format!("predicted {}", axes[k].0),
            series,
            markers: vec![],
            x_range: Some((lo, hi)),
            y_range: Some((lo, hi)),
        };
        let svg = chart.to_svg(800, 700).map_err(|e| OccupantError::Table {
            path: files[k].into(),
            message: e.to_string(),
        })?;
        out.push((files[k].to_string(), svg));
    }
    Ok(out)
}
