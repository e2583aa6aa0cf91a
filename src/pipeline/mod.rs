//! Runs a pipeline file's stages in dependency order, each through [`runner::Run::stage`], which
//! skips a stage whose inputs and settings hash the same as last time, writes outputs atomically,
//! shows a progress bar, and records the run in `manifest.json`.

pub mod calibration;
pub(crate) mod commit;
pub(crate) mod convergence;
pub(crate) mod error;
pub mod export;
pub(crate) mod lock;
pub mod optimise;
pub(crate) mod outputs;
pub(crate) mod runner;
pub mod scenarios;
pub mod settings;
pub(crate) mod shared_cache;
pub mod uncertainty;
pub(crate) mod whatif;

pub use crate::years::Years;
pub use error::PipelineError;
pub use runner::{Output, Run, RunOptions, StageReport};
pub use settings::{Pipeline, SettingsError};

use polars::prelude::DataFrame;
use std::path::{Path, PathBuf};

use crate::cds;
use crate::layout;
use crate::stats;
use crate::table::read_parquet;

/// Make sure the raw folder exists, writing the synthetic sample if the pipeline asks for it.
pub(crate) fn prepare_raw(p: &Pipeline) -> Result<(), PipelineError> {
    let raw = p.raw_dir();
    if !raw.exists() && p.input.synthesize_if_missing {
        eprintln!(
            "note: {} does not exist; writing the synthetic sample there (`fsm synth`)",
            raw.display()
        );
        synthesize_whole(&raw, p)?;
    }
    if raw.exists() && !raw.is_dir() {
        return Err(PipelineError::RawNotAFolder(raw));
    }
    if !raw.is_dir() {
        return Err(PipelineError::MissingRaw(raw));
    }
    Ok(())
}

/// Write the sample into a temporary sibling and rename it into place, so that two runs
/// starting at once never read a half-written sample (the second one's rename loses, and its
/// identical copy is removed).
fn synthesize_whole(raw: &Path, p: &Pipeline) -> Result<(), PipelineError> {
    let name = raw
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "sample".into());
    let tmp = raw.with_file_name(format!(".{name}.{}.partial", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    cds::synthesize_sample(&tmp, p.years.as_slice(), &cds::SynthSettings::default())?;
    if let Err(source) = std::fs::rename(&tmp, raw) {
        let _ = std::fs::remove_dir_all(&tmp);
        if !raw.is_dir() {
            return Err(PipelineError::Io {
                path: raw.to_path_buf(),
                source,
            });
        }
    }
    Ok(())
}

/// The ingest stage alone.
pub fn run_ingest(run: &mut Run, p: &Pipeline) -> Result<StageReport, PipelineError> {
    let raw = p.raw_dir();
    let years = p.years.as_slice();
    let mut inputs = cds::input_files(&raw, years)?;
    let mut subset = p.subset.clone();
    if let Some(f) = subset.sas_missing_file.as_mut() {
        *f = p.resolve(f);
        inputs.push(f.clone());
    }
    let options = cds::IngestOptions {
        allow_empty_years: p.input.allow_empty_years.clone(),
        ..cds::IngestOptions::default()
    };
    let fingerprint = (&subset, p.years.to_string(), &options.allow_empty_years);
    run.stage("ingest", &inputs, &fingerprint, |bar| {
        let t = cds::ingest_with(&raw, years, &subset, &options, bar)?;
        Ok(vec![
            (layout::OCCUPANTS.into(), Output::Table(t.occupants)),
            (layout::LEDGER.into(), Output::Table(t.ledger)),
            (layout::QUARANTINE.into(), Output::Table(t.quarantine)),
        ])
    })
}

/// Where the harm stage reads its tables.
#[derive(Debug, Clone)]
pub(crate) struct HarmInputs {
    pub case_weights: PathBuf,
    pub harm_vectors: PathBuf,
    pub field_mais: PathBuf,
    pub field_dose: PathBuf,
    pub case_bands: PathBuf,
}

/// The tables, read.
pub(crate) struct HarmInputTables {
    pub(crate) case_weights: DataFrame,
    pub(crate) harm_vectors: DataFrame,
    pub(crate) field_mais: DataFrame,
    pub(crate) field_dose: DataFrame,
    pub(crate) case_bands: DataFrame,
}

impl HarmInputTables {
    /// The harm stage's view, with the field calibration table.
    pub(crate) fn inputs<'a>(
        &'a self,
        calibration: &'a crate::field_fit::FieldCalibration,
    ) -> crate::harm::HarmInputs<'a> {
        crate::harm::HarmInputs {
            case_weights: &self.case_weights,
            harm_vectors: &self.harm_vectors,
            field_mais: &self.field_mais,
            field_dose: &self.field_dose,
            case_bands: &self.case_bands,
            calibration,
        }
    }
}

impl HarmInputs {
    pub(crate) fn paths(&self) -> Vec<PathBuf> {
        vec![
            self.case_weights.clone(),
            self.harm_vectors.clone(),
            self.field_mais.clone(),
            self.field_dose.clone(),
            self.case_bands.clone(),
        ]
    }
    pub(crate) fn read(&self) -> Result<HarmInputTables, crate::table::TableError> {
        Ok(HarmInputTables {
            case_weights: read_parquet(&self.case_weights)?,
            harm_vectors: read_parquet(&self.harm_vectors)?,
            field_mais: read_parquet(&self.field_mais)?,
            field_dose: read_parquet(&self.field_dose)?,
            case_bands: read_parquet(&self.case_bands)?,
        })
    }
}

/// The harm stage's inputs in one output folder.
pub(crate) fn harm_inputs_in(dir: &Path) -> HarmInputs {
    HarmInputs {
        case_weights: dir.join(layout::CASE_WEIGHTS),
        harm_vectors: dir.join(layout::HARM_VECTORS),
        field_mais: dir.join(layout::FIELD_MAIS),
        field_dose: dir.join(layout::FIELD_DOSE),
        case_bands: dir.join(layout::CASE_BANDS),
    }
}

/// The field calibration table of a pipeline (`[harm] field_calibration`, else the embedded
/// one), checked against its `[validation]` settings: fitted on the pipeline's fit years and
/// dose-response bands. The file, when there is one, is returned for the stage fingerprint.
pub(crate) fn field_calibration(
    p: &Pipeline,
) -> Result<(crate::field_fit::FieldCalibration, Option<PathBuf>), PipelineError> {
    let path = p.harm.field_calibration.as_ref().map(|f| p.resolve(f));
    let t = crate::field_fit::FieldCalibration::load_or_embedded(path.as_deref())
        .map_err(PipelineError::stage_fn("harm"))?;
    let name = path
        .as_ref()
        .map_or(crate::field_fit::EMBEDDED_PATH.to_string(), |p| {
            p.display().to_string()
        });
    let bad = |message: String| PipelineError::Stage {
        stage: "harm".into(),
        message: format!("{name}: {message}"),
    };
    if let Some(fy) = &p.validation.fit_years {
        if *fy != t.fit_years {
            return Err(bad(format!(
                "fitted on the accident years {}, but the pipeline's [validation] fit_years are {fy} \
                 (rerun `fsm calibrate`, or set fit_years to the table's)",
                t.fit_years
            )));
        }
    }
    let invalid = |source| {
        let e = crate::field_fit::FieldFitError::Invalid {
            path: name.clone(),
            source,
        };
        PipelineError::in_stage("harm", e)
    };
    t.death
        .check_bands(&p.validation.bands())
        .map_err(invalid)?;
    if let Some(r) = &t.other_regions {
        r.check_bands(&p.validation.bands()).map_err(invalid)?;
    }
    Ok((t, path))
}

/// The severity scale of the crashes without a field delta-V that the stats stage applies:
/// the calibration's fitted scale under `[stats] unknown_delta_v = "field_scaled"`, else 1.
pub(crate) fn unknown_delta_v_scale(p: &Pipeline, cal: &crate::field_fit::FieldCalibration) -> f64 {
    match (p.stats.unknown_delta_v, &cal.unknown_delta_v) {
        (stats::UnknownDeltaVUse::FieldScaled, Some(u)) => u.scale,
        _ => 1.0,
    }
}

/// The harm stage: harm, validation, dose-response and the fleet-mix sweep from the run's case
/// weights, harm vectors and field tables.
pub fn run_harm(run: &mut Run, p: &Pipeline) -> Result<StageReport, PipelineError> {
    let inputs = harm_inputs_in(run.out_dir());
    let (calibration, cal_file) = field_calibration(p)?;
    let (weights, weights_file) = outputs::harm_weights(p)?;
    let mut files_in = inputs.paths();
    let ratio_file = run.out_dir().join(layout::FIELD_BELT_RATIO);
    files_in.push(ratio_file.clone());
    files_in.extend(cal_file);
    files_in.extend(weights_file);
    let settings = (p.harm.stage_fingerprint(), &p.name, &weights);
    run.stage("harm", &files_in, &settings, |bar| {
        let t = inputs.read()?;
        let field_ratio = read_parquet(&ratio_file)?;
        let mut h = crate::harm::run(&p.harm, &t.inputs(&calibration))
            .map_err(PipelineError::stage_fn("harm"))?;
        // The stats stage applied the severity scale of the crashes without a delta-V: list it
        // with the parameters the harm stage applied.
        if unknown_delta_v_scale(p, &calibration) != 1.0 {
            h.field_terms = calibration
                .parameters(!p.harm.simulated_regions_only, true)
                .map_err(PipelineError::stage_fn("harm"))?;
        }
        let ratios = crate::harm::dose::belt_ratios(&h.dose_response, &field_ratio)
            .map_err(PipelineError::stage_fn("harm"))?;
        bar.inc(1);
        let mut out = outputs::harm_outputs("harm", h, &p.name, &weights, "")?;
        out.push((
            layout::BELT_RATIO.into(),
            Output::Table(
                crate::harm::outputs::with_scenario(ratios, &p.name)
                    .map_err(PipelineError::stage_fn("harm"))?,
            ),
        ));
        Ok(out)
    })
}

/// What the statistics stage reads in one output folder, and how: its settings, input files,
/// the accident years that have data, the vehicle stage's impact speeds and the severity scale
/// of crashes without a delta-V. The stats stage and the uncertainty stage's replicates share it.
pub(crate) struct StatsJob {
    pub(crate) settings: stats::StatsSettings,
    pub(crate) occupants: PathBuf,
    /// `pulse_features.parquet`, when the stage reads it.
    pub(crate) pulses: Option<PathBuf>,
    /// Every input file (for the stage fingerprint).
    pub(crate) files_in: Vec<PathBuf>,
    pub(crate) data_years: Years,
    pub(crate) speeds: stats::speed::Speeds,
    pub(crate) unknown_scale: f64,
    /// Said when some of the run's years have no in-scope occupant.
    pub(crate) note: Option<String>,
}

impl StatsJob {
    /// The job of pipeline `p` in the output folder `dir`.
    pub(crate) fn new(dir: &Path, p: &Pipeline) -> Result<StatsJob, PipelineError> {
        let occupants = dir.join(layout::OCCUPANTS);
        let pulses = dir.join(layout::PULSE_FEATURES);
        let settings = stats_settings(p);
        let (calibration, cal_file) = field_calibration(p)?;
        let unknown_scale = unknown_delta_v_scale(p, &calibration);
        let mut files_in = vec![occupants.clone()];
        files_in.extend(cal_file);
        let use_pulses =
            pulses.is_file() && settings.delta_v_source != stats::DeltaVSource::Momentum;
        if use_pulses {
            files_in.push(pulses.clone());
        }
        files_in.extend(
            [
                &settings.standin_file,
                &settings.dvest_bands_file,
                &settings.dummies_file,
                &settings.corrections_file,
            ]
            .into_iter()
            .flatten()
            .cloned(),
        );
        // Annual figures average over the years that have in-scope occupants: all of them,
        // unless `input.allow_empty_years` let some be empty (then the run says so).
        let with_data = years_with_data(&occupants)?;
        let n_years = with_data.len();
        if n_years == 0 {
            return Err(PipelineError::Stage {
                stage: "stats".into(),
                message: format!(
                    "{}: no accident year of {} has an in-scope occupant: nothing to estimate",
                    occupants.display(),
                    p.years
                ),
            });
        }
        let note = (n_years < p.years.len()).then(|| {
            let empty: Vec<String> = p
                .years
                .as_slice()
                .iter()
                .filter(|y| !with_data.contains(y))
                .map(u16::to_string)
                .collect();
            format!(
                "annual figures are averaged over {n_years} of the run's {} accident years, those \
                 with in-scope occupants ({}); {} had none (allowed by `input.allow_empty_years`)",
                p.years.len(),
                Years::new(with_data.clone())
                    .map(|y| y.to_string())
                    .unwrap_or_else(|_| "none".into()),
                empty.join(", ")
            )
        });
        let data_years = Years::new(with_data.clone()).map_err(PipelineError::stage_fn("stats"))?;
        let speeds = stats::speed::Speeds {
            single: p.vehicle.barrier_speeds_kph.clone(),
            headon: p.vehicle.headon_speeds_kph.clone(),
        };
        Ok(StatsJob {
            settings,
            occupants,
            pulses: use_pulses.then_some(pulses),
            files_in,
            data_years,
            speeds,
            unknown_scale,
            note,
        })
    }

    /// The input tables, read.
    fn read(&self) -> Result<(DataFrame, Option<DataFrame>), PipelineError> {
        let occ = crate::table::read_parquet(&self.occupants)?;
        let pf = match &self.pulses {
            Some(p) => Some(crate::table::read_parquet(p)?),
            None => None,
        };
        Ok((occ, pf))
    }

    /// The stage's view of the tables `occ` and `pf` read by [`StatsJob::read`].
    fn inputs<'a>(
        &'a self,
        p: &'a Pipeline,
        (occ, pf): &'a (DataFrame, Option<DataFrame>),
    ) -> stats::StatsInputs<'a> {
        stats::StatsInputs {
            occupants: occ,
            pulse_features: pf.as_ref(),
            years: &self.data_years,
            validation: &p.validation,
            impact_speeds: &self.speeds,
            unknown_delta_v_scale: self.unknown_scale,
        }
    }

    /// The statistics stage prepared for re-estimation (the uncertainty stage's replicates).
    pub(crate) fn prepare(&self, p: &Pipeline) -> Result<stats::Prepared, PipelineError> {
        let tables = self.read()?;
        stats::Prepared::new(&self.settings, &p.grid, &self.inputs(p, &tables))
            .map_err(PipelineError::stage_fn("uncertainty"))
    }
}

/// The statistics stage's inputs in an output folder (its occupants and pulse features), read
/// once: [`StatsStageInputs::tables`] computes the stage's tables from them, neither reading
/// nor writing — the stage's own work, which the `stats_stage` bench times.
pub struct StatsStageInputs {
    job: StatsJob,
    tables: (DataFrame, Option<DataFrame>),
}

impl StatsStageInputs {
    /// Read the inputs of pipeline `p`'s statistics stage in the output folder `dir`.
    pub fn read(dir: &Path, p: &Pipeline) -> Result<StatsStageInputs, PipelineError> {
        let job = StatsJob::new(dir, p)?;
        let tables = job.read()?;
        Ok(StatsStageInputs { job, tables })
    }

    /// The stage's tables for pipeline `p` (the one the inputs were read for).
    pub fn tables(&self, p: &Pipeline) -> Result<stats::StatsTables, PipelineError> {
        stats::run(
            &self.job.settings,
            &p.grid,
            &self.job.inputs(p, &self.tables),
            &indicatif::ProgressBar::hidden(),
        )
        .map_err(PipelineError::stage_fn("stats"))
    }
}

/// The statistics stage: `occupants.parquet` (and `pulse_features.parquet` when the run has it)
/// → `cpt`, `pdf_fits`, `case_weights`, `field_mais` and one SVG per fit group.
pub fn run_stats(run: &mut Run, p: &Pipeline) -> Result<StageReport, PipelineError> {
    let job = StatsJob::new(run.out_dir(), p)?;
    let fingerprint = (
        &job.settings,
        &p.grid,
        p.years.to_string(),
        &p.validation,
        (&job.speeds.single, &job.speeds.headon),
        job.unknown_scale,
    );
    let report = run.stage("stats", &job.files_in, &fingerprint, |bar| {
        let tables = job.read()?;
        let t = stats::run(&job.settings, &p.grid, &job.inputs(p, &tables), bar)?;
        let mut out = vec![
            (layout::CPT.into(), Output::Table(t.cpt)),
            (layout::PDF_FITS.into(), Output::Table(t.pdf_fits)),
            (layout::CASE_WEIGHTS.into(), Output::Table(t.case_weights)),
            (layout::FIELD_MAIS.into(), Output::Table(t.field_mais)),
            (layout::FIELD_DOSE.into(), Output::Table(t.field_dose)),
            (layout::CASE_BANDS.into(), Output::Table(t.case_bands)),
            (
                layout::FIELD_BELT_RATIO.into(),
                Output::Table(t.field_belt_ratio),
            ),
            (layout::FIELD_DESIGN.into(), Output::Table(t.field_design)),
        ];
        out.extend(
            t.charts
                .into_iter()
                .map(|(name, svg)| (name, Output::File(svg.into_bytes()))),
        );
        Ok(out)
    })?;
    if let Some(n) = &job.note {
        eprintln!("note: {n}");
        return Ok(run.annotate("stats", vec![n.clone()]));
    }
    Ok(report)
}

/// The pipeline's `[stats]` settings with their table files resolved against the pipeline.
pub(crate) fn stats_settings(p: &Pipeline) -> stats::StatsSettings {
    let mut settings = p.stats.clone();
    for f in [
        &mut settings.standin_file,
        &mut settings.dvest_bands_file,
        &mut settings.dummies_file,
        &mut settings.corrections_file,
    ] {
        if let Some(path) = f.as_mut() {
            *path = p.resolve(path);
        }
    }
    settings
}

/// The accident years present in an `occupants` table.
fn years_with_data(occupants: &Path) -> Result<Vec<u16>, PipelineError> {
    let df = read_parquet(occupants)?;
    let years = crate::table::Columns::new(&df, occupants).i64("year")?;
    let mut out: Vec<u16> = years
        .into_iter()
        .flatten()
        .filter_map(|y| u16::try_from(y).ok())
        .collect();
    out.sort_unstable();
    out.dedup();
    Ok(out)
}

/// The files the report reads that exist in `dir` (its own figures excluded), for caching.
fn report_inputs(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut visit = |d: &Path| {
        if let Ok(rd) = std::fs::read_dir(d) {
            for e in rd.flatten() {
                let name = e.file_name().to_string_lossy().into_owned();
                let keep = (name.ends_with(".parquet")
                    || name.ends_with(".svg")
                    || name == layout::SCENARIO)
                    && !name.starts_with('.')
                    && !name.starts_with("fig");
                if keep && e.path().is_file() {
                    out.push(e.path());
                }
            }
        }
    };
    visit(dir);
    if let Ok(rd) = std::fs::read_dir(dir.join(layout::SCENARIOS_DIR)) {
        let mut subs: Vec<PathBuf> = rd
            .flatten()
            .map(|e| e.path())
            .filter(|p| p.is_dir())
            .collect();
        subs.sort();
        for s in subs {
            visit(&s);
        }
    }
    out.sort();
    out
}

/// The report stage: `report.html`, `report.md`, `summary.json` and the report's SVGs from the
/// run's outputs and its manifest (written first: [`Run::write_manifest_before`]; see
/// [`finish_with_report`]).
pub fn run_report(run: &mut Run, p: &Pipeline) -> Result<StageReport, PipelineError> {
    let ctx = report_context(p);
    let dir = run.out_dir().to_path_buf();
    let settings = (
        (&ctx.title, ctx.synthetic, &ctx.verdict.criteria),
        dir.join(layout::WHATIF_HTML).is_file(),
        run.manifest_view("report"),
    );
    run.stage("report", &report_inputs(&dir), &settings, |_bar| {
        let r = crate::report::build_with(&dir, &ctx).map_err(PipelineError::stage_fn("report"))?;
        Ok(r.files()
            .into_iter()
            .map(|(n, b)| (n, Output::File(b)))
            .collect())
    })
}

/// The last steps of a run: the manifest of its stages, the report (which shows it), and the
/// final manifest with the report; then the run's folder becomes the output folder.
pub(crate) fn finish_with_report(
    mut run: Run,
    p: &Pipeline,
) -> Result<Vec<StageReport>, PipelineError> {
    run.write_manifest_before("report")?;
    run_report(&mut run, p)?;
    run.finish()
}

/// Whether a pipeline reads the synthetic sample (its raw folder carries the marker `fsm synth`
/// writes), so the report and summary can say so.
pub(crate) fn is_synthetic(p: &Pipeline) -> bool {
    p.raw_dir().join(cds::SYNTHETIC_MARKER).is_file()
}

/// The report's heading for a pipeline.
pub(crate) fn report_title(p: &Pipeline) -> String {
    let years = if is_synthetic(p) {
        format!("synthetic sample, {}", p.years)
    } else {
        p.years.to_string()
    };
    if p.description.is_empty() {
        format!("Fleet systems model — {} ({years})", p.name)
    } else {
        format!(
            "Fleet systems model — {}: {} ({years})",
            p.name, p.description
        )
    }
}

/// What the report of a pipeline's run says about it.
pub(crate) fn report_context(p: &Pipeline) -> crate::report::ReportContext {
    crate::report::ReportContext {
        pipeline: p.name.clone(),
        title: report_title(p),
        years: p.years.to_string(),
        synthetic: is_synthetic(p),
        verdict: p.verdict.clone(),
    }
}

/// The vehicle stage: the sweep of simulations (`pulses`, `pulse_features`) and its figures.
pub fn run_vehicle(run: &mut Run, p: &Pipeline) -> Result<StageReport, PipelineError> {
    let v = &p.vehicle;
    let inputs = crate::vehicle::model_files(v, &p.base_dir);
    // by content, as the occupant stage's: the same models, speeds and grid give the same
    // fingerprint from any pipeline file, folder or accident years
    let content = serde_json::json!({ "vehicle": vehicle_content(p), "grid": p.grid });
    let body = |bar: &indicatif::ProgressBar| {
        let t = crate::vehicle::run_sweep(v, &p.grid, &p.base_dir, bar)?;
        let mut out = vec![
            (layout::PULSES.into(), Output::Table(t.pulses)),
            (
                layout::PULSE_FEATURES.into(),
                Output::Table(t.pulse_features),
            ),
        ];
        for (name, svg) in crate::vehicle::figures::pulse_figures(v, &p.base_dir)? {
            out.push((name, Output::File(svg.into_bytes())));
        }
        Ok(out)
    };
    if v.cache {
        run.stage_shared("vehicle", &inputs, &content, body)
    } else {
        run.stage("vehicle", &inputs, &content, body)
    }
}

/// The occupant stage: approximating functions fitted on the surrogate (or test results) and
/// every case's predicted response from `pulse_features`; the plausibility table and a
/// regression-quality summary beside them.
pub fn run_occupant(run: &mut Run, p: &Pipeline) -> Result<StageReport, PipelineError> {
    let o = &p.occupant;
    let features = run.path(layout::PULSE_FEATURES);
    let mut inputs = vec![features.clone()];
    inputs.extend(
        [&o.surrogate, &o.training]
            .into_iter()
            .flatten()
            .map(|f| p.resolve(f)),
    );
    inputs.extend(crate::vehicle::model_files(&p.vehicle, &p.base_dir));
    let content = occupant_content(p);
    let body = |bar: &indicatif::ProgressBar| {
        let pf = crate::table::read_parquet(&features)?;
        let t = crate::occupant::run(o, &p.vehicle, &p.grid, &pf, &p.base_dir, bar)?;
        let summary = crate::occupant::approx::quality_markdown(&t.approx_fits)?;
        let figures = t
            .figures
            .into_iter()
            .map(|(name, svg)| (name, Output::File(svg.into_bytes())));
        Ok(vec![
            (layout::APPROX_FITS.into(), Output::Table(t.approx_fits)),
            (
                layout::OCCUPANT_RESPONSE.into(),
                Output::Table(t.occupant_response),
            ),
            (
                layout::OCCUPANT_CHECKS.into(),
                Output::Table(t.plausibility),
            ),
            (
                layout::APPROX_QUALITY.into(),
                Output::File(summary.into_bytes()),
            ),
        ]
        .into_iter()
        .chain(figures)
        .collect())
    };
    if o.cache {
        run.stage_shared("occupant", &inputs, &content, body)
    } else {
        run.stage("occupant", &inputs, &content, body)
    }
}

/// What the occupant stage's outputs depend on, by value: the settings with every table named
/// by its content's SHA-256 (an embedded table by the embedded bytes), never by its path, so the
/// fingerprint is the same for any pipeline, folder or accident years with the same models,
/// tables, design and grid. (`pulse_features` enters as an input hash; the code through the
/// build id.)
fn occupant_content(p: &Pipeline) -> serde_json::Value {
    let o = &p.occupant;
    let surrogate = o.surrogate.as_ref().map_or_else(
        || content_hash(crate::occupant::params::EMBEDDED.as_bytes()),
        |f| file_hash(&p.resolve(f)),
    );
    serde_json::json!({
        "surrogate": surrogate,
        "training": o.training.as_ref().map(|f| file_hash(&p.resolve(f))),
        "design": o.design,
        "vehicle": vehicle_content(p),
        "grid": p.grid,
    })
}

/// `[vehicle]` by value: the settings with each model file named by its content's SHA-256 (an
/// embedded model by the embedded bytes), and without `cache`, which changes no output.
fn vehicle_content(p: &Pipeline) -> serde_json::Value {
    // a vehicle model absent at its default path is the embedded one (`vehicle::sweep`)
    let model = |f: &Path, embedded: &str| {
        let path = p.resolve(f);
        if path.is_file() {
            file_hash(&path)
        } else {
            content_hash(embedded.as_bytes())
        }
    };
    let mut vehicle = serde_json::to_value(&p.vehicle).unwrap_or(serde_json::Value::Null);
    if let Some(v) = vehicle.as_object_mut() {
        let car = model(&p.vehicle.car_model, crate::vehicle::sweep::CAR_TOML);
        let ltv = model(&p.vehicle.ltv_model, crate::vehicle::sweep::LTV_TOML);
        v.insert("car_model".into(), car.into());
        v.insert("ltv_model".into(), ltv.into());
        v.remove("cache");
    }
    vehicle
}

/// `sha256:<hex>` of some bytes.
fn content_hash(bytes: &[u8]) -> String {
    use sha2::Digest;
    let h = sha2::Sha256::digest(bytes);
    format!(
        "sha256:{}",
        h.iter().map(|b| format!("{b:02x}")).collect::<String>()
    )
}

/// [`content_hash`] of a file; a missing named file fails its stage on the inputs before the
/// fingerprint is used.
fn file_hash(path: &Path) -> String {
    std::fs::read(path).map_or_else(|_| "unreadable".into(), |b| content_hash(&b))
}

/// The occupant stage without refitting: every case predicted from `pulse_features` with the
/// approximating functions already in the run folder (`approx_fits.parquet`). A scenario that
/// changes only a vehicle model uses it with the baseline's functions, as the methodology does,
/// so unchanged vehicles keep exactly their baseline responses.
pub(crate) fn run_occupant_predict(
    run: &mut Run,
    p: &Pipeline,
) -> Result<StageReport, PipelineError> {
    let features = run.path(layout::PULSE_FEATURES);
    let fits = run.path(layout::APPROX_FITS);
    let inputs = vec![features.clone(), fits.clone()];
    run.stage("occupant", &inputs, &("predict", &p.grid), |_bar| {
        let pf = crate::table::read_parquet(&features)?;
        let table = crate::table::read_parquet(&fits)?;
        let fns = crate::occupant::ApproxFunctions::from_table(&table, &fits)?;
        let response = crate::occupant::predict_cases(&fns, &p.grid, &pf)?;
        Ok(vec![(
            layout::OCCUPANT_RESPONSE.into(),
            Output::Table(response),
        )])
    })
}

/// The injury stage: `occupant_response` → `harm_vectors`.
pub fn run_injury(run: &mut Run, p: &Pipeline) -> Result<StageReport, PipelineError> {
    let settings = p.injury.resolved(&p.base_dir);
    let response = run.path(layout::OCCUPANT_RESPONSE);
    let mut inputs = vec![response.clone()];
    inputs.extend(settings.table_files());
    run.stage("injury", &inputs, &settings, |_bar| {
        let df = crate::table::read_parquet(&response)?;
        let model = crate::injury::HarmModel::load(&settings)?;
        let hv = crate::injury::vectors::harm_vectors(&model, &df)?;
        let mut out = vec![(layout::HARM_VECTORS.into(), Output::Table(hv))];
        for (name, svg) in crate::injury::figures::risk_figures(&model)? {
            out.push((name, Output::File(svg.into_bytes())));
        }
        Ok(out)
    })
}

/// The statistics side of a run (ingest → stats), for scenarios that change it.
fn statistics_stages(run: &mut Run, p: &Pipeline) -> Result<Vec<StageReport>, PipelineError> {
    prepare_raw(p)?;
    Ok(vec![run_ingest(run, p)?, run_stats(run, p)?])
}

/// The physics side of a run (vehicle → occupant → injury), for scenarios that change it.
fn physics_stages(run: &mut Run, p: &Pipeline) -> Result<Vec<StageReport>, PipelineError> {
    Ok(vec![
        run_vehicle(run, p)?,
        run_occupant(run, p)?,
        run_injury(run, p)?,
    ])
}

/// The physics side with the approximating functions already in the scenario folder.
fn physics_stages_same_fits(
    run: &mut Run,
    p: &Pipeline,
) -> Result<Vec<StageReport>, PipelineError> {
    Ok(vec![
        run_vehicle(run, p)?,
        run_occupant_predict(run, p)?,
        run_injury(run, p)?,
    ])
}

/// Every stage that exists, in order: ingest, vehicle, stats, harm, the scenarios, the report.
pub(crate) fn run_all(p: &Pipeline, opts: RunOptions) -> Result<Vec<StageReport>, PipelineError> {
    // The output folder first: a bad --out fails before anything is written.
    let mut run = Run::open(p, opts)?;
    prepare_raw(p)?;
    run_ingest(&mut run, p)?;
    run_vehicle(&mut run, p)?;
    run_stats(&mut run, p)?;
    run_occupant(&mut run, p)?;
    run_injury(&mut run, p)?;
    run_harm(&mut run, p)?;
    let upstream = scenarios::Upstream {
        statistics: &statistics_stages,
        physics: &physics_stages,
        physics_same_fits: &physics_stages_same_fits,
    };
    let scenario_reports = scenarios::run_scenarios(&mut run, p, opts, &upstream)?;
    uncertainty::run_uncertainty(&mut run, p)?;
    whatif::run_whatif(&mut run, p)?;
    // Once exported as CSV, the copies follow the tables.
    if run.recorded("export") {
        export::run_export(&mut run)?;
    }
    // Every stage ran: outputs of stages no longer in the pipeline go (the report's own are
    // replaced by the report stage).
    run.prune(&["report"])?;
    // The run's own stages, then the scenario stages that ran in scenario folders.
    let mut reports = finish_with_report(run, p)?;
    for r in scenario_reports {
        if !reports.iter().any(|a| a.stage == r.stage) {
            reports.push(r);
        }
    }
    Ok(reports)
}
