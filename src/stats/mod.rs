//! Statistics stage: the statistical model of the crash environment (paper section 2, eq. 3).
//!
//! From the in-scope occupants it builds weighted conditional probability tables for the
//! discrete factors ([`cpt`]), delta-V and stature PDFs by weighted maximum likelihood
//! ([`mle`], [`fit`], [`stature`]) integrated over the case bins by adaptive Gauss–Kronrod
//! quadrature ([`quadrature`], [`binned`]), the case weights p_i ([`weights`]), and the
//! field MAIS tables with design-based standard errors ([`field`], [`survey`]).

pub(crate) mod binned;
pub(crate) mod charts;
pub(crate) mod cpt;
pub(crate) mod design;
pub(crate) mod dose;
pub(crate) mod family;
pub(crate) mod field;
pub(crate) mod fit;
pub(crate) mod gof;
pub(crate) mod input;
pub(crate) mod mle;
pub(crate) mod quadrature;
pub(crate) mod settings;
pub mod speed;
pub(crate) mod stature;
pub mod survey;
pub(crate) mod weights;

use indicatif::ProgressBar;
use polars::prelude::*;
use rayon::prelude::*;
use std::sync::OnceLock;

pub use dose::ValidationSettings;
pub use settings::{
    Conditioning, DeltaVSource, Factor, Severity, StatsSettings, UnknownDeltaVUse, Var,
};

use crate::chart::ChartError;
use crate::domain::{GridLevels, Label};
use crate::dummy::DummyTable;
use crate::table::TableError;
use crate::years::Years;
use cpt::{CptRow, FactorTable};
use fit::{DvBands, Fitting, GroupFit, WarmStarts};
use input::Occupants;

/// Errors reading one of the stage's data tables (speed bands, stand-in, corrections).
#[derive(Debug, thiserror::Error)]
pub enum DataTableError {
    #[error("{path}: {source}")]
    Read {
        path: std::path::PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: {source}")]
    Toml {
        path: String,
        #[source]
        source: toml::de::Error,
    },
    /// The stand-in's impact speeds, its own or the vehicle stage's, do not fit the grid.
    #[error("{0}")]
    Standin(String),
    /// A table that parses but cannot mean what it says.
    #[error("{path}: {message}")]
    Invalid { path: String, message: String },
}

impl DataTableError {
    /// The text of the file at `path`.
    pub(crate) fn read(path: &std::path::Path) -> Result<String, DataTableError> {
        std::fs::read_to_string(path).map_err(|source| DataTableError::Read {
            path: path.to_path_buf(),
            source,
        })
    }
}

/// Errors of the statistics stage.
#[derive(Debug, thiserror::Error)]
pub enum StatsError {
    #[error("[stats] settings: {0}")]
    Settings(String),
    #[error("[stats] settings: {0}")]
    Validation(#[from] dose::InvalidValidation),
    #[error(transparent)]
    Table(#[from] TableError),
    #[error("statistics tables: {0}")]
    Polars(#[from] PolarsError),
    #[error(transparent)]
    Empty(#[from] cpt::EmptyFactor),
    #[error("fit: {0}")]
    Fit(#[from] fit::GroupFitError),
    #[error("fit: crash mode={mode} vehicle={vehicle} partner={partner}: {source}")]
    Bins {
        mode: String,
        vehicle: String,
        partner: String,
        #[source]
        source: speed::SameDeltaV,
    },
    #[error("quadrature: {0}")]
    Quadrature(#[from] quadrature::QuadratureError),
    #[error("case weights: {0}")]
    Weights(String),
    #[error("data table: {0}")]
    DataTable(#[from] DataTableError),
    #[error("data table: {0}")]
    Dummy(#[from] crate::dummy::DummyError),
    #[error(transparent)]
    Chart(#[from] ChartError),
    #[error("occupants.parquet has no rows")]
    NoRows,
    #[error("occupants.parquet has no rows in the {sample} years {years}")]
    EmptySample { sample: String, years: String },
}

/// The stage's outputs.
pub struct StatsTables {
    pub cpt: DataFrame,
    pub pdf_fits: DataFrame,
    pub case_weights: DataFrame,
    /// Every sample (all years, fit years, check years): MAIS 0..6 by group.
    pub field_mais: DataFrame,
    /// Every sample: MAIS ≥ k and death by delta-V band × belt × air bag × vehicle.
    pub(crate) field_dose: DataFrame,
    /// Every sample: each case's weight and the share of it in each dose-response band.
    pub(crate) case_bands: DataFrame,
    /// Every sample: the unbelted/belted ratio of MAIS 3+ and of deaths by delta-V band.
    pub(crate) field_belt_ratio: DataFrame,
    /// Every sample: the design of the field tables' SEs and intervals (strata, clusters, df).
    pub field_design: DataFrame,
    /// (file name, SVG document) per fit group.
    pub charts: Vec<(String, String)>,
}

/// What the stage reads besides its settings.
pub struct StatsInputs<'a> {
    pub occupants: &'a DataFrame,
    pub pulse_features: Option<&'a DataFrame>,
    /// The run's accident years (every year of `occupants`).
    pub years: &'a Years,
    pub validation: &'a ValidationSettings,
    /// The vehicle stage's impact speeds (the stand-in uses them unless its table has its own).
    pub impact_speeds: &'a speed::Speeds,
    /// Severity of the crashes without a field delta-V relative to those with one (the field
    /// calibration's `unknown_delta_v.scale`; 1 = distributed like them).
    pub unknown_delta_v_scale: f64,
}

struct Tables {
    bands: DvBands,
    standin: speed::Standin,
    dummies: DummyTable,
    corrections: speed::Corrections,
}

fn load_tables(s: &StatsSettings) -> Result<Tables, StatsError> {
    let bands = match &s.dvest_bands_file {
        Some(p) => DvBands::load(p)?,
        None => DvBands::embedded(),
    };
    let standin = match &s.standin_file {
        Some(p) => speed::Standin::load(p)?,
        None => speed::Standin::embedded(),
    };
    let dummies = match &s.dummies_file {
        Some(p) => DummyTable::load(p)?,
        None => DummyTable::embedded(),
    };
    let corrections = match &s.corrections_file {
        Some(p) => speed::Corrections::load(p)?,
        None => speed::Corrections::embedded(),
    };
    Ok(Tables {
        bands,
        standin,
        dummies,
        corrections,
    })
}

/// One sample's estimates: the factors of eq. (3), the case weights and the field tables.
struct Estimate {
    discrete: Vec<FactorTable>,
    speed: binned::Fitted,
    size: binned::Fitted,
    weights: Vec<weights::CaseWeight>,
    annual: f64,
    field: Vec<field::FieldRow>,
    dose: Vec<dose::FieldDoseRow>,
    ratio: Vec<dose::BeltRatioRow>,
    design: design::DesignRow,
}

#[allow(clippy::too_many_arguments)]
fn estimate(
    settings: &StatsSettings,
    grid: &GridLevels,
    sample: &dose::Sample,
    occ: &Occupants,
    dvs: &[speed::SubjectDv],
    dv_source: &str,
    t: &Tables,
    validation: &ValidationSettings,
    unknown_scale: f64,
    fitting: Fitting,
    keys: &OnceLock<weights::CaseKeys>,
) -> Result<Estimate, StatsError> {
    if occ.rows.is_empty() {
        return Err(StatsError::EmptySample {
            sample: sample.name.into(),
            years: sample.years.to_string(),
        });
    }
    let cases = grid.cases();
    let dose_bands = validation.bands();
    // The factor tables and case weights, and the field tables beside them: independent work,
    // so the pool balances it over the samples (the all-years sample is the largest).
    let factors = || -> Result<_, StatsError> {
        let cond = &settings.conditioning;
        let min = settings.min_cell_rows;
        let mut discrete = Vec::new();
        for f in [
            Factor::Mode,
            Factor::VehiclePartner,
            Factor::Seat,
            Factor::Belt,
            Factor::Airbag,
            Factor::Age,
        ] {
            discrete.push(cpt::discrete(f, cond.of(f), &occ.rows, &cases, min)?);
        }
        let speed = binned::speed_factor(
            settings,
            grid,
            &occ.rows,
            dvs,
            dv_source,
            &t.bands,
            &dose_bands,
            unknown_scale,
            fitting,
        )?;
        let size = binned::size_factor(
            settings,
            &cases,
            &occ.rows,
            &t.dummies,
            &grid.sizes,
            fitting,
        )?;
        let mut tables: Vec<&FactorTable> = discrete.iter().collect();
        tables.insert(2, &speed.table);
        tables.insert(4, &size.table);
        let keys = keys.get_or_init(|| weights::CaseKeys::new(&cases, &tables));
        let w = weights::case_weights(&cases, &tables, dvs, keys)?;
        Ok((discrete, speed, size, w))
    };
    let field_tables = || {
        let field = field::field_rows(sample, occ, grid, settings.confidence);
        let dose = dose::field_dose_rows(
            sample,
            occ,
            &dose_bands,
            &t.bands,
            validation,
            &grid.vehicles,
            settings.confidence,
        );
        let ratio = dose::field_belt_ratio_rows(
            sample,
            occ,
            &dose_bands,
            &t.bands,
            validation,
            settings.confidence,
        );
        (field, dose, ratio)
    };
    let (factors, (field, dose, ratio)) = rayon::join(factors, field_tables);
    let (discrete, speed, size, w) = factors?;
    let n_years = sample.years.len();
    let annual = occ.total_weight() / n_years as f64;
    Ok(Estimate {
        discrete,
        speed,
        size,
        weights: w,
        annual,
        field,
        dose,
        ratio,
        design: design::design_row(sample, occ),
    })
}

/// Build every table of the stage: the case weights of the run's years, and the field tables
/// and band weights of every sample (all years; fit and check years apart).
pub fn run(
    settings: &StatsSettings,
    grid: &GridLevels,
    inputs: &StatsInputs,
    progress: &ProgressBar,
) -> Result<StatsTables, StatsError> {
    let prepared = Prepared::new(settings, grid, inputs)?;
    progress.set_length(2 + prepared.samples.len() as u64);
    progress.inc(1);
    let estimates = prepared.estimates(&prepared.occ, None, |sample| {
        progress.set_message(format!("{} years {}", sample.name, sample.years));
        progress.inc(1);
    })?;
    let all = &estimates[0];
    progress.set_message("tables and charts");
    // the fit charts read the all-years estimate alone: drawn beside the tables
    let (core, charts) = rayon::join(
        || prepared.core_tables(&estimates),
        || fit_charts(settings, grid, all, &prepared.t),
    );
    let (core, charts) = (core?, charts?);
    let ratio_rows: Vec<dose::BeltRatioRow> =
        estimates.iter().flat_map(|e| e.ratio.clone()).collect();
    let field_belt_ratio = dose::field_belt_ratio_frame(&ratio_rows, &prepared.dose_bands)?;
    let design_rows: Vec<design::DesignRow> = estimates.iter().map(|e| e.design.clone()).collect();
    let field_design = design::to_frame(&design_rows)?;

    progress.inc(1);

    let mut tables: Vec<&FactorTable> = all.discrete.iter().collect();
    tables.insert(2, &all.speed.table);
    tables.insert(4, &all.size.table);
    let all_rows: Vec<&CptRow> = tables.iter().flat_map(|t| t.rows.iter()).collect();
    let fits: Vec<&GroupFit> = all.speed.fits.iter().chain(&all.size.fits).collect();
    Ok(StatsTables {
        cpt: cpt_frame(&all_rows)?,
        pdf_fits: pdf_frame(&fits)?,
        case_weights: core.case_weights,
        field_mais: core.field_mais,
        field_dose: core.field_dose,
        case_bands: core.case_bands,
        field_belt_ratio,
        field_design,
        charts,
    })
}

/// The four tables the harm stage reads: what a replicate of the stage re-estimates.
#[derive(Debug, Clone)]
pub struct CoreTables {
    pub case_weights: DataFrame,
    pub field_mais: DataFrame,
    pub field_dose: DataFrame,
    pub case_bands: DataFrame,
}

/// The stage with its inputs parsed and checked, its data tables loaded and the cases'
/// severities computed: what stays the same when only the occupants' weights change, so that
/// survey-design replicates ([`Prepared::replicate`]) re-estimate without re-reading anything.
pub struct Prepared {
    settings: StatsSettings,
    grid: GridLevels,
    validation: ValidationSettings,
    unknown_scale: f64,
    t: Tables,
    occ: Occupants,
    samples: Vec<dose::Sample>,
    dose_bands: dose::DoseBands,
    dvs: Vec<speed::SubjectDv>,
    dv_source: &'static str,
    /// After [`Prepared::warm_up`]: each sample's fits, where a replicate's start.
    warm: Option<Vec<WarmStarts>>,
    /// After [`Prepared::warm_up`]: the full sample's tables.
    full: Option<CoreTables>,
    /// The cases' keys in the factor tables, built by the first estimate.
    case_keys: OnceLock<weights::CaseKeys>,
}

impl Prepared {
    /// Check the settings, read the occupants and compute the cases' delta-Vs.
    pub fn new(
        settings: &StatsSettings,
        grid: &GridLevels,
        inputs: &StatsInputs,
    ) -> Result<Prepared, StatsError> {
        settings.validate()?;
        inputs.validation.validate()?;
        if inputs.years.is_empty() {
            return Err(StatsError::Settings("no accident years".into()));
        }
        let t = load_tables(settings)?;
        let factor = t
            .corrections
            .factor(&settings.delta_v_correction, settings.severity)?;
        let occ = Occupants::from_frame_with(inputs.occupants, inputs.validation.design())?;
        if occ.rows.is_empty() {
            return Err(StatsError::NoRows);
        }
        let samples = dose::samples(inputs.years, inputs.validation);
        let (dvs, dv_source) = case_delta_vs(settings, grid, inputs, &t, factor)?;
        Ok(Prepared {
            settings: settings.clone(),
            grid: grid.clone(),
            validation: inputs.validation.clone(),
            unknown_scale: inputs.unknown_delta_v_scale,
            t,
            occ,
            samples,
            dose_bands: inputs.validation.bands(),
            dvs,
            dv_source,
            warm: None,
            full: None,
            case_keys: OnceLock::new(),
        })
    }

    /// Estimate on the full sample (fitted from scratch, as the stage does) and keep its fits
    /// as the replicates' warm starts, and its tables ([`Prepared::full`]).
    pub fn warm_up(&mut self) -> Result<(), StatsError> {
        let estimates = self.estimates(&self.occ, None, |_| {})?;
        self.warm = Some(
            estimates
                .iter()
                .map(|e| WarmStarts::of(e.speed.fits.iter().chain(&e.size.fits)))
                .collect(),
        );
        self.full = Some(self.core_tables(&estimates)?);
        Ok(())
    }

    /// The full sample's tables, once [`Prepared::warm_up`] has run.
    pub fn full(&self) -> Option<&CoreTables> {
        self.full.as_ref()
    }

    /// The design's clusters: each cluster's stratum (indices into [`Prepared::strata`]).
    pub fn cluster_strata(&self) -> Vec<usize> {
        self.occ.clusters.iter().map(|c| c.stratum).collect()
    }

    /// Each cluster's identity across runs, `<stratum> / <year> / <PSU>`: a scenario with its own
    /// statistics takes the factor of the baseline's cluster of the same key.
    pub fn cluster_keys(&self) -> Vec<String> {
        self.occ
            .clusters
            .iter()
            .map(|c| format!("{} / {} / {}", self.occ.strata[c.stratum], c.year, c.psu))
            .collect()
    }

    /// The design's strata labels (`<year> <STRATIF>`, or `all` without strata).
    pub fn strata(&self) -> &[String] {
        &self.occ.strata
    }

    /// Every sample's estimate from the rows `occ` (the stage's own, or a replicate's with
    /// each sample's `warm` starts).
    fn estimates(
        &self,
        occ: &Occupants,
        warm: Option<&[WarmStarts]>,
        mut each: impl FnMut(&dose::Sample),
    ) -> Result<Vec<Estimate>, StatsError> {
        self.samples.iter().for_each(&mut each);
        // The samples (all years, fit years, check years) are independent estimates: in
        // parallel, each giving exactly what it gives alone.
        self.samples
            .par_iter()
            .enumerate()
            .map(|(i, sample)| {
                let fitting = Fitting {
                    warm: warm.and_then(|w| w.get(i)),
                };
                let occ_s = if sample.name == "all" {
                    occ.clone()
                } else {
                    occ.of_years(sample.years.as_slice())
                };
                estimate(
                    &self.settings,
                    &self.grid,
                    sample,
                    &occ_s,
                    &self.dvs,
                    self.dv_source,
                    &self.t,
                    &self.validation,
                    self.unknown_scale,
                    fitting,
                    &self.case_keys,
                )
            })
            .collect()
    }

    /// The harm stage's four input tables from every sample's estimate.
    fn core_tables(&self, estimates: &[Estimate]) -> Result<CoreTables, StatsError> {
        let all = &estimates[0];
        // two halves on the pool: the case-bands table alone is 51,840 rows by default
        let (first, second) = rayon::join(
            || -> Result<_, StatsError> {
                let case_weights = weights::to_frame(&all.weights, &all.speed, all.annual)?;
                let field_rows: Vec<field::FieldRow> =
                    estimates.iter().flat_map(|e| e.field.clone()).collect();
                Ok((case_weights, field::to_frame(&field_rows)?))
            },
            || -> Result<_, StatsError> {
                let dose_rows: Vec<dose::FieldDoseRow> =
                    estimates.iter().flat_map(|e| e.dose.clone()).collect();
                let field_dose = dose::field_dose_frame(&dose_rows, &self.dose_bands)?;
                let case_bands = weights::case_bands_frame(
                    self.samples
                        .iter()
                        .zip(estimates)
                        .map(|(s, e)| weights::SampleWeights {
                            sample: s,
                            weights: &e.weights,
                            fractions: &e.speed.band_fractions,
                            annual: e.annual,
                        }),
                    &self.dose_bands,
                )?;
                Ok((field_dose, case_bands))
            },
        );
        let ((case_weights, field_mais), (field_dose, case_bands)) = (first?, second?);
        Ok(CoreTables {
            case_weights,
            field_mais,
            field_dose,
            case_bands,
        })
    }

    /// The harm stage's input tables re-estimated with every occupant's weight times its
    /// cluster's factor (`factors[c]` for cluster `c`, as [`Prepared::cluster_strata`] numbers
    /// them): one survey-design replicate. Rows of a cluster with factor 0 leave the sample.
    pub fn replicate(&self, factors: &[f64]) -> Result<CoreTables, StatsError> {
        self.replicate_with(factors, true)
    }

    /// [`Prepared::replicate`] without the field tables' linearised SEs (their `se` and
    /// interval columns null): the replicate's spread is the replicates' own, and the lean harm
    /// path reads only the shares.
    pub fn replicate_estimates(&self, factors: &[f64]) -> Result<CoreTables, StatsError> {
        self.replicate_with(factors, false)
    }

    fn replicate_with(&self, factors: &[f64], variances: bool) -> Result<CoreTables, StatsError> {
        if factors.len() != self.occ.clusters.len() {
            return Err(StatsError::Settings(format!(
                "replicate factors: {} for {} clusters",
                factors.len(),
                self.occ.clusters.len()
            )));
        }
        let mut occ = self.occ.reweighted(factors);
        occ.variances = variances;
        if occ.rows.is_empty() {
            return Err(StatsError::NoRows);
        }
        let estimates = self.estimates(&occ, self.warm.as_deref(), |_| {})?;
        self.core_tables(&estimates)
    }
}

/// Each case's delta-V on the field's scale: from the vehicle stage's pulse features or the
/// momentum stand-in (as `delta_v_source` says), times the named correction `factor`; and
/// which source gave it.
fn case_delta_vs(
    settings: &StatsSettings,
    grid: &GridLevels,
    inputs: &StatsInputs,
    t: &Tables,
    factor: f64,
) -> Result<(Vec<speed::SubjectDv>, &'static str), StatsError> {
    let (mut dvs, dv_source) = match (settings.delta_v_source, inputs.pulse_features) {
        (DeltaVSource::PulseFeatures | DeltaVSource::Auto, Some(df)) => (
            speed::from_pulse_features(df, grid, settings.severity)?,
            "pulse_features",
        ),
        (DeltaVSource::PulseFeatures, None) => {
            return Err(StatsError::Settings(
                "delta_v_source = \"pulse_features\" but the run has no pulse_features.parquet (run the vehicle stage, or use \"auto\" / \"momentum\")".into(),
            ))
        }
        (DeltaVSource::Momentum | DeltaVSource::Auto, _) => (
            t.standin
                .delta_vs(grid, settings.severity, inputs.impact_speeds)?,
            "momentum_standin",
        ),
    };
    // The field scale: a named correction of the recorded delta-V (1 by default).
    for d in &mut dvs {
        d.delta_v_kph *= factor;
    }
    Ok((dvs, dv_source))
}

/// The fit figures of the `all` sample: each delta-V group's and each seat's stature fit.
fn fit_charts(
    settings: &StatsSettings,
    grid: &GridLevels,
    all: &Estimate,
    t: &Tables,
) -> Result<Vec<(String, String)>, StatsError> {
    let mut charts = Vec::new();
    for g in &all.speed.fits {
        charts.push((
            charts::file_name(g),
            charts::fit_chart(g, settings.histogram_bin_kph, Some(&t.bands), Vec::new())?,
        ));
    }
    for g in &all.size.fits {
        let markers = t
            .dummies
            .dummy
            .iter()
            .filter(|d| grid.sizes.contains(&d.size))
            .map(|d| (d.stature_cm, d.size.as_str().to_string()))
            .collect();
        charts.push((
            charts::file_name(g),
            charts::fit_chart(g, settings.histogram_bin_cm, None, markers)?,
        ));
    }
    Ok(charts)
}

/// `cpt.parquet`, long format.
pub(crate) fn cpt_frame(rows: &[&CptRow]) -> PolarsResult<DataFrame> {
    df!(
        "factor" => rows.iter().map(|r| r.factor.as_str()).collect::<Vec<_>>(),
        "given" => rows.iter().map(|r| r.given.as_str()).collect::<Vec<_>>(),
        "level" => rows.iter().map(|r| r.level.as_str()).collect::<Vec<_>>(),
        "probability" => rows.iter().map(|r| r.probability).collect::<Vec<_>>(),
        "rows" => rows.iter().map(|r| r.rows as i64).collect::<Vec<_>>(),
        "weight" => rows.iter().map(|r| r.weight).collect::<Vec<_>>(),
        "cell_rows" => rows.iter().map(|r| r.cell_rows as i64).collect::<Vec<_>>(),
        "unknown_share" => rows.iter().map(|r| r.unknown_share).collect::<Vec<_>>(),
        "excluded_share" => rows.iter().map(|r| r.excluded_share).collect::<Vec<_>>(),
        "margin" => rows.iter().map(|r| r.margin.as_str()).collect::<Vec<_>>(),
        "fallback" => rows.iter().map(|r| r.fallback).collect::<Vec<_>>(),
        "model" => rows.iter().map(|r| r.model.as_str()).collect::<Vec<_>>(),
        "bin_lo" => rows.iter().map(|r| r.bin_lo).collect::<Vec<_>>(),
        "bin_hi" => rows.iter().map(|r| r.bin_hi).collect::<Vec<_>>(),
        "value" => rows.iter().map(|r| r.value).collect::<Vec<_>>(),
        "delta_v_source" => rows.iter().map(|r| r.delta_v_source.as_deref()).collect::<Vec<_>>(),
        "quadrature_check" => rows.iter().map(|r| r.quadrature_check).collect::<Vec<_>>(),
    )
}

/// `pdf_fits.parquet`: one row per (group, candidate family).
pub(crate) fn pdf_frame(groups: &[&GroupFit]) -> PolarsResult<DataFrame> {
    let rows: Vec<(&GroupFit, usize)> = groups
        .iter()
        .flat_map(|g| (0..g.fits.len()).map(move |i| (*g, i)))
        .collect();
    let f = |g: &GroupFit, i: usize| g.fits[i].clone();
    df!(
        "variable" => rows.iter().map(|(g, _)| g.variable).collect::<Vec<_>>(),
        "group" => rows.iter().map(|(g, _)| g.group.as_str()).collect::<Vec<_>>(),
        "family" => rows.iter().map(|(g, i)| f(g, *i).fit.dist.family().as_str()).collect::<Vec<_>>(),
        "chosen" => rows.iter().map(|(g, i)| *i == g.chosen).collect::<Vec<_>>(),
        "parameters" => rows.iter().map(|(g, i)| f(g, *i).fit.dist.param_string()).collect::<Vec<_>>(),
        "n_params" => rows.iter().map(|(g, i)| f(g, *i).fit.dist.family().n_params() as i32).collect::<Vec<_>>(),
        "log_likelihood" => rows.iter().map(|(g, i)| f(g, *i).fit.log_likelihood).collect::<Vec<_>>(),
        "aic" => rows.iter().map(|(g, i)| f(g, *i).fit.aic).collect::<Vec<_>>(),
        "delta_aic" => rows.iter().map(|(g, i)| f(g, *i).fit.aic - g.best().fit.aic).collect::<Vec<_>>(),
        "ks" => rows.iter().map(|(g, i)| f(g, *i).ks).collect::<Vec<_>>(),
        "chi2" => rows.iter().map(|(g, i)| f(g, *i).chi2.statistic).collect::<Vec<_>>(),
        "chi2_df" => rows.iter().map(|(g, i)| f(g, *i).chi2.df as i32).collect::<Vec<_>>(),
        "chi2_p" => rows.iter().map(|(g, i)| f(g, *i).chi2.p_value).collect::<Vec<_>>(),
        "mean" => rows.iter().map(|(g, i)| f(g, *i).fit.dist.mean()).collect::<Vec<_>>(),
        "sd" => rows.iter().map(|(g, i)| f(g, *i).fit.dist.sd()).collect::<Vec<_>>(),
        "n" => rows.iter().map(|(g, _)| g.sample.obs.len() as i64).collect::<Vec<_>>(),
        "n_exact" => rows.iter().map(|(g, _)| g.sample.n_exact() as i64).collect::<Vec<_>>(),
        "n_interval" => rows.iter().map(|(g, _)| (g.sample.obs.len() - g.sample.n_exact()) as i64).collect::<Vec<_>>(),
        "effective_n" => rows.iter().map(|(g, _)| g.sample.effective_n).collect::<Vec<_>>(),
        "group_rows" => rows.iter().map(|(g, _)| g.rows as i64).collect::<Vec<_>>(),
        "unknown_share" => rows.iter().map(|(g, _)| g.unknown_share).collect::<Vec<_>>(),
        "excluded_rows" => rows.iter().map(|(g, _)| g.excluded_rows as i64).collect::<Vec<_>>(),
        "converged" => rows.iter().map(|(g, i)| f(g, *i).fit.converged).collect::<Vec<_>>(),
    )
}
