//! Errors of a pipeline run: one enum for every stage's failure, each keeping its source. Its
//! own file, so the runner, the lock and the commit share it without importing each other.

use std::path::PathBuf;

use super::settings::SettingsError;
use crate::table::TableError;

/// Errors of a pipeline run; each stage's own error passes through with its context.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    #[error(transparent)]
    Settings(#[from] SettingsError),
    #[error(transparent)]
    Table(#[from] TableError),
    #[error(transparent)]
    Cds(#[from] crate::cds::CdsError),
    #[error(transparent)]
    Stats(#[from] crate::stats::StatsError),
    #[error(transparent)]
    Vehicle(#[from] crate::vehicle::VehicleError),
    #[error(transparent)]
    Occupant(#[from] crate::occupant::OccupantError),
    #[error(transparent)]
    Injury(#[from] crate::injury::InjuryError),
    #[error(transparent)]
    Dictionary(#[from] crate::dictionary::DictionaryError),
    #[error(transparent)]
    Harm(#[from] crate::harm::HarmError),
    #[error(transparent)]
    FieldFit(#[from] crate::field_fit::FieldFitError),
    #[error(transparent)]
    Report(#[from] crate::report::ReportError),
    #[error(transparent)]
    Uncertainty(#[from] crate::uncertainty::UncertaintyError),
    #[error(transparent)]
    Years(#[from] crate::years::YearsError),
    #[error(transparent)]
    DataTable(#[from] crate::stats::DataTableError),
    #[error(transparent)]
    Polars(#[from] polars::prelude::PolarsError),
    #[error("raw data folder {0} does not exist: pass --raw DIR, or run `fsm synth` to write the sample")]
    MissingRaw(PathBuf),
    #[error("raw data path {0} is a file, not a folder: pass the folder that holds the gvYYYY, veYYYY and oaYYYY tables")]
    RawNotAFolder(PathBuf),
    #[error("output folder {dir}: {file} is a file, not a folder")]
    OutputPath { dir: PathBuf, file: PathBuf },
    #[error("output folder {dir} was not written by fsm (no manifest.json) and holds the folder {sub}: refusing to replace it; choose another --out")]
    ForeignOutput { dir: PathBuf, sub: PathBuf },
    #[error("output folder {dir} is being written by another fsm run, {holder} (lock {lock}); wait for it, or leave out --no-wait to wait")]
    Locked {
        dir: PathBuf,
        lock: PathBuf,
        holder: String,
    },
    /// A stage's own finding (no underlying error): what is wrong and what to do.
    #[error("stage `{stage}`: {message}")]
    Stage { stage: String, message: String },
    /// An optimiser's failure in a stage, saying what it was fitting.
    #[error("stage `{stage}`: {what}: {source}")]
    Solver {
        stage: String,
        what: &'static str,
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// A stage's error, named with the stage it failed in; the error itself is the source.
    #[error("stage `{stage}`: {source}")]
    InStage {
        stage: String,
        #[source]
        source: Box<PipelineError>,
    },
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

impl PipelineError {
    /// `e` as an error of the stage `stage`, keeping `e` as its source.
    pub(crate) fn in_stage(stage: &str, e: impl Into<PipelineError>) -> Self {
        PipelineError::InStage {
            stage: stage.into(),
            source: Box::new(e.into()),
        }
    }

    /// [`PipelineError::in_stage`] for `map_err`.
    pub(crate) fn stage_fn<E: Into<PipelineError>>(
        stage: &str,
    ) -> impl Fn(E) -> PipelineError + '_ {
        move |e| PipelineError::in_stage(stage, e)
    }
}
