//! Where the numbers come from: the occupant surrogate against its targets and the quality of
//! the approximating functions, the fitted PDFs, the row ledger, the other stages' figures and
//! the last run's manifest. These tables are shown as their stages wrote them (columns read
//! generically), so the report does not break when a stage adds a column.

use super::document::{Document, Table};
use super::frame::{bools, render};
use super::sources::Sources;
use crate::pipeline::files;

const REPORT_FIGURE_PREFIX: &str = "fig";
const APPROX_FIGURE_PREFIX: &str = "approx_quality";

/// The surrogate-vs-target table of the occupant stage and the regression quality of the
/// approximating functions, with their predicted-vs-training figures.
pub fn occupant(doc: &mut Document, src: &Sources) {
    doc.h(2, "Occupant surrogate and approximating functions");
    match src.table(files::OCCUPANT_CHECKS) {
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
            doc.table(render(
                &df,
                "Surrogate vs target (occupant_checks.parquet)",
                100,
            ));
        }
        Ok(_) => doc
            .p("Trained on test results: no surrogate checks (occupant_checks.parquet is empty)."),
        Err(e) => doc.note(format!("No surrogate checks: {e}")),
    }
    match src
        .table(files::APPROX_FITS)
        .and_then(|df| crate::occupant::approx::quality_table(&df).map_err(|e| e.to_string()))
    {
        Ok(rows) => {
            let mut t = Table::new(
                "Approximating functions: regression quality (approx_fits.parquet)",
                &crate::occupant::approx::QUALITY_HEADER,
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
}

pub fn pdf_fits(doc: &mut Document, src: &Sources) {
    doc.h(2, "Fitted distributions");
    match src.table(files::PDF_FITS) {
        Ok(df) => doc.table(render(&df, "Fitted PDFs (pdf_fits.parquet)", 200)),
        Err(e) => doc.note(format!("No PDF fits: {e}")),
    }
    for f in src.svg_files().into_iter().filter(|f| is_pdf_figure(f)) {
        if let Ok(svg) = src.text(&f) {
            doc.external_figure(&f, svg, format!("{f} (statistics stage)"));
        }
    }
}

fn is_pdf_figure(f: &str) -> bool {
    f.contains("pdf") || f.contains("fit")
}

pub fn ledger(doc: &mut Document, src: &Sources) {
    doc.h(2, "Row ledger");
    doc.p(
        "Every input row of every table and year: kept, excluded by a named rule, or quarantined; \
         every value set unknown, by field and reason; every line of the text files.",
    );
    match src.table(files::LEDGER) {
        Ok(df) => doc.table(render(&df, "ledger.parquet", 800)),
        Err(e) => doc.note(format!("No row ledger: {e}")),
    }
    match src.table(files::QUARANTINE) {
        Ok(df) => {
            let action = df.column("action").ok().and_then(|c| c.str().ok().cloned());
            let count = |a: &str| {
                action
                    .as_ref()
                    .map_or(df.height(), |c| c.iter().filter(|v| *v == Some(a)).count())
            };
            doc.p(format!(
                "{} rows are quarantined and {} values set unknown (quarantine.parquet).",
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

pub fn stage_figures(doc: &mut Document, src: &Sources) {
    let others: Vec<String> = src
        .svg_files()
        .into_iter()
        .filter(|f| {
            !f.starts_with(REPORT_FIGURE_PREFIX)
                && !f.starts_with(APPROX_FIGURE_PREFIX)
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
pub fn manifest(doc: &mut Document, src: &Sources) {
    doc.h(2, "Run");
    let Ok(text) = src.text(crate::pipeline::runner::MANIFEST_FILE) else {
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
