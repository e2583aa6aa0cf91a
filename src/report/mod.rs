//! Report stage: the validation report, `report.html` (self-contained, SVG inline, opens offline)
//! and `report.md` with its SVG figures beside it, rebuilt from a run's existing outputs. Every
//! input table is optional: a missing or unreadable one becomes a note in the report.

pub mod aggressivity;
pub mod chart;
pub mod document;
pub mod dose;
pub mod fleet_mix;
pub mod frame;
pub mod harm_view;
pub mod html;
pub mod loyo;
pub mod markdown;
pub mod provenance;
pub mod scenarios;
pub mod sources;
pub mod validation;

use std::path::{Path, PathBuf};

use crate::pipeline::files;
use crate::table::{OutputSet, TableError};
use document::{Block, Document};
use sources::Sources;

/// Errors of the report stage (only writing can fail; inputs are optional).
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error("report output folder {0} does not exist")]
    MissingDir(PathBuf),
    #[error(transparent)]
    Table(#[from] TableError),
}

/// The rendered report.
#[derive(Debug, Clone)]
pub struct Report {
    pub html: String,
    pub md: String,
    /// (file name, SVG) of the report's own figures, to be written beside `report.md`.
    pub svgs: Vec<(String, String)>,
}

impl Report {
    /// The files of the report, named relative to the output folder.
    pub fn files(&self) -> Vec<(String, Vec<u8>)> {
        let mut out = vec![
            (
                files::REPORT_HTML.to_string(),
                self.html.clone().into_bytes(),
            ),
            (files::REPORT_MD.to_string(), self.md.clone().into_bytes()),
        ];
        out.extend(
            self.svgs
                .iter()
                .map(|(n, s)| (n.clone(), s.clone().into_bytes())),
        );
        out
    }

    /// Write the report into `dir` atomically (all files or none).
    pub fn write(&self, dir: &Path) -> Result<Vec<PathBuf>, ReportError> {
        let mut set = OutputSet::new();
        for (name, bytes) in self.files() {
            set.bytes(dir.join(name), &bytes)?;
        }
        Ok(set.commit()?)
    }
}

/// Build the report from the tables in `out_dir`; `title` heads it (the pipeline's name and
/// description, say).
pub fn build(out_dir: &Path, title: &str) -> Result<Report, ReportError> {
    if !out_dir.is_dir() {
        return Err(ReportError::MissingDir(out_dir.to_path_buf()));
    }
    let src = Sources::new(out_dir);
    let mut doc = Document {
        title: title.to_string(),
        ..Default::default()
    };
    doc.p(
        "Fleet systems model: expected annual occupants by maximum AIS, Harm = Σ p_i s_i, with case \
         weights p_i from NASS CDS field statistics and harm vectors s_i from crash simulation, \
         occupant approximating functions and injury risk curves.",
    );
    doc.h(2, "Findings");
    let findings_at = doc.blocks.len();
    let mut findings: Vec<String> = Vec::new();

    let rows = src
        .table(files::VALIDATION)
        .and_then(|df| validation::read_rows(&validation::sample_all(df)?));
    match &rows {
        Ok(rows) => findings.extend(validation::section(&mut doc, rows)),
        Err(e) => {
            doc.h(2, "Model against field");
            doc.note(format!("No validation: {e}"));
        }
    }
    findings.extend(dose::section(&mut doc, &src));
    dose::regions_section(&mut doc, &src);
    findings.extend(loyo::section(&mut doc, &src));
    findings.extend(loyo::curve_sets_section(&mut doc, &src));
    dose::field_terms_section(&mut doc, &src);
    dose::convergence_section(&mut doc, &src);
    match src.table(files::HARM).and_then(|df| harm_view::read(&df)) {
        Ok(h) => findings.extend(aggressivity::section(&mut doc, &h)),
        Err(e) => {
            doc.h(2, "Car and LTV occupants in car–LTV head-on crashes");
            doc.note(format!("No harm table: {e}"));
        }
    }
    findings.extend(fleet_mix::section(&mut doc, src.table(files::FLEET_MIX)));
    findings.extend(scenarios::section(&mut doc, &src));
    match &rows {
        Ok(rows) => validation::limitations(&mut doc, rows),
        Err(e) => {
            doc.h(2, "What the model is not yet good at");
            doc.note(format!("Cannot say without the validation table: {e}"));
        }
    }
    provenance::occupant(&mut doc, &src);
    provenance::pdf_fits(&mut doc, &src);
    provenance::ledger(&mut doc, &src);
    provenance::stage_figures(&mut doc, &src);
    provenance::manifest(&mut doc, &src);

    let findings_block = if findings.is_empty() {
        Block::Note("No findings: the harm and validation tables are missing.".into())
    } else {
        Block::List(findings)
    };
    doc.blocks.insert(findings_at, findings_block);
    Ok(Report {
        html: html::render(&doc),
        md: markdown::render(&doc),
        svgs: doc.svgs,
    })
}
