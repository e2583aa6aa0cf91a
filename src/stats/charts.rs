//! One SVG per fit group: the weighted histogram of the exact rows (density), the DVEST band
//! densities of all rows for delta-V, and every candidate PDF (the chosen one solid).

use super::fit::{DvBands, GroupFit};
use super::mle::Value;
use crate::chart::{ChartError, LineChart, Series, SeriesKind};

/// File name of a group's chart, e.g. `stats_fit_delta_v_kph_mode-single_vehicle-car.svg`.
pub(crate) fn file_name(g: &GroupFit) -> String {
    let group = if g.group.is_empty() {
        "all".to_string()
    } else {
        g.group.replace('=', "-").replace(',', "_")
    };
    format!(
        "{}{}_{group}.svg",
        crate::layout::STATS_FIT_FIGURE_PREFIX,
        g.variable
    )
}

/// Weighted value below which `q` of the exact rows' weight lies.
fn quantile(points: &[(f64, f64)], q: f64) -> f64 {
    let total: f64 = points.iter().map(|p| p.1).sum();
    let mut cum = 0.0;
    for &(x, w) in points {
        cum += w;
        if cum >= q * total {
            return x;
        }
    }
    points.last().map(|p| p.0).unwrap_or(0.0)
}

pub(crate) fn fit_chart(
    g: &GroupFit,
    bin_width: f64,
    bands: Option<&DvBands>,
    markers: Vec<(f64, String)>,
) -> Result<String, ChartError> {
    let exact = g.sample.exact_sorted();
    let w_exact: f64 = exact.iter().map(|p| p.1).sum();
    let (x0, x1) = if g.variable == "delta_v_kph" {
        (0.0, (quantile(&exact, 0.995) * 1.1).max(60.0))
    } else {
        let lo = quantile(&exact, 0.002);
        let hi = quantile(&exact, 0.998);
        (
            (lo / bin_width).floor() * bin_width - bin_width,
            (hi / bin_width).ceil() * bin_width + bin_width,
        )
    };
    let n_bins = ((x1 - x0) / bin_width).ceil().max(1.0) as usize;
    let mut hist = vec![0.0; n_bins];
    for &(x, w) in &exact {
        let i = ((x - x0) / bin_width).floor();
        if i >= 0.0 && (i as usize) < n_bins {
            hist[i as usize] += w;
        }
    }
    let mut steps: Vec<(f64, f64)> = hist
        .iter()
        .enumerate()
        .map(|(i, w)| {
            (
                x0 + i as f64 * bin_width,
                w / (w_exact.max(1e-300) * bin_width),
            )
        })
        .collect();
    steps.push((x0 + n_bins as f64 * bin_width, 0.0));

    let best = g.best();
    let mut series = vec![Series::new(
        format!("weighted histogram ({} exact rows)", exact.len()),
        SeriesKind::Steps,
        steps,
        5,
    )];
    if let Some(b) = bands {
        // Band densities over all rows (exact rows counted in their band).
        let total = g.sample.total_weight;
        let mut pts = Vec::new();
        for band in b.band.iter().filter(|b| b.hi_kph.is_finite()) {
            let w: f64 = g
                .sample
                .obs
                .iter()
                .filter(|o| match o.value {
                    Value::Exact(x) => x >= band.lo_kph && x < band.hi_kph,
                    Value::Interval(lo, hi) => lo >= band.lo_kph && hi <= band.hi_kph,
                })
                .map(|o| o.weight)
                .sum();
            pts.push((band.lo_kph, w / (total * (band.hi_kph - band.lo_kph))));
            pts.push((band.hi_kph, w / (total * (band.hi_kph - band.lo_kph))));
        }
        if !pts.is_empty() {
            // Steps draw (left edge, height) pairs: keep the band starts and the final edge.
            let mut s: Vec<(f64, f64)> = pts.chunks(2).map(|c| c[0]).collect();
            if let Some(last) = pts.last() {
                s.push((last.0, 0.0));
            }
            series.push(Series::new(
                format!("all {} rows by DVEST band", g.sample.obs.len()),
                SeriesKind::Steps,
                s,
                4,
            ));
        }
    }
    let n_pts = 300;
    for (i, f) in g.fits.iter().enumerate() {
        let d = &f.fit.dist;
        let curve: Vec<(f64, f64)> = (0..=n_pts)
            .map(|k| {
                let x = x0 + (x1 - x0) * k as f64 / n_pts as f64;
                (x, d.pdf(x))
            })
            .collect();
        let chosen = i == g.chosen;
        series.push(Series::new(
            format!(
                "{}{} (AIC {:.1})",
                d.family().as_str(),
                if chosen { ", chosen" } else { "" },
                f.fit.aic
            ),
            if chosen {
                SeriesKind::Line
            } else {
                SeriesKind::Dashed
            },
            curve,
            i,
        ));
    }
    let what = if g.variable == "delta_v_kph" {
        ("delta-V", "delta-V (km/h)")
    } else {
        ("stature", "stature (cm)")
    };
    LineChart {
        title: format!(
            "{} {}: {} fit",
            what.0,
            if g.group.is_empty() { "all" } else { &g.group },
            best.fit.dist.family().as_str()
        ),
        x_label: what.1.into(),
        y_label: "density".into(),
        series,
        markers,
        x_range: Some((x0, x1)),
        y_range: None,
    }
    .to_svg(800, 500)
}
