//! Stage execution: content-hash caching, atomic outputs, progress bars and the run manifest.

use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use polars::prelude::DataFrame;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Instant, SystemTime, UNIX_EPOCH};

use super::settings::{Pipeline, SettingsError};
use crate::table::{OutputSet, TableError};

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
    #[error("raw data folder {0} does not exist: pass --raw DIR, or run `fsm synth` to write the sample")]
    MissingRaw(PathBuf),
    #[error("stage `{stage}`: {message}")]
    Stage { stage: String, message: String },
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

/// What a stage produces: a table (written as Parquet) or a file (SVG, HTML, JSON…).
pub enum Output {
    Table(DataFrame),
    File(Vec<u8>),
}

#[derive(Debug, Clone, Copy, Default)]
pub struct RunOptions {
    /// Rerun every stage even when its inputs are unchanged.
    pub force: bool,
    /// Draw progress bars (on a terminal).
    pub progress: bool,
}

/// One stage's entry in the manifest.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct StageReport {
    pub stage: String,
    /// "ran" or "cached".
    pub status: String,
    pub seconds: f64,
    pub fingerprint: String,
    pub inputs: Vec<FileEntry>,
    pub outputs: Vec<FileEntry>,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct FileEntry {
    pub path: String,
    pub sha256: String,
    pub bytes: u64,
    /// Row count, for tables.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub rows: Option<usize>,
}

/// Cache state kept in the output folder between runs.
#[derive(Debug, Default, Serialize, Deserialize)]
struct State {
    stages: BTreeMap<String, StageReport>,
}

const STATE_FILE: &str = ".fsm-state.json";
pub const MANIFEST_FILE: &str = "manifest.json";

/// A run in progress over one output folder.
pub struct Run {
    out: PathBuf,
    opts: RunOptions,
    state: State,
    reports: Vec<StageReport>,
    bars: MultiProgress,
    pipeline_json: serde_json::Value,
    source: PathBuf,
    started: u64,
}

impl Run {
    pub fn open(p: &Pipeline, opts: RunOptions) -> Result<Self, PipelineError> {
        Self::open_in(p, p.output_dir(), opts)
    }

    pub fn open_in(p: &Pipeline, out: PathBuf, opts: RunOptions) -> Result<Self, PipelineError> {
        std::fs::create_dir_all(&out).map_err(|source| PipelineError::Io {
            path: out.clone(),
            source,
        })?;
        let state = std::fs::read(out.join(STATE_FILE))
            .ok()
            .and_then(|b| serde_json::from_slice(&b).ok())
            .unwrap_or_default();
        let bars = MultiProgress::with_draw_target(if opts.progress {
            ProgressDrawTarget::stderr()
        } else {
            ProgressDrawTarget::hidden()
        });
        Ok(Run {
            out,
            opts,
            state,
            reports: Vec::new(),
            bars,
            pipeline_json: serde_json::to_value(p).unwrap_or(serde_json::Value::Null),
            source: p.source.clone(),
            started: unix_now(),
        })
    }

    pub fn out_dir(&self) -> &Path {
        &self.out
    }

    /// Path of an output of this run.
    pub fn path(&self, name: &str) -> PathBuf {
        self.out.join(name)
    }

    /// Run (or reuse) one stage. `inputs` are the files it reads, `settings` everything else it
    /// depends on; `body` computes its outputs, named relative to the output folder.
    pub fn stage<S, F>(
        &mut self,
        name: &str,
        inputs: &[PathBuf],
        settings: &S,
        body: F,
    ) -> Result<StageReport, PipelineError>
    where
        S: Serialize + ?Sized,
        F: FnOnce(&ProgressBar) -> Result<Vec<(String, Output)>, PipelineError>,
    {
        let t0 = Instant::now();
        let inputs: Vec<FileEntry> = inputs
            .iter()
            .map(|p| file_entry(p, None))
            .collect::<Result<_, _>>()?;
        let mut h = Sha256::new();
        h.update(name.as_bytes());
        h.update(env!("CARGO_PKG_VERSION").as_bytes());
        // sources and embedded tables of this build (build.rs)
        h.update(env!("FSM_BUILD_ID").as_bytes());
        h.update(serde_json::to_vec(settings).unwrap_or_default());
        for i in &inputs {
            h.update(i.sha256.as_bytes());
        }
        let fingerprint = hex(&h.finalize());

        let bar = self.bars.add(ProgressBar::new_spinner());
        bar.set_style(
            ProgressStyle::with_template(
                "{prefix:>10} {spinner} [{elapsed_precise}] {wide_bar} {pos}/{len} {msg}",
            )
            .unwrap_or_else(|_| ProgressStyle::default_spinner()),
        );
        bar.set_prefix(name.to_string());

        if !self.opts.force {
            if let Some(prev) = self.state.stages.get(name) {
                if prev.fingerprint == fingerprint && self.outputs_intact(prev) {
                    let mut r = prev.clone();
                    r.status = "cached".into();
                    r.seconds = t0.elapsed().as_secs_f64();
                    bar.finish_with_message("unchanged, reused");
                    self.reports.push(r.clone());
                    return Ok(r);
                }
            }
        }

        let produced = body(&bar)?;
        let mut set = OutputSet::new();
        let mut rows = Vec::new();
        for (rel, output) in produced {
            let path = self.out.join(&rel);
            match output {
                Output::Table(mut df) => {
                    rows.push((rel, Some(df.height())));
                    set.parquet(&path, &mut df)?;
                }
                Output::File(bytes) => {
                    rows.push((rel, None));
                    set.bytes(&path, &bytes)?;
                }
            }
        }
        set.commit()?;
        let outputs = rows
            .into_iter()
            .map(|(rel, n)| {
                let mut e = file_entry(&self.out.join(&rel), n)?;
                e.path = rel;
                Ok(e)
            })
            .collect::<Result<Vec<_>, PipelineError>>()?;
        let report = StageReport {
            stage: name.to_string(),
            status: "ran".into(),
            seconds: t0.elapsed().as_secs_f64(),
            fingerprint,
            inputs,
            outputs,
        };
        bar.finish_with_message(format!("done in {:.2} s", report.seconds));
        self.state.stages.insert(name.to_string(), report.clone());
        self.save_state()?;
        self.reports.push(report.clone());
        Ok(report)
    }

    fn outputs_intact(&self, prev: &StageReport) -> bool {
        prev.outputs.iter().all(|o| {
            file_entry(&self.out.join(&o.path), o.rows)
                .map(|now| now.sha256 == o.sha256)
                .unwrap_or(false)
        })
    }

    fn save_state(&self) -> Result<(), PipelineError> {
        let json = serde_json::to_vec_pretty(&self.state).unwrap_or_default();
        crate::table::write_text(self.out.join(STATE_FILE), &String::from_utf8_lossy(&json))?;
        Ok(())
    }

    /// Write `manifest.json` and return the stage reports of this run.
    pub fn finish(self) -> Result<Vec<StageReport>, PipelineError> {
        let manifest = serde_json::json!({
            "tool": { "name": env!("CARGO_PKG_NAME"), "version": env!("CARGO_PKG_VERSION"), "build_id": env!("FSM_BUILD_ID") },
            "pipeline_file": self.source.display().to_string(),
            "started_unix_s": self.started,
            "finished_unix_s": unix_now(),
            "settings": self.pipeline_json,
            "stages": self.reports,
        });
        let text = serde_json::to_string_pretty(&manifest).unwrap_or_default();
        crate::table::write_text(self.out.join(MANIFEST_FILE), &text)?;
        Ok(self.reports)
    }
}

fn unix_now() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0)
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// Hash a file's content.
pub fn file_entry(path: &Path, rows: Option<usize>) -> Result<FileEntry, PipelineError> {
    let bytes = std::fs::read(path).map_err(|source| PipelineError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    Ok(FileEntry {
        path: path.display().to_string(),
        sha256: hex(&Sha256::digest(&bytes)),
        bytes: bytes.len() as u64,
        rows,
    })
}
