//! Stage execution: content-hash caching, atomic outputs, progress bars and the run manifest.
//!
//! A run opened with [`Run::open`] holds its output folder's [run lock](super::lock) and writes
//! into a staging folder that replaces the output folder when the run finishes
//! ([`super::commit`]): the folder always holds one whole run. [`Run::open_in`] writes straight
//! into a folder (a scenario's folder inside a run, or a caller that manages its own).
//!
//! The manifest (`manifest.json`) describes the folder as it is: each stage's outputs with their
//! hashes, and for a reused stage the time and duration of the run that produced them.

use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use polars::prelude::DataFrame;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use super::commit::Transaction;
use super::error::PipelineError;
use super::lock::{now_iso, unix_now, Wait};
use super::settings::Pipeline;
use crate::layout;
use crate::table::OutputSet;

/// What a stage produces: a table (written as Parquet) or a file (SVG, HTML, JSON…).
pub enum Output {
    Table(DataFrame),
    File(Vec<u8>),
}

#[derive(Debug, Clone, Copy, Default)]
pub struct RunOptions {
    /// Rerun every stage even when its inputs are unchanged.
    pub(crate) force: bool,
    /// Draw progress bars (on a terminal).
    pub(crate) progress: bool,
    /// Fail at once, instead of waiting, when another run holds the output folder's lock.
    pub(crate) no_wait: bool,
    /// Print a line on stderr as each stage ends (ran, reused or failed).
    pub(crate) stage_lines: bool,
}

/// One stage's entry in the manifest.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct StageReport {
    pub stage: String,
    /// "ran", "cached" (reused: inputs and settings unchanged) or "kept" (not part of this
    /// command; outputs from an earlier run).
    pub status: String,
    /// Seconds the stage took in the run that produced its outputs.
    pub seconds: f64,
    /// When that run started (ISO 8601 UTC).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(crate) produced_at: Option<String>,
    pub(crate) fingerprint: String,
    pub inputs: Vec<FileEntry>,
    pub outputs: Vec<FileEntry>,
    /// What the stage wants a reader of its outputs to know (e.g. years without data).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub notes: Vec<String>,
    /// A kept stage whose inputs have changed since it ran (its outputs may be out of date).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub(crate) stale: bool,
    /// The shared cache entry the outputs were copied from ([`super::shared_cache`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cache: Option<String>,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct FileEntry {
    pub path: String,
    pub(crate) sha256: String,
    pub(crate) bytes: u64,
    /// Row count, for tables.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub(crate) rows: Option<usize>,
}

/// Cache state kept in the output folder between runs.
#[derive(Debug, Default, Serialize, Deserialize)]
struct State {
    stages: BTreeMap<String, StageReport>,
}

/// A run in progress over one output folder.
pub struct Run {
    /// Where the stages write: the staging folder of `tx`, or the folder itself.
    out: PathBuf,
    /// The top folder of the run (the staging folder, or `out`): input paths inside it are
    /// recorded relative to it, so the staging folder's name never reaches the manifest.
    root: PathBuf,
    tx: Option<Transaction>,
    opts: RunOptions,
    state: State,
    reports: Vec<StageReport>,
    bars: MultiProgress,
    /// Prefix of this run's stage names in stage lines (a scenario's folder: `<name> `).
    label: String,
    pipeline_json: serde_json::Value,
    pipeline_files: Vec<FileEntry>,
    source: PathBuf,
    started: u64,
    started_iso: String,
    /// The shared cache folder of [`Run::stage_shared`] (none: every stage runs here).
    cache_root: Option<PathBuf>,
}

impl Run {
    /// Open a run over the pipeline's output folder: take its lock (waiting for, or with
    /// `no_wait` failing on, another run), recover from an interrupted one and stage.
    pub fn open(p: &Pipeline, opts: RunOptions) -> Result<Self, PipelineError> {
        let wait = if opts.no_wait {
            Wait::NoWait
        } else {
            Wait::Wait
        };
        let tx = Transaction::begin(&p.output_dir(), wait)?;
        let out = tx.staging().to_path_buf();
        let mut run = Self::with(p, out.clone(), out, Some(tx), opts)?;
        run.cache_root = super::shared_cache::root_for(&p.output_dir());
        Ok(run)
    }

    /// A run writing straight into `out` (no lock, no staging): a scenario's folder inside a
    /// run, or a folder the caller manages.
    pub fn open_in(p: &Pipeline, out: PathBuf, opts: RunOptions) -> Result<Self, PipelineError> {
        let out = super::commit::output_path(&out)?;
        std::fs::create_dir_all(&out).map_err(|source| PipelineError::Io {
            path: out.clone(),
            source,
        })?;
        let mut run = Self::with(p, out.clone(), out.clone(), None, opts)?;
        run.cache_root = super::shared_cache::root_for(&out);
        Ok(run)
    }

    /// A run of pipeline `p` in the folder `rel` inside this run's folder (a scenario's own
    /// stages): it writes straight there and lands with this run.
    pub(crate) fn sub_run(
        &self,
        p: &Pipeline,
        rel: &str,
        opts: RunOptions,
    ) -> Result<Run, PipelineError> {
        let out = self.out.join(rel);
        std::fs::create_dir_all(&out).map_err(|source| PipelineError::Io {
            path: out.clone(),
            source,
        })?;
        let mut run = Self::with(p, out, self.root.clone(), None, opts)?;
        run.cache_root = self.cache_root.clone();
        run.label = rel
            .rsplit('/')
            .next()
            .map_or(String::new(), |n| format!("{n} "));
        Ok(run)
    }

    /// Remove what a [`Run::sub_run`] in `rel` left from an earlier run (its outputs, the copies
    /// it read there, its manifest and state), when this run has no stages there any more.
    pub(crate) fn remove_sub_run(&self, rel: &str) -> Result<(), PipelineError> {
        let dir = self.out.join(rel);
        let Some(state) = std::fs::read(dir.join(layout::STATE))
            .ok()
            .and_then(|b| serde_json::from_slice::<State>(&b).ok())
        else {
            return Ok(());
        };
        let mut doomed: Vec<PathBuf> = vec![dir.join(layout::STATE), dir.join(layout::MANIFEST)];
        for s in state.stages.values() {
            doomed.extend(s.outputs.iter().map(|o| dir.join(&o.path)));
            doomed.extend(
                s.inputs
                    .iter()
                    .filter(|i| Path::new(&i.path).starts_with(rel))
                    .map(|i| self.root.join(&i.path)),
            );
        }
        for p in doomed {
            match std::fs::remove_file(&p) {
                Ok(()) => {}
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                Err(source) => return Err(PipelineError::Io { path: p, source }),
            }
        }
        Ok(())
    }

    fn with(
        p: &Pipeline,
        out: PathBuf,
        root: PathBuf,
        tx: Option<Transaction>,
        opts: RunOptions,
    ) -> Result<Self, PipelineError> {
        let state = std::fs::read(out.join(layout::STATE))
            .ok()
            .and_then(|b| serde_json::from_slice(&b).ok())
            .unwrap_or_default();
        let bars = MultiProgress::with_draw_target(if opts.progress {
            ProgressDrawTarget::stderr()
        } else {
            ProgressDrawTarget::hidden()
        });
        let pipeline_files = p
            .files()
            .iter()
            .filter_map(|f| file_entry(f, None).ok())
            .collect();
        Ok(Run {
            out,
            root,
            tx,
            opts,
            state,
            reports: Vec::new(),
            bars,
            label: String::new(),
            pipeline_json: serde_json::to_value(p).unwrap_or(serde_json::Value::Null),
            pipeline_files,
            source: p.source.clone(),
            started: unix_now(),
            started_iso: now_iso(),
            cache_root: None,
        })
    }

    /// Whether the folder's state records stage `name` from an earlier run.
    pub(crate) fn recorded(&self, name: &str) -> bool {
        self.state.stages.contains_key(name)
    }

    /// Where this run's stages write (the staging folder until the run finishes).
    pub fn out_dir(&self) -> &Path {
        &self.out
    }

    /// Path of an output of this run.
    pub(crate) fn path(&self, name: &str) -> PathBuf {
        self.out.join(name)
    }

    /// Run (or reuse) one stage. `inputs` are the files it reads, `settings` everything else it
    /// depends on; `body` computes its outputs, named relative to the output folder. Outputs the
    /// stage wrote last time and no longer writes are removed.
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
        self.stage_in(name, inputs, settings, false, body)
    }

    /// [`Run::stage`] through the shared cache ([`super::shared_cache`]): when this folder has
    /// no outputs of the fingerprint, an entry with it is copied in (status `cached`, the entry
    /// named in `cache` and a note); a stage that runs stores its outputs there. The fingerprint
    /// must then depend on content only — `settings` holds no path, `inputs` are hashed by
    /// content — as it never names the folder.
    pub(crate) fn stage_shared<S, F>(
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
        self.stage_in(name, inputs, settings, true, body)
    }

    fn stage_in<S, F>(
        &mut self,
        name: &str,
        inputs: &[PathBuf],
        settings: &S,
        shared: bool,
        body: F,
    ) -> Result<StageReport, PipelineError>
    where
        S: Serialize + ?Sized,
        F: FnOnce(&ProgressBar) -> Result<Vec<(String, Output)>, PipelineError>,
    {
        let t0 = Instant::now();
        // hashed in parallel: the ingest's raw tables are tens of MB
        let inputs: Vec<FileEntry> = inputs
            .par_iter()
            .map(|p| {
                let mut e = file_entry(p, None)?;
                e.path = self.relative(p);
                Ok(e)
            })
            .collect::<Result<_, PipelineError>>()?;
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

        let previous = self.state.stages.get(name).cloned();
        if !self.opts.force {
            if let Some(prev) = &previous {
                if prev.fingerprint == fingerprint && self.outputs_intact(prev) {
                    // Reused: the producing run's time and duration stay.
                    let mut r = prev.clone();
                    r.status = "cached".into();
                    r.inputs = inputs;
                    self.stage_line(&r);
                    self.reports.push(r.clone());
                    return Ok(r);
                }
            }
        }
        let entry_dir = self
            .cache_root
            .as_ref()
            .filter(|_| shared)
            .map(|r| r.join(name).join(&fingerprint));
        let mut notes = Vec::new();
        if let Some(dir) = entry_dir.as_ref().filter(|_| !self.opts.force) {
            match super::shared_cache::lookup(dir, name, &fingerprint) {
                super::shared_cache::Lookup::Hit(entry, files) => {
                    let mut set = OutputSet::new();
                    for (rel, bytes) in &files {
                        set.bytes(self.out.join(rel), bytes)?;
                    }
                    set.commit()?;
                    if let Some(prev) = &previous {
                        self.remove_outputs(prev, &entry.outputs)?;
                    }
                    let shown = dir.display().to_string();
                    let report = StageReport {
                        stage: name.to_string(),
                        status: "cached".into(),
                        seconds: entry.seconds,
                        produced_at: entry.produced_at.clone(),
                        notes: vec![format!(
                            "reused from cache {shown} (fingerprint {fingerprint}; trained {} in {:.2} s)",
                            entry.produced_at.as_deref().unwrap_or("?"),
                            entry.seconds
                        )],
                        fingerprint,
                        inputs,
                        outputs: entry.outputs,
                        stale: false,
                        cache: Some(shown),
                    };
                    self.stage_line(&report);
                    self.state.stages.insert(name.to_string(), report.clone());
                    self.save_state()?;
                    self.reports.push(report.clone());
                    return Ok(report);
                }
                super::shared_cache::Lookup::Miss => {}
                super::shared_cache::Lookup::Bad(why) => {
                    let n = format!(
                        "cache entry {} ignored ({why}); the stage ran and replaced it",
                        dir.display()
                    );
                    if self.opts.stage_lines {
                        self.print(format!("notice: {n}"));
                    }
                    notes.push(n);
                }
            }
        }

        let bar = ProgressBar::hidden();
        bar.set_style(
            ProgressStyle::with_template(
                "{prefix:>22} {spinner} [{elapsed_precise}] {wide_bar} {pos}/{len} {msg}",
            )
            .unwrap_or_else(|_| ProgressStyle::default_spinner()),
        );
        bar.set_prefix(format!("{}{name}", self.label));
        let shown = self
            .opts
            .progress
            .then(|| DelayedBar::start(&self.bars, &bar));
        let produced = match body(&bar) {
            Ok(p) => p,
            Err(e) => {
                drop(shown);
                self.failed_line(name, t0.elapsed().as_secs_f64());
                return Err(e);
            }
        };
        drop(shown);
        let mut set = OutputSet::new();
        let mut rows = Vec::new();
        for (rel, output) in produced {
            let path = self.out.join(&rel);
            match output {
                Output::Table(df) => {
                    // written as the data dictionary documents it, with its descriptions
                    let mut df = crate::dictionary::conform(&rel, df)?;
                    rows.push((rel.clone(), Some(df.height())));
                    let meta = crate::dictionary::metadata(&rel, &df);
                    set.parquet_with_metadata(&path, &mut df, meta)?;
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
        if let Some(prev) = &previous {
            self.remove_outputs(prev, &outputs)?;
        }
        let report = StageReport {
            stage: name.to_string(),
            status: "ran".into(),
            seconds: microseconds(t0.elapsed().as_secs_f64()),
            produced_at: Some(self.started_iso.clone()),
            fingerprint,
            inputs,
            outputs,
            notes,
            stale: false,
            cache: None,
        };
        if let Some(dir) = &entry_dir {
            let entry = super::shared_cache::Entry {
                stage: report.stage.clone(),
                fingerprint: report.fingerprint.clone(),
                produced_at: report.produced_at.clone(),
                seconds: report.seconds,
                outputs: report.outputs.clone(),
            };
            // A cache that cannot be written costs the next run its reuse, not this run.
            if let Err(e) = super::shared_cache::store(dir, &entry, &self.out) {
                if self.opts.stage_lines {
                    self.print(format!("notice: the shared cache was not written: {e}"));
                }
            }
        }
        self.stage_line(&report);
        self.state.stages.insert(name.to_string(), report.clone());
        self.save_state()?;
        self.reports.push(report.clone());
        Ok(report)
    }

    /// The line of a stage that ran or was reused: name, status, seconds, what it wrote.
    fn stage_line(&self, r: &StageReport) {
        if self.opts.stage_lines {
            let mut named = r.clone();
            named.stage = format!("{}{}", self.label, r.stage);
            self.print(stage_line(&named));
        }
    }

    fn failed_line(&self, name: &str, seconds: f64) {
        if self.opts.stage_lines {
            self.print(format!(
                "{:>22}  FAILED {seconds:>7.2} s",
                format!("{}{name}", self.label)
            ));
        }
    }

    /// A line on stderr above any progress bar.
    fn print(&self, line: String) {
        if self.opts.progress && self.bars.println(&line).is_ok() {
            return;
        }
        eprintln!("{line}");
    }

    /// Set the notes of a stage this run ran or reused (kept with its cached outputs).
    pub(crate) fn annotate(&mut self, stage: &str, notes: Vec<String>) -> StageReport {
        if let Some(s) = self.state.stages.get_mut(stage) {
            s.notes = notes.clone();
        }
        let _ = self.save_state();
        let mut last = None;
        for r in self.reports.iter_mut().filter(|r| r.stage == stage) {
            r.notes = notes.clone();
            last = Some(r.clone());
        }
        last.unwrap_or_else(|| StageReport {
            stage: stage.to_string(),
            status: "ran".into(),
            seconds: 0.0,
            produced_at: None,
            fingerprint: String::new(),
            inputs: Vec::new(),
            outputs: Vec::new(),
            notes,
            stale: false,
            cache: None,
        })
    }

    /// Remove the outputs of recorded stages this run did not run or reuse (a scenario taken
    /// off the list, say), so the folder holds this run only. A command that runs every stage
    /// calls it; one that runs a few keeps the others (status `kept` in the manifest). Stages
    /// named in `except` are left alone (one still to run, say).
    pub(crate) fn prune(&mut self, except: &[&str]) -> Result<(), PipelineError> {
        let ran: Vec<String> = self.reports.iter().map(|r| r.stage.clone()).collect();
        let gone: Vec<StageReport> = self
            .state
            .stages
            .values()
            .filter(|s| !ran.contains(&s.stage) && !except.contains(&s.stage.as_str()))
            .cloned()
            .collect();
        for s in gone {
            self.remove_outputs(&s, &[])?;
            self.state.stages.remove(&s.stage);
        }
        self.save_state()
    }

    /// Remove the outputs of `prev` that are not in `keep`.
    fn remove_outputs(&self, prev: &StageReport, keep: &[FileEntry]) -> Result<(), PipelineError> {
        for o in &prev.outputs {
            if keep.iter().any(|k| k.path == o.path) {
                continue;
            }
            let p = self.out.join(&o.path);
            match std::fs::remove_file(&p) {
                Ok(()) => {}
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                Err(source) => return Err(PipelineError::Io { path: p, source }),
            }
        }
        Ok(())
    }

    fn outputs_intact(&self, prev: &StageReport) -> bool {
        prev.outputs.iter().all(|o| {
            file_entry(&self.out.join(&o.path), o.rows)
                .map(|now| now.sha256 == o.sha256)
                .unwrap_or(false)
        })
    }

    /// A path for the manifest: relative to the run's top folder when inside it (the staging
    /// folder's name is never recorded), absolute otherwise.
    fn relative(&self, p: &Path) -> String {
        let abs = std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf());
        abs.strip_prefix(&self.root)
            .map(|r| r.display().to_string())
            .unwrap_or_else(|_| abs.display().to_string())
    }

    fn save_state(&self) -> Result<(), PipelineError> {
        let json = serde_json::to_vec_pretty(&self.state).unwrap_or_default();
        crate::table::write_text(
            self.out.join(layout::STATE),
            &String::from_utf8_lossy(&json),
        )?;
        Ok(())
    }

    /// The stages that describe the folder now: this run's, then the recorded stages it did not
    /// run (`kept`, flagged `stale` when an input changed since).
    fn folder_stages(&self, pending: Option<&str>) -> Vec<StageReport> {
        let mut out = self.reports.clone();
        for s in self.state.stages.values() {
            if out.iter().any(|r| r.stage == s.stage) || Some(s.stage.as_str()) == pending {
                continue;
            }
            let mut k = s.clone();
            k.status = "kept".into();
            k.stale = s.inputs.iter().any(|i| {
                let p = if Path::new(&i.path).is_absolute() {
                    PathBuf::from(&i.path)
                } else {
                    self.root.join(&i.path)
                };
                file_entry(&p, None).map_or(true, |now| now.sha256 != i.sha256)
            });
            out.push(k);
        }
        out
    }

    /// The parts of the manifest that the report shows, for the report stage's fingerprint:
    /// nothing that changes between a run and a cached rerun (no status, no clock of this run),
    /// so an unchanged rerun reuses the report and the report never shows an older run.
    /// `pending` is the stage about to run (the report itself), left out.
    pub(crate) fn manifest_view(&self, pending: &str) -> serde_json::Value {
        let stages: Vec<serde_json::Value> = self
            .folder_stages(Some(pending))
            .iter()
            .map(|s| {
                serde_json::json!({
                    "stage": s.stage, "seconds": s.seconds, "produced_at": s.produced_at,
                    "fingerprint": s.fingerprint, "outputs": s.outputs, "notes": s.notes,
                    "stale": s.stale,
                })
            })
            .collect();
        serde_json::json!({
            "tool": tool_json(),
            "pipeline_files": self.pipeline_files,
            "stages": stages,
        })
    }

    /// Write `manifest.json` of the stages so far, leaving out `pending`, a stage about to run
    /// that shows the manifest (the report).
    pub(crate) fn write_manifest_before(&self, pending: &str) -> Result<(), PipelineError> {
        self.write_manifest_of(Some(pending))
    }

    /// Write `manifest.json` of the folder's stages.
    pub(crate) fn write_manifest(&self) -> Result<(), PipelineError> {
        self.write_manifest_of(None)
    }

    fn write_manifest_of(&self, pending: Option<&str>) -> Result<(), PipelineError> {
        let manifest = serde_json::json!({
            "tool": tool_json(),
            "pipeline_file": self.source.display().to_string(),
            "pipeline_sha256": self.pipeline_files.first().map(|f| f.sha256.clone()),
            "pipeline_files": self.pipeline_files,
            "started": self.started_iso,
            "finished": now_iso(),
            "started_unix_s": self.started,
            "finished_unix_s": unix_now(),
            "settings": self.pipeline_json,
            "stages": self.folder_stages(pending),
        });
        let text = serde_json::to_string_pretty(&manifest).unwrap_or_default();
        crate::table::write_text(self.out.join(layout::MANIFEST), &text)?;
        Ok(())
    }

    /// Write `manifest.json`, make the run's folder the output folder (a run opened with
    /// [`Run::open`]) and return the stage reports of this run.
    pub fn finish(self) -> Result<Vec<StageReport>, PipelineError> {
        self.write_manifest()?;
        let Run { tx, reports, .. } = self;
        if let Some(tx) = tx {
            tx.commit()?;
        }
        Ok(reports)
    }
}

/// One stage's line: `    stats  ran    1.03 s  cpt (102 rows), …; 6 files`.
pub(crate) fn stage_line(r: &StageReport) -> String {
    let tables: Vec<String> = r
        .outputs
        .iter()
        .filter_map(|o| {
            let rows = o.rows?;
            let name = o.path.rsplit('/').next().unwrap_or(&o.path);
            Some(format!(
                "{} ({rows} rows)",
                name.trim_end_matches(".parquet")
            ))
        })
        .collect();
    let files = r.outputs.iter().filter(|o| o.rows.is_none()).count();
    let mut what = tables.join(", ");
    if files > 0 {
        if !what.is_empty() {
            what.push_str("; ");
        }
        what.push_str(&format!(
            "{files} file{}",
            if files == 1 { "" } else { "s" }
        ));
    }
    if let Some(c) = &r.cache {
        what.push_str(&format!("; reused from cache {c}"));
    }
    format!(
        "{:>22}  {:<6} {:>7.2} s  {what}",
        r.stage, r.status, r.seconds
    )
}

/// A progress bar that appears only once its stage has run for a second: short stages print
/// their line without a flash of bar. Dropping it clears the bar.
struct DelayedBar {
    done: std::sync::Arc<std::sync::atomic::AtomicBool>,
    thread: Option<std::thread::JoinHandle<bool>>,
    bars: MultiProgress,
    bar: ProgressBar,
}

impl DelayedBar {
    const DELAY: std::time::Duration = std::time::Duration::from_secs(1);

    fn start(bars: &MultiProgress, bar: &ProgressBar) -> Self {
        use std::sync::atomic::Ordering;
        let done = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let (d, m, b) = (done.clone(), bars.clone(), bar.clone());
        let thread = std::thread::spawn(move || {
            let t0 = Instant::now();
            while t0.elapsed() < Self::DELAY {
                if d.load(Ordering::Relaxed) {
                    return false;
                }
                std::thread::sleep(std::time::Duration::from_millis(25));
            }
            if d.load(Ordering::Relaxed) {
                return false;
            }
            let b = m.add(b);
            b.enable_steady_tick(std::time::Duration::from_millis(120));
            true
        });
        DelayedBar {
            done,
            thread: Some(thread),
            bars: bars.clone(),
            bar: bar.clone(),
        }
    }
}

impl Drop for DelayedBar {
    fn drop(&mut self) {
        self.done.store(true, std::sync::atomic::Ordering::Relaxed);
        let shown = self
            .thread
            .take()
            .and_then(|t| t.join().ok())
            .unwrap_or(false);
        if shown {
            self.bar.finish_and_clear();
            self.bars.remove(&self.bar);
        }
    }
}

/// A duration rounded to microseconds: a short decimal, which JSON reads back to the same
/// `f64` (serde_json's parser can be an ulp off on long ones), so a cached stage's recorded
/// time is the same number in every manifest and in the report's fingerprint.
fn microseconds(s: f64) -> f64 {
    (s * 1e6).round() / 1e6
}

fn tool_json() -> serde_json::Value {
    let commit = option_env!("FSM_GIT_COMMIT").filter(|c| !c.is_empty());
    serde_json::json!({
        "name": env!("CARGO_PKG_NAME"),
        "version": env!("CARGO_PKG_VERSION"),
        "build_id": env!("FSM_BUILD_ID"),
        "git_commit": commit,
        "git_dirty": commit.map(|_| option_env!("FSM_GIT_DIRTY") == Some("1")),
    })
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// Hash a file's content.
pub(crate) fn file_entry(path: &Path, rows: Option<usize>) -> Result<FileEntry, PipelineError> {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recorded_durations_survive_json() {
        let mut x = 0.000_123_456_789_f64;
        for _ in 0..2000 {
            let s = microseconds(x);
            let back: f64 = serde_json::from_str(&serde_json::to_string(&s).unwrap()).unwrap();
            assert_eq!(back.to_bits(), s.to_bits(), "{x}");
            x = x * 1.013 + 0.000_7;
        }
    }
}
