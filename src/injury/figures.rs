//! Figures of the injury stage: the selected risk curves, P(AIS ≥ n) against HIC and against
//! CTI (clamped as the harm vectors use them).

use super::risk::CurveSet;
use super::{HarmModel, InjuryError};
use crate::chart::{LineChart, Series, SeriesKind};

/// File name of the HIC risk-curve figure.
pub(crate) const HIC_FIGURE: &str = "risk_curves_hic.svg";
/// File name of the CTI risk-curve figure.
pub(crate) const CTI_FIGURE: &str = "risk_curves_cti.svg";

fn curve_chart(set: &CurveSet, metric: &str, x_max: f64) -> Result<LineChart, InjuryError> {
    const N: usize = 200;
    let xs: Vec<f64> = (0..=N).map(|k| x_max * k as f64 / N as f64).collect();
    let mut p = Vec::with_capacity(xs.len());
    for &x in &xs {
        p.push(set.exceedance(x)?);
    }
    let series = (1..=6usize)
        .map(|n| {
            Series::new(
                format!("AIS {n}+"),
                SeriesKind::Line,
                xs.iter().zip(&p).map(|(x, e)| (*x, e[n])).collect(),
                n - 1,
            )
        })
        .collect();
    Ok(LineChart {
        title: format!("Risk curves {}: P(AIS ≥ n) vs {metric}", set.name),
        x_label: metric.to_string(),
        y_label: "probability".into(),
        series,
        markers: vec![],
        x_range: Some((0.0, x_max)),
        y_range: Some((0.0, 1.0)),
    })
}

/// The two risk-curve figures as (file name, SVG).
pub(crate) fn risk_figures(model: &HarmModel) -> Result<Vec<(String, String)>, InjuryError> {
    let hic_label = match model.hic_metric {
        super::HicMetric::Hic15 => "HIC15",
        super::HicMetric::Hic36 => "HIC36",
    };
    let svg = |c: LineChart| c.to_svg(900, 560).map_err(InjuryError::from);
    Ok(vec![
        (
            HIC_FIGURE.into(),
            svg(curve_chart(&model.hic_curves, hic_label, 3000.0)?)?,
        ),
        (
            CTI_FIGURE.into(),
            svg(match model.cti_curves.metric {
                super::risk::Metric::ChestDeflection => curve_chart(
                    &model.cti_curves,
                    "sternal deflection, 50th male, mm (at the set's reference age)",
                    100.0,
                )?,
                _ => curve_chart(&model.cti_curves, "CTI", 2.5)?,
            })?,
        ),
    ])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::chart::svg_has_text;

    #[test]
    fn figures_name_every_level_and_the_curve_set() {
        let m = HarmModel::load(&crate::injury::InjurySettings::default()).unwrap();
        let figs = risk_figures(&m).unwrap();
        assert_eq!(figs.len(), 2);
        for (_, svg) in &figs {
            assert!(svg_has_text(svg, "AIS 3+") && svg_has_text(svg, "AIS 6+"));
        }
        assert!(figs[0].1.contains("prasad_mertz") && figs[0].1.contains("HIC36"));
        assert!(svg_has_text(&figs[1].1, "CTI"));
    }
}
