//! Where the numbers come from: the occupant surrogate against its targets and the quality of
//! the approximating functions, the fitted PDFs, the row ledger, the other stages' figures and
//! the last run's manifest. These tables are shown as their stages wrote them (columns read
//! generically), so the report does not break when a stage adds a column.

use super::document::{Block, Document, RowFlag, Table};
use super::frame::{bools, count, f64s, number, render, strs, yes_no, Res};
use super::sources::Sources;

use crate::layout;
use std::path::Path;

const REPORT_FIGURE_PREFIX: &str = "fig";
const APPROX_FIGURE_PREFIX: &str = "approx_quality";
/// The figures of `fsm approx-check`.
const APPROX_CHECK_FIGURE_PREFIX: &str = "approx_check_";

/// The surrogate-vs-target table of the occupant stage and the regression quality of the
/// approximating functions, with their predicted-vs-training figures.
pub(crate) fn occupant(doc: &mut Document, src: &Sources) {
    doc.h(2, "Occupant surrogate and approximating functions");
    match src.table(layout::OCCUPANT_CHECKS) {
        Ok(df) if df.height() > 0 => {
            let failed = bools(&df, "pass")
                .ok()
                .map(|b| b.iter().filter(|p| **p == Some(false)).count());
            let known = super::frame::strs(&df, "known_miss")
                .map(|k| k.iter().filter(|k| !k.is_empty()).count())
                .unwrap_or(0);
            doc.p(format!(
                "The calibrated surrogate on the vehicle stage's car barrier pulses, against the \
                 published dummy responses{}.",
                failed.map_or(String::new(), |n| format!(
                    ": {n} of {} checks outside their target{}",
                    df.height(),
                    if known > 0 {
                        format!(
                            ", {known} of them misses the calibration table declares it cannot \
                             close (column `known_miss` says why)"
                        )
                    } else {
                        String::new()
                    }
                ))
            ));
            let mut t = render(&df, "Surrogate vs target (occupant_checks.parquet)", 100);
            if let Ok(pass) = bools(&df, "pass") {
                t.flags = pass.iter().map(|p| RowFlag::of(*p)).collect();
                if let Some(j) = t.header.iter().position(|h| h == "pass") {
                    for (row, p) in t.rows.iter_mut().zip(&pass) {
                        row[j] = super::document::inside_text(*p);
                    }
                    t.header[j] = "target met".into();
                }
            }
            doc.table(t);
        }
        Ok(_) => doc
            .p("Trained on test results: no surrogate checks (occupant_checks.parquet is empty)."),
        Err(e) => doc.note(format!("No surrogate checks: {e}")),
    }
    match src.text(layout::APPROX_QUALITY).and_then(|text| {
        markdown_table(&text)
            .ok_or_else(|| format!("{} holds no table", layout::APPROX_QUALITY).into())
    }) {
        Ok((header, rows)) => {
            let header: Vec<&str> = header.iter().map(String::as_str).collect();
            let mut t = Table::new(
                "Approximating functions: regression quality (approx_fits.parquet)",
                &header,
            );
            for r in rows {
                t.row(r);
            }
            doc.table(t);
        }
        Err(e) => doc.note(format!("No approximating functions: {e}")),
    }
    for f in src
        .svg_files()
        .into_iter()
        .filter(|f| f.starts_with(APPROX_FIGURE_PREFIX))
    {
        if let Ok(svg) = src.text(&f) {
            doc.external_figure(
                &f,
                svg,
                format!("{f}: predicted against training, by restraint"),
            );
        }
    }
    approx_check(doc, src);
}

/// The approximating functions against the surrogate on the grid's pulses, when `fsm
/// approx-check` has written `approx_check.parquet`.
fn approx_check(doc: &mut Document, src: &Sources) {
    let Ok(df) = src.table(layout::APPROX_CHECK) else {
        return;
    };
    let summary = crate::occupant::check::summarise(&df, Path::new(layout::APPROX_CHECK));
    let loo = src
        .table(layout::APPROX_FITS)
        .ok()
        .and_then(|df| {
            crate::occupant::check::loo_rmse_pooled(&df, Path::new(layout::APPROX_FITS)).ok()
        })
        .unwrap_or_default();
    match summary {
        Ok(rows) => {
            doc.p(
                "The fitted functions against the surrogate itself on the grid's own crash \
                 pulses (none of them a training pulse): every crash of the sweep, every \
                 configuration of its vehicle class, error = predicted − surrogate on the \
                 fitted scale (ln for HIC and femur load). Beside it, the fits' own \
                 leave-one-out RMSE on the designed pulses, pooled over configurations as \
                 the RMS error is.",
            );
            let mut t = Table::new(
                "Approximating functions against the surrogate on the grid's pulses (approx_check.parquet)",
                &[
                    "target",
                    "comparisons",
                    "median |error|",
                    "95th percentile |error|",
                    "RMS error",
                    "mean error",
                    "fits' pooled LOO RMSE",
                ],
            );
            for r in rows {
                let l = loo
                    .get(&r.target)
                    .map_or("–".to_string(), |v| format!("{v:.3}"));
                t.row(vec![
                    r.target.clone(),
                    r.n.to_string(),
                    format!("{:.3}", r.median_abs),
                    format!("{:.3}", r.p95_abs),
                    format!("{:.3}", r.rms),
                    format!("{:+.3}", r.bias),
                    l,
                ]);
            }
            doc.table(t);
        }
        Err(e) => doc.note(format!("approx_check.parquet: {e}")),
    }
    for f in src
        .svg_files()
        .into_iter()
        .filter(|f| f.starts_with(APPROX_CHECK_FIGURE_PREFIX))
    {
        if let Ok(svg) = src.text(&f) {
            doc.external_figure(
                &f,
                svg,
                format!("{f}: predicted against the surrogate on the grid's pulses, by restraint"),
            );
        }
    }
}

pub(crate) fn pdf_fits(doc: &mut Document, src: &Sources) {
    doc.h(2, "Fitted distributions");
    match src.table(layout::PDF_FITS).and_then(|df| pdf_table(&df)) {
        Ok(t) => {
            doc.table(t);
            doc.blocks.push(Block::Links(vec![(
                layout::PDF_FITS.to_string(),
                format!("every column of every fit: `{}`", layout::PDF_FITS),
            )]));
        }
        Err(e) => doc.note(format!("No PDF fits: {e}")),
    }
    for f in src.svg_files().into_iter().filter(|f| is_pdf_figure(f)) {
        if let Ok(svg) = src.text(&f) {
            doc.external_figure(&f, svg, format!("{f} (statistics stage)"));
        }
    }
}

/// `name=value,…` with each value to 4 significant digits (the table keeps full precision).
fn short_parameters(p: &str) -> String {
    p.split(',')
        .map(|kv| match kv.split_once('=') {
            Some((k, v)) => match v.parse::<f64>() {
                Ok(x) => format!("{k} = {}", number(x)),
                Err(_) => kv.to_string(),
            },
            None => kv.to_string(),
        })
        .collect::<Vec<_>>()
        .join(", ")
}

/// The fitted PDFs, the columns a reader compares (the file has them all).
fn pdf_table(df: &polars::prelude::DataFrame) -> Res<Table> {
    let s = |c: &str| strs(df, c);
    let f = |c: &str| f64s(df, c);
    let (var, group, family, params) =
        (s("variable")?, s("group")?, s("family")?, s("parameters")?);
    let chosen = bools(df, "chosen")?;
    let (daic, ks, chi2p, mean, sd, n) = (
        f("delta_aic")?,
        f("ks")?,
        f("chi2_p")?,
        f("mean")?,
        f("sd")?,
        f("n")?,
    );
    let mut t = Table::new(
        "Fitted PDFs: every candidate family of every group (the lowest AIC is chosen)",
        &[
            "variable",
            "group",
            "family",
            "chosen",
            "parameters",
            "ΔAIC",
            "KS D",
            "χ² p",
            "mean",
            "sd",
            "n",
        ],
    );
    t.numeric = vec![
        false, false, false, false, false, true, true, true, true, true, true,
    ];
    let num = |x: Option<f64>| x.map_or("—".into(), number);
    for i in 0..df.height() {
        t.row(vec![
            var[i].clone(),
            group[i].replace(',', ", "),
            family[i].clone(),
            chosen[i].map_or("—", yes_no).into(),
            short_parameters(&params[i]),
            num(daic[i]),
            num(ks[i]),
            num(chi2p[i]),
            num(mean[i]),
            num(sd[i]),
            n[i].map_or("—".into(), count),
        ]);
    }
    Ok(t)
}

/// A statistics-stage figure of a fitted group (by its name prefix: the report's own figures,
/// such as `fig_dose_mais3_fit.svg`, must not be taken for one when a rerun finds them).
fn is_pdf_figure(f: &str) -> bool {
    f.starts_with(layout::STATS_FIT_FIGURE_PREFIX)
}

pub(crate) fn ledger(doc: &mut Document, src: &Sources) {
    doc.h(2, "Row ledger");
    doc.p(
        "Every input row of every table and year: kept, excluded by a named rule, or quarantined; \
         every value set unknown, by field and reason; every line of the text files. The tables \
         below sum it; the full ledger is linked.",
    );
    match src.table(layout::LEDGER) {
        Ok(df) => match ledger_tables(&df) {
            Ok((by_year, by_rule)) => {
                doc.table(by_year);
                doc.table(by_rule);
                doc.blocks.push(Block::Links(vec![
                    (
                        layout::LEDGER.to_string(),
                        format!("the full ledger, `{}`", layout::LEDGER),
                    ),
                    (
                        layout::LEDGER_CSV.to_string(),
                        format!("the same as CSV, `{}`", layout::LEDGER_CSV),
                    ),
                ]));
            }
            Err(e) => doc.note(format!("ledger.parquet: {e}")),
        },
        Err(e) => doc.note(format!("No row ledger: {e}")),
    }
    match src.table(layout::QUARANTINE) {
        Ok(df) => {
            let action = df.column("action").ok().and_then(|c| c.str().ok().cloned());
            let count = |a: &str| {
                action
                    .as_ref()
                    .map_or(df.height(), |c| c.iter().filter(|v| *v == Some(a)).count())
            };
            doc.p(format!(
                "{} rows are quarantined and {} values set unknown (`quarantine.parquet`).",
                count(crate::cds::quarantine::QUARANTINED),
                if action.is_some() {
                    count(crate::cds::quarantine::SET_UNKNOWN)
                } else {
                    0
                }
            ))
        }
        Err(e) => doc.note(format!("No quarantine table: {e}")),
    }
}

/// The ledger summed: rows by table and year (read = kept + excluded + quarantined), and the
/// exclusions, quarantines and values set unknown by rule over all years.
fn ledger_tables(df: &polars::prelude::DataFrame) -> Res<(Table, Table)> {
    let (table, file, outcome, rule) = (
        strs(df, "table")?,
        strs(df, "file")?,
        strs(df, "outcome")?,
        strs(df, "rule")?,
    );
    let year = f64s(df, "year")?;
    let rows = f64s(df, "rows")?;
    let weighted = f64s(df, "weighted")?;
    type Key = (String, i64);
    let mut keys: Vec<Key> = Vec::new();
    let mut sums: std::collections::HashMap<(Key, &str), f64> = Default::default();
    let mut files_of: std::collections::HashMap<Key, String> = Default::default();
    let mut by_rule: Vec<((String, String, String), f64, f64)> = Vec::new();
    for i in 0..df.height() {
        let k: Key = (table[i].clone(), year[i].unwrap_or(0.0) as i64);
        if !keys.contains(&k) {
            keys.push(k.clone());
        }
        let name = file[i].rsplit('/').next().unwrap_or(&file[i]).to_string();
        files_of.entry(k.clone()).or_insert(name);
        let o = outcome[i].as_str();
        let slot = match o {
            "read" | "kept" | "excluded" | "quarantined" | "set_unknown" => o,
            _ => continue,
        };
        *sums.entry((k, slot)).or_insert(0.0) += rows[i].unwrap_or(0.0);
        if matches!(o, "excluded" | "quarantined" | "set_unknown") {
            let rk = (table[i].clone(), o.to_string(), rule[i].clone());
            let (r, w) = (rows[i].unwrap_or(0.0), weighted[i].unwrap_or(0.0));
            match by_rule.iter_mut().find(|x| x.0 == rk) {
                Some(x) => {
                    x.1 += r;
                    x.2 += w;
                }
                None => by_rule.push((rk, r, w)),
            }
        }
    }
    let mut t = Table::new(
        "Rows by table and year (ledger.parquet): read = kept + excluded + quarantined",
        &[
            "table",
            "year",
            "file",
            "read",
            "kept",
            "excluded",
            "quarantined",
            "values set unknown",
        ],
    );
    t.numeric = vec![false, false, false, true, true, true, true, true];
    for k in &keys {
        let g = |slot: &str| count(sums.get(&(k.clone(), slot)).copied().unwrap_or(0.0));
        t.row(vec![
            k.0.clone(),
            k.1.to_string(),
            files_of.get(k).cloned().unwrap_or_default(),
            g("read"),
            g("kept"),
            g("excluded"),
            g("quarantined"),
            g("set_unknown"),
        ]);
    }
    let mut r = Table::new(
        "Rows excluded or quarantined and values set unknown, by rule, all years",
        &["table", "outcome", "rule", "rows", "weighted rows"],
    );
    r.numeric = vec![false, false, false, true, true];
    for ((tb, o, rl), n, w) in by_rule.into_iter().filter(|x| x.1 > 0.0) {
        r.row(vec![tb, o, rl, count(n), count(w)]);
    }
    Ok((t, r))
}

pub(crate) fn stage_figures(doc: &mut Document, src: &Sources) {
    let others: Vec<String> = src
        .svg_files()
        .into_iter()
        .filter(|f| {
            !f.starts_with(REPORT_FIGURE_PREFIX)
                && !f.starts_with(APPROX_FIGURE_PREFIX)
                && !f.starts_with(APPROX_CHECK_FIGURE_PREFIX)
                && !is_pdf_figure(f)
        })
        .collect();
    if others.is_empty() {
        return;
    }
    doc.h(2, "Other stage figures");
    for f in others {
        if let Ok(svg) = src.text(&f) {
            doc.external_figure(&f, svg, f.clone());
        }
    }
}

/// The run as its manifest describes it (the report is rendered from the manifest of the run's
/// other stages, written just before). Only what a cached rerun keeps is shown — each stage's
/// producing run and duration, not this run's clock or statuses — so a reused report is never
/// behind the manifest.
pub(crate) fn manifest(doc: &mut Document, src: &Sources) {
    doc.h(2, "Run");
    let Ok(text) = src.text(layout::MANIFEST) else {
        doc.note("No manifest.json (the report was built outside a run).");
        return;
    };
    let Ok(m) = serde_json::from_str::<serde_json::Value>(&text) else {
        doc.note("manifest.json could not be parsed.");
        return;
    };
    let s = |v: &serde_json::Value| v.as_str().unwrap_or("?").to_string();
    let tool = &m["tool"];
    let commit = match tool["git_commit"].as_str() {
        Some(c) if tool["git_dirty"].as_bool() == Some(true) => {
            format!(", git commit {c} with uncommitted changes")
        }
        Some(c) => format!(", git commit {c}"),
        None => String::new(),
    };
    doc.p(format!(
        "{} {} (build {}{commit}); pipeline {} (SHA-256 {}).",
        s(&tool["name"]),
        s(&tool["version"]),
        s(&tool["build_id"]),
        s(&m["pipeline_file"]),
        s(&m["pipeline_sha256"]),
    ));
    let mut t = super::document::Table::new(
        "Stages (manifest.json): the run that produced each stage's outputs",
        &["stage", "produced", "seconds", "outputs"],
    );
    let mut notes = Vec::new();
    for st in m["stages"].as_array().into_iter().flatten() {
        let outs: Vec<String> = st["outputs"]
            .as_array()
            .into_iter()
            .flatten()
            .map(|o| match o["rows"].as_u64() {
                Some(r) => format!("{} ({r} rows)", s(&o["path"])),
                None => s(&o["path"]),
            })
            .collect();
        let mut produced = st["produced_at"].as_str().unwrap_or("?").to_string();
        if st["stale"].as_bool() == Some(true) {
            produced.push_str(" (inputs changed since)");
        }
        t.row(vec![
            s(&st["stage"]),
            produced,
            format!("{:.2}", st["seconds"].as_f64().unwrap_or(f64::NAN)),
            outs.join(", "),
        ]);
        for n in st["notes"].as_array().into_iter().flatten() {
            notes.push(format!("{}: {}", s(&st["stage"]), s(n)));
        }
    }
    t.numeric = vec![false, false, true, false];
    doc.table(t);
    for n in notes {
        doc.note(n);
    }
}

/// Header and rows of the first Markdown table in `text` (`| a | b |` lines, the second one the
/// `|---|` rule). The occupant stage writes its regression-quality summary so; the report shows
/// what the stage wrote rather than summarising the fits again.
fn markdown_table(text: &str) -> Option<(Vec<String>, Vec<Vec<String>>)> {
    let cells = |line: &str| -> Vec<String> {
        let inner = line.trim().trim_start_matches('|').trim_end_matches('|');
        inner.split('|').map(|c| c.trim().to_string()).collect()
    };
    let mut lines = text
        .lines()
        .skip_while(|l| !l.trim_start().starts_with('|'));
    let header = cells(lines.next()?);
    lines.next().filter(|rule| rule.contains("---"))?;
    let rows = lines
        .take_while(|l| l.trim_start().starts_with('|'))
        .map(cells)
        .collect();
    Some((header, rows))
}

#[cfg(test)]
mod tests {
    use super::{is_pdf_figure, markdown_table};

    /// A rerun finds the previous run's report figures in the folder: only the statistics
    /// stage's own fit figures are shown as such (a fresh run and a rerun give the same report).
    #[test]
    fn only_the_statistics_stage_figures_are_fit_figures() {
        assert!(is_pdf_figure(
            "stats_fit_delta_v_kph_mode-single_vehicle-car.svg"
        ));
        assert!(is_pdf_figure("stats_fit_height_cm_seat-driver.svg"));
        assert!(!is_pdf_figure("fig_dose_mais3_fit.svg"));
        assert!(!is_pdf_figure("approx_quality_chest_g.svg"));
    }

    #[test]
    fn markdown_table_reads_back_what_the_occupant_stage_writes() {
        let header = crate::occupant::approx::QUALITY_HEADER;
        let text = format!(
            "# Approximating functions: regression quality\n\n| {} |\n|{}\n| a | 1 | 2–3 |\n| b | 4 | 5 |\n\nafter\n",
            header.join(" | "),
            "---|".repeat(header.len())
        );
        let (h, rows) = markdown_table(&text).unwrap();
        assert_eq!(h, header);
        assert_eq!(rows, vec![vec!["a", "1", "2–3"], vec!["b", "4", "5"]]);
        assert!(markdown_table("no table here\n").is_none());
        assert!(
            markdown_table("| a |\n| b |\n").is_none(),
            "a header without its rule"
        );
    }
}
