//! Figures of the occupant stage: the approximating functions' predictions against the
//! training responses (surrogate runs or test results), one chart per fitted response, points
//! coloured by restraint, with the line of equality.

use super::approx::{ApproxFunctions, Observation};
use super::OccupantError;
use crate::chart::{LineChart, Series, SeriesKind};
use crate::domain::{Airbag, Belt};

/// File names of the regression-quality figures.
pub(crate) const FIGURES: [&str; 3] = [
    "approx_quality_ln_hic36.svg",
    "approx_quality_chest_g.svg",
    "approx_quality_chest_d_mm.svg",
];

/// The three predicted-vs-training figures as (file name, SVG).
pub(crate) fn quality_figures(
    fns: &ApproxFunctions,
    obs: &[Observation],
) -> Result<Vec<(String, String)>, OccupantError> {
    let mut pairs: [Vec<(usize, f64, f64)>; 3] = Default::default();
    for o in obs {
        let p = fns.predict(&o.cfg, &o.x)?;
        let group = match (o.cfg.belt, o.cfg.airbag) {
            (Belt::Belted, Airbag::Available) => 0,
            (Belt::Belted, Airbag::Unavailable) => 1,
            (Belt::Unbelted, Airbag::Available) => 2,
            (Belt::Unbelted, Airbag::Unavailable) => 3,
        };
        pairs[0].push((group, o.hic36.max(1.0).ln(), p.hic36.ln()));
        pairs[1].push((group, o.chest_g, p.chest_g));
        pairs[2].push((group, o.chest_d_mm, p.chest_d_mm));
    }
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
                "Approximating functions: predicted vs training {} ({} runs)",
                axes[k].1,
                pts.len()
            ),
            x_label: format!("training {}", axes[k].0),
            y_label: format!("predicted {}", axes[k].0),
            series,
            markers: vec![],
            x_range: Some((lo, hi)),
            y_range: Some((lo, hi)),
        };
        let svg = chart.to_svg(800, 700).map_err(|e| OccupantError::Table {
            path: FIGURES[k].into(),
            message: e.to_string(),
        })?;
        out.push((FIGURES[k].to_string(), svg));
    }
    Ok(out)
}
