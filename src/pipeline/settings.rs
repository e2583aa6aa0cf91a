//! The pipeline file: one TOML document naming a run's inputs, accident years, subset rules,
//! and the settings of every stage. Unknown keys are errors that name the key, the file and the
//! closest known key, so a typo never silently falls back to a default.
//!
//! A pipeline file may derive from another with `base = "baseline.toml"`: the base is read first
//! (itself a complete pipeline, possibly with its own base) and the file's keys override it —
//! tables merge key by key, any other value (arrays included) replaces the base's. The base must
//! sit in the same folder, because relative paths of both resolve against that one folder.

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

use crate::domain::GridLevels;
use crate::years::Years;

/// A section's own validation error, the source of [`SettingsError::Section`].
#[derive(Debug, thiserror::Error)]
pub enum SectionError {
    #[error(transparent)]
    Subset(#[from] crate::cds::CdsError),
    #[error(transparent)]
    Vehicle(#[from] crate::vehicle::VehicleError),
    #[error(transparent)]
    Harm(#[from] crate::harm::HarmError),
    #[error(transparent)]
    Stats(#[from] crate::stats::StatsError),
    #[error(transparent)]
    Verdict(#[from] crate::report::verdict::InvalidCriterion),
    #[error(transparent)]
    Speed(#[from] crate::vehicle::simulate::SpeedOutOfRange),
    #[error("[uncertainty] {0}")]
    Uncertainty(String),
}

/// Errors loading a pipeline file.
#[derive(Debug, thiserror::Error)]
pub enum SettingsError {
    #[error("cannot read pipeline file {path}: {source}")]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("{path}: {source}")]
    Toml {
        path: PathBuf,
        #[source]
        source: toml::de::Error,
    },
    /// Settings that parse but cannot mean what they say: a section's own validation error
    /// (`[subset]`, `[stats]`, `[vehicle]`, `[harm]`, `[verdict]`…) is the source.
    #[error("{path}: {source}")]
    Section {
        path: PathBuf,
        #[source]
        source: Box<SectionError>,
    },
    #[error("{path}: base file {base}: {message}")]
    Base {
        path: PathBuf,
        base: PathBuf,
        message: String,
    },
}

/// Where the raw CDS tables come from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub(crate) struct InputSettings {
    /// Folder with `gvYYYY`, `veYYYY`, `oaYYYY` tables (relative to the pipeline file).
    pub(crate) raw: PathBuf,
    /// Write the synthetic sample into `raw` when the folder does not exist (the embedded default).
    pub(crate) synthesize_if_missing: bool,
    /// Accident years that may have no data (tables with a header only, or no in-scope
    /// occupant). Any other empty year is an error; annual figures are then averaged over the
    /// years that have data, and the run says so.
    pub(crate) allow_empty_years: Vec<u16>,
}

impl Default for InputSettings {
    fn default() -> Self {
        InputSettings {
            raw: PathBuf::from("../raw/sample"),
            synthesize_if_missing: false,
            allow_empty_years: Vec::new(),
        }
    }
}

/// A whole pipeline file.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pipeline {
    /// Run name; the default output folder is `derived/<name>/`.
    pub name: String,
    #[serde(default)]
    pub(crate) description: String,
    /// The pipeline file this one derives from (same folder); its keys are overridden by this file's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(crate) base: Option<PathBuf>,
    /// Accident years, e.g. "2005-2011".
    pub years: Years,
    #[serde(default)]
    pub(crate) input: InputSettings,
    /// Output folder (relative to the pipeline file); default `../derived/<name>`.
    #[serde(default)]
    pub output: Option<PathBuf>,
    #[serde(default)]
    pub subset: crate::cds::SubsetSettings,
    #[serde(default)]
    pub grid: GridLevels,
    #[serde(default)]
    pub stats: crate::stats::StatsSettings,
    #[serde(default)]
    pub vehicle: crate::vehicle::VehicleSettings,
    #[serde(default)]
    pub(crate) occupant: crate::occupant::OccupantSettings,
    #[serde(default)]
    pub(crate) injury: crate::injury::InjurySettings,
    #[serde(default)]
    pub harm: crate::harm::HarmSettings,
    /// The fit/check split of field-fitted quantities and the dose-response bands.
    #[serde(default)]
    pub(crate) validation: crate::stats::ValidationSettings,
    /// The validation criteria the report's verdicts judge (and `fsm run --check` gates on).
    #[serde(default)]
    pub(crate) verdict: crate::report::verdict::VerdictSettings,
    /// Survey-design replicates: intervals on the harm figures (`uncertainty.parquet`).
    #[serde(default)]
    pub uncertainty: crate::uncertainty::UncertaintySettings,
    /// Folder of the pipeline file; relative paths in the file resolve against it.
    #[serde(skip)]
    pub(crate) base_dir: PathBuf,
    /// The file this pipeline was read from.
    #[serde(skip)]
    pub(crate) source: PathBuf,
    /// Command-line overrides of this run; they apply to its scenarios too.
    #[serde(skip)]
    pub(crate) overrides: Overrides,
}

/// Input overrides given on the command line (`--raw`, `--years`). A run's scenarios inherit
/// them, so a baseline pointed at real data never evaluates its scenarios on the sample.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Overrides {
    /// Absolute raw-data folder.
    pub raw: Option<PathBuf>,
    pub years: Option<Years>,
}

impl Pipeline {
    /// Apply command-line overrides (and remember them for the scenarios).
    pub fn apply_overrides(&mut self, o: &Overrides) {
        if let Some(raw) = &o.raw {
            self.input.raw = raw.clone();
            self.input.synthesize_if_missing = false;
        }
        if let Some(y) = &o.years {
            self.years = y.clone();
        }
        self.overrides = o.clone();
    }

    /// The number of survey-design replicates (`fsm run --replicates N`), checked.
    pub fn set_replicates(&mut self, n: usize) -> Result<(), SettingsError> {
        self.uncertainty.replicates = n;
        self.uncertainty
            .validate()
            .map_err(|e| SettingsError::Section {
                path: self.source.clone(),
                source: Box::new(SectionError::Uncertainty(format!("--replicates: {e}"))),
            })
    }

    /// Read and validate a pipeline file, following its `base` chain.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, SettingsError> {
        let path = path.as_ref();
        let table = load_table(path, &mut Vec::new())?;
        let mut p: Pipeline =
            toml::Value::Table(table)
                .try_into()
                .map_err(|e: toml::de::Error| SettingsError::Parse {
                    path: path.to_path_buf(),
                    message: with_suggestion(e.to_string()),
                })?;
        p.base_dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
        p.source = path.to_path_buf();
        p.validate()?;
        Ok(p)
    }

    /// Check every section's settings, so a bad value is an error naming this file before any
    /// stage runs (not a stage failing late without saying which setting).
    pub(crate) fn validate(&self) -> Result<(), SettingsError> {
        let section = |source: SectionError| SettingsError::Section {
            path: self.source.clone(),
            source: Box::new(source),
        };
        self.subset.validate().map_err(|e| section(e.into()))?;
        self.stats.validate().map_err(|e| section(e.into()))?;
        self.vehicle
            .validate(self.grid.n_speeds)
            .map_err(|e| section(e.into()))?;
        self.harm.validate().map_err(|e| section(e.into()))?;
        self.verdict.validate().map_err(|e| section(e.into()))?;
        self.uncertainty
            .validate()
            .map_err(|e| section(SectionError::Uncertainty(e)))?;
        let design = &self.occupant.design;
        for (key, list) in [
            ("barrier_speeds_kph", &design.barrier_speeds_kph),
            ("headon_speeds_kph", &design.headon_speeds_kph),
        ] {
            for &v in list.iter() {
                crate::vehicle::simulate::check_speed_kph(
                    &format!("[occupant.design] `{key}` has speed"),
                    v,
                )
                .map_err(|e| section(e.into()))?;
            }
        }
        Ok(())
    }

    /// Read a scenario file as a change to the pipeline being run: the keys its own `base`
    /// chain adds below the nearest file it shares with `run`'s chain are applied to `run`'s
    /// merged settings. For a scenario of the run's own file this is its plain merged settings;
    /// for a run of a variant of that file (say another surrogate table), the scenario keeps the
    /// variant's settings and changes only what it names, so its comparison isolates its change.
    pub(crate) fn load_onto(path: impl AsRef<Path>, run: &Pipeline) -> Result<Self, SettingsError> {
        let path = path.as_ref();
        // validates the scenario file and its chain on their own, with their file names
        let alone = Self::load(path)?;
        let scenario_chain = own_tables(path)?;
        let run_chain = own_tables(&run.source)?;
        let shared = scenario_chain
            .iter()
            .position(|(f, _)| run_chain.iter().any(|(g, _)| g == f))
            .ok_or_else(|| SettingsError::Parse {
                path: path.to_path_buf(),
                message: format!(
                    "a scenario must derive (through `base`) from the pipeline it is run with,                      {}, or from one of its bases",
                    run.source.display()
                ),
            })?;
        let mut merged = load_table(&run.source, &mut Vec::new())?;
        for (_, own) in scenario_chain[..shared].iter().rev() {
            merge_into(&mut merged, own.clone());
        }
        let mut p: Pipeline =
            toml::Value::Table(merged)
                .try_into()
                .map_err(|e: toml::de::Error| SettingsError::Parse {
                    path: path.to_path_buf(),
                    message: with_suggestion(e.to_string()),
                })?;
        p.base = alone.base;
        p.base_dir = alone.base_dir;
        p.source = alone.source;
        p.validate()?;
        Ok(p)
    }

    /// Parse pipeline TOML; `path` only labels errors.
    pub fn from_toml(text: &str, path: &Path) -> Result<Self, SettingsError> {
        toml::from_str(text).map_err(|e| SettingsError::Parse {
            path: path.to_path_buf(),
            message: with_suggestion(e.to_string()),
        })
    }

    /// The pipeline file and its `base` chain, nearest first (for the manifest's hashes).
    pub(crate) fn files(&self) -> Vec<PathBuf> {
        match own_tables(&self.source) {
            Ok(chain) if !chain.is_empty() => chain.into_iter().map(|(f, _)| f).collect(),
            _ => vec![self.source.clone()],
        }
    }

    /// Resolve a path written in the pipeline file.
    pub(crate) fn resolve(&self, p: &Path) -> PathBuf {
        crate::layout::resolve_in(&self.base_dir, p)
    }

    pub fn raw_dir(&self) -> PathBuf {
        self.resolve(&self.input.raw)
    }

    pub fn output_dir(&self) -> PathBuf {
        match &self.output {
            Some(o) => self.resolve(o),
            None => self.base_dir.join("..").join("derived").join(&self.name),
        }
    }
}

/// The merged TOML table of `path` and its base chain. Each file is checked on its own text first
/// so that an unknown key is reported with its file and line; a base is a complete pipeline, so
/// the merged table of a valid base has no unknown key and any unknown key is the deriving file's.
fn load_table(path: &Path, chain: &mut Vec<PathBuf>) -> Result<toml::Table, SettingsError> {
    let text = std::fs::read_to_string(path).map_err(|source| SettingsError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    let parse_err = |message: String| SettingsError::Parse {
        path: path.to_path_buf(),
        message,
    };
    let mut table: toml::Table = toml::from_str(&text).map_err(|source| SettingsError::Toml {
        path: path.to_path_buf(),
        source,
    })?;
    let Some(base) = table.remove("base") else {
        // A file without a base must be a whole pipeline.
        Pipeline::from_toml(&text, path)?;
        return Ok(table);
    };
    // Keys of this file alone: unknown keys are errors here (missing ones come from the base).
    if let Err(e) = toml::from_str::<Pipeline>(&text) {
        let message = e.to_string();
        if message.contains("unknown field") {
            return Err(parse_err(with_suggestion(message)));
        }
    }
    let base_rel = base
        .as_str()
        .ok_or_else(|| parse_err("`base` must be a file name (a string)".into()))?;
    let dir = path.parent().unwrap_or(Path::new(""));
    let base_path = dir.join(base_rel);
    let base_err = |message: String| SettingsError::Base {
        path: path.to_path_buf(),
        base: base_path.clone(),
        message,
    };
    let canon = |p: &Path| std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf());
    if canon(base_path.parent().unwrap_or(Path::new(""))) != canon(dir) {
        return Err(base_err(
            "must be in the same folder as the file naming it, since relative paths in both \
             resolve against that folder"
                .into(),
        ));
    }
    chain.push(canon(path));
    if chain.contains(&canon(&base_path)) {
        return Err(base_err("the chain of `base` files is a cycle".into()));
    }
    // A base that cannot be read is the deriving file's error (it names the base).
    let mut merged = load_table(&base_path, chain).map_err(|e| match e {
        SettingsError::Read { source, .. } => base_err(format!("cannot read it: {source}")),
        other => other,
    })?;
    merge_into(&mut merged, table);
    merged.insert("base".into(), toml::Value::String(base_rel.to_string()));
    Ok(merged)
}

/// The files of `path`'s `base` chain, nearest first, each canonical and with its own keys
/// (without `base`). The chain was validated by [`load_table`].
fn own_tables(path: &Path) -> Result<Vec<(PathBuf, toml::Table)>, SettingsError> {
    let mut out = Vec::new();
    let mut next = Some(path.to_path_buf());
    while let Some(file) = next.take() {
        let text = std::fs::read_to_string(&file).map_err(|source| SettingsError::Read {
            path: file.clone(),
            source,
        })?;
        let mut table: toml::Table = toml::from_str(&text).map_err(|e| SettingsError::Parse {
            path: file.clone(),
            message: e.to_string(),
        })?;
        if let Some(b) = table.remove("base").as_ref().and_then(|b| b.as_str()) {
            next = Some(file.parent().unwrap_or(Path::new("")).join(b));
        }
        let canon = std::fs::canonicalize(&file).unwrap_or_else(|_| file.clone());
        if out.iter().any(|(f, _)| *f == canon) {
            break;
        }
        out.push((canon, table));
    }
    Ok(out)
}

/// Override `base` with `over`: tables merge recursively, everything else is replaced.
fn merge_into(base: &mut toml::Table, over: toml::Table) {
    for (k, v) in over {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge_into(b, o),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

/// Add "did you mean" to serde's unknown-field message, which lists the expected keys.
fn with_suggestion(message: String) -> String {
    let Some(start) = message.find("unknown field `") else {
        return message;
    };
    let rest = &message[start + "unknown field `".len()..];
    let Some(end) = rest.find('`') else {
        return message;
    };
    let unknown = &rest[..end];
    let expected: Vec<&str> = rest[end + 1..]
        .split('`')
        .skip(1)
        .step_by(2)
        .take_while(|s| !s.contains('\n'))
        .collect();
    let best = expected
        .iter()
        .map(|k| (strsim::jaro_winkler(unknown, k), *k))
        .max_by(|a, b| a.0.total_cmp(&b.0));
    match best {
        Some((score, key)) if score > 0.7 => format!("{message}\ndid you mean `{key}`?"),
        _ => message,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The commented `[subset]` of pipelines/baseline.toml states exactly the defaults.
    #[test]
    fn baseline_subset_section_is_the_default() {
        let text = include_str!("../../pipelines/baseline.toml");
        let p = Pipeline::from_toml(text, Path::new("baseline.toml")).unwrap();
        assert_eq!(p.subset, crate::cds::SubsetSettings::default());
        assert!(text.contains("[subset]"));
    }

    #[test]
    fn unknown_key_names_key_file_and_suggestion() {
        let text = "name = \"x\"\nyears = \"2005-2006\"\n[input]\nraww = \"a\"\n";
        let e = Pipeline::from_toml(text, Path::new("p.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("p.toml"), "{e}");
        assert!(e.contains("raww"), "{e}");
        assert!(e.contains("did you mean `raw`?"), "{e}");
    }

    fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    #[test]
    fn base_is_overridden_section_by_section() {
        let d = tempfile::tempdir().unwrap();
        write(
            d.path(),
            "base.toml",
            "name = \"b\"\nyears = \"2005-2006\"\n[input]\nraw = \"r\"\nsynthesize_if_missing = true\n",
        );
        let s = write(
            d.path(),
            "s.toml",
            "base = \"base.toml\"\nname = \"s\"\n[input]\nraw = \"other\"\n",
        );
        let p = Pipeline::load(&s).unwrap();
        assert_eq!(p.name, "s");
        assert_eq!(p.years.as_slice(), &[2005, 2006]);
        assert_eq!(p.input.raw, PathBuf::from("other"));
        assert!(p.input.synthesize_if_missing, "kept from the base");
        assert_eq!(p.base, Some(PathBuf::from("base.toml")));
        // A grandchild sees both layers.
        let g = write(d.path(), "g.toml", "base = \"s.toml\"\nyears = \"2007\"\n");
        let p = Pipeline::load(&g).unwrap();
        assert_eq!((p.name.as_str(), p.years.as_slice()), ("s", &[2007u16][..]));
    }

    #[test]
    fn unknown_key_in_a_derived_file_names_that_file() {
        let d = tempfile::tempdir().unwrap();
        write(d.path(), "base.toml", "name = \"b\"\nyears = \"2005\"\n");
        let s = write(
            d.path(),
            "s.toml",
            "base = \"base.toml\"\n[input]\nsynthesize_if_mising = true\n",
        );
        let e = Pipeline::load(&s).unwrap_err().to_string();
        assert!(e.contains("s.toml") && !e.contains("base.toml:"), "{e}");
        assert!(e.contains("synthesize_if_mising"), "{e}");
        assert!(e.contains("did you mean `synthesize_if_missing`?"), "{e}");
        // An unknown key in the base is the base's error.
        write(
            d.path(),
            "base.toml",
            "name = \"b\"\nyears = \"2005\"\nyaers = 1\n",
        );
        let ok = write(d.path(), "t.toml", "base = \"base.toml\"\n");
        let e = Pipeline::load(&ok).unwrap_err().to_string();
        assert!(e.contains("base.toml") && e.contains("yaers"), "{e}");
    }

    #[test]
    fn base_must_be_beside_the_file_and_acyclic() {
        let d = tempfile::tempdir().unwrap();
        std::fs::create_dir(d.path().join("sub")).unwrap();
        write(d.path(), "base.toml", "name = \"b\"\nyears = \"2005\"\n");
        let s = write(&d.path().join("sub"), "s.toml", "base = \"../base.toml\"\n");
        let e = Pipeline::load(&s).unwrap_err().to_string();
        assert!(e.contains("same folder"), "{e}");
        write(
            d.path(),
            "a.toml",
            "base = \"c.toml\"\nname = \"a\"\nyears = \"2005\"\n",
        );
        let c = write(d.path(), "c.toml", "base = \"a.toml\"\n");
        let e = Pipeline::load(&c).unwrap_err().to_string();
        assert!(e.contains("cycle"), "{e}");
        let m = write(d.path(), "m.toml", "base = \"missing.toml\"\n");
        let e = Pipeline::load(&m).unwrap_err().to_string();
        assert!(e.contains("missing.toml"), "{e}");
    }

    #[test]
    fn minimal_pipeline_uses_defaults() {
        let p = Pipeline::from_toml("name = \"x\"\nyears = [2005, 2006]\n", Path::new("p.toml"))
            .unwrap();
        assert_eq!(p.years.as_slice(), &[2005, 2006]);
        assert_eq!(p.grid.cases().len(), 4320);
    }
}
