//! SAS missing values (`.`, `.A` … `.Z`, `._`) and what they mean for each NASS CDS variable.
//!
//! A SAS reader keeps, beside every numeric column `X`, a text column `X__missing`
//! ([`missing_column`]) holding the raw SAS code where `X` is missing (null where `X` has a
//! value). [`MissingTable`] maps (variable, code) to a [`MissingCategory`] using the NASS format
//! labels in `pipelines/tables/sas_missing.toml`; CSV and Parquet input has no codes, so its
//! missing values are [`MissingCategory::Indistinct`].

use polars::prelude::*;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Suffix of the column holding a numeric column's SAS missing code.
pub const MISSING_SUFFIX: &str = "__missing";

/// The SAS-missing-code column of `column`.
pub fn missing_column(column: &str) -> String {
    format!("{column}{MISSING_SUFFIX}")
}

/// The embedded mapping table (the default of [`MissingTable::load`]).
pub(crate) const EMBEDDED_TABLE: &str = include_str!("../../../pipelines/tables/sas_missing.toml");

/// One SAS missing code: `.` (system missing) or a letter / underscore (special missing).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct SasMissing(u8);

impl SasMissing {
    /// System missing `.`.
    pub(crate) const SYSTEM: SasMissing = SasMissing(b'.');

    /// From the tag byte SAS stores: `.`, `A`–`Z` or `_` (lower case is accepted as upper).
    pub(crate) fn from_tag(tag: u8) -> Option<Self> {
        match tag.to_ascii_uppercase() {
            t @ (b'.' | b'A'..=b'Z' | b'_') => Some(SasMissing(t)),
            _ => None,
        }
    }

    /// Parse `.`, `.A` … `.Z`, `._` (case-insensitive).
    pub fn parse(code: &str) -> Option<Self> {
        match code.as_bytes() {
            [b'.'] => Some(Self::SYSTEM),
            [b'.', t] if *t != b'.' => Self::from_tag(*t),
            _ => None,
        }
    }

    /// The letter (or `_`) of a special missing value; `None` for system missing.
    pub(crate) fn letter(self) -> Option<char> {
        (self.0 != b'.').then_some(self.0 as char)
    }

    /// The code as SAS prints it: `.`, `.A`, …
    pub fn code(self) -> String {
        match self.letter() {
            None => ".".to_string(),
            Some(c) => format!(".{c}"),
        }
    }
}

impl std::fmt::Display for SasMissing {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.code())
    }
}

/// Why a value is missing, as the tables report it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MissingCategory {
    Unknown,
    NotCollected,
    NotApplicable,
    NotAisCompatible,
    Invalid,
    /// A SAS missing code the variable's format does not label.
    Unlabelled,
    /// CSV / Parquet `NA`: the export cannot tell the SAS codes apart.
    Indistinct,
    /// A value was present but unusable (does not convert, undefined code, out of range): the
    /// ingest set it unknown (`quarantine.parquet`, action `set_unknown`). Not a SAS code's
    /// meaning, so the mapping table cannot name it.
    #[serde(skip_deserializing)]
    Rejected,
}

impl MissingCategory {
    pub const ALL: [MissingCategory; 8] = [
        MissingCategory::Unknown,
        MissingCategory::NotCollected,
        MissingCategory::NotApplicable,
        MissingCategory::NotAisCompatible,
        MissingCategory::Invalid,
        MissingCategory::Unlabelled,
        MissingCategory::Indistinct,
        MissingCategory::Rejected,
    ];

    /// The string written to the tables.
    pub fn as_str(self) -> &'static str {
        match self {
            MissingCategory::Unknown => "unknown",
            MissingCategory::NotCollected => "not_collected",
            MissingCategory::NotApplicable => "not_applicable",
            MissingCategory::NotAisCompatible => "not_ais_compatible",
            MissingCategory::Invalid => "invalid",
            MissingCategory::Unlabelled => "unlabelled",
            MissingCategory::Indistinct => "indistinct",
            MissingCategory::Rejected => "rejected",
        }
    }
}

/// Errors loading the mapping table.
#[derive(Debug, thiserror::Error)]
pub enum MissingTableError {
    #[error("cannot read {path}: {source}")]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{origin}: {message}")]
    Parse { origin: String, message: String },
    #[error(
        "{origin}: variable {variable}: `{code}` is not a SAS missing code (`.`, `.A`…`.Z`, `._`)"
    )]
    BadCode {
        origin: String,
        variable: String,
        code: String,
    },
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct TagEntry {
    tag: String,
    category: MissingCategory,
    label: String,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct VariableEntry {
    format: String,
    tags: Vec<TagEntry>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct TableFile {
    default: BTreeMap<String, MissingCategory>,
    variables: BTreeMap<String, VariableEntry>,
}

/// A labelled SAS missing code of one variable.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LabelledCode {
    pub code: SasMissing,
    pub(crate) category: MissingCategory,
    /// The NASS format label (verbatim from the format catalogue).
    pub label: String,
}

/// A variable's NASS format and its labelled missing codes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct VariableCodes {
    pub format: String,
    pub codes: Vec<LabelledCode>,
}

/// (variable, SAS missing code) → category.
#[derive(Debug, Clone)]
pub struct MissingTable {
    default: BTreeMap<SasMissing, MissingCategory>,
    variables: BTreeMap<String, VariableCodes>,
}

impl MissingTable {
    /// The embedded table.
    pub fn embedded() -> Self {
        // The embedded file is checked by a unit test; failing to parse it is a build defect.
        Self::parse(EMBEDDED_TABLE, "embedded sas_missing.toml")
            .expect("embedded pipelines/tables/sas_missing.toml is valid")
    }

    /// The table at `path`, or the embedded one.
    pub(crate) fn load(path: Option<&Path>) -> Result<Self, MissingTableError> {
        match path {
            None => Ok(Self::embedded()),
            Some(p) => {
                let text =
                    std::fs::read_to_string(p).map_err(|source| MissingTableError::Read {
                        path: p.to_path_buf(),
                        source,
                    })?;
                Self::parse(&text, &p.display().to_string())
            }
        }
    }

    /// Parse the TOML text of a table; `origin` names it in errors.
    pub(crate) fn parse(text: &str, origin: &str) -> Result<Self, MissingTableError> {
        let file: TableFile = toml::from_str(text).map_err(|e| MissingTableError::Parse {
            origin: origin.to_string(),
            message: e.to_string(),
        })?;
        let code = |variable: &str, c: &str| {
            SasMissing::parse(c).ok_or_else(|| MissingTableError::BadCode {
                origin: origin.to_string(),
                variable: variable.to_string(),
                code: c.to_string(),
            })
        };
        let mut default = BTreeMap::new();
        for (c, cat) in &file.default {
            default.insert(code("[default]", c)?, *cat);
        }
        let mut variables = BTreeMap::new();
        for (name, v) in file.variables {
            let mut codes = Vec::with_capacity(v.tags.len());
            for t in v.tags {
                codes.push(LabelledCode {
                    code: code(&name, &t.tag)?,
                    category: t.category,
                    label: t.label,
                });
            }
            variables.insert(
                name.to_ascii_uppercase(),
                VariableCodes {
                    format: v.format,
                    codes,
                },
            );
        }
        Ok(MissingTable { default, variables })
    }

    /// The category of `code` for `variable` (NASS name, any case).
    pub fn category(&self, variable: &str, code: SasMissing) -> MissingCategory {
        self.variables
            .get(&variable.to_ascii_uppercase())
            .and_then(|v| v.codes.iter().find(|c| c.code == code))
            .map(|c| c.category)
            .or_else(|| self.default.get(&code).copied())
            .unwrap_or(MissingCategory::Unlabelled)
    }

    /// The variables the table lists, with their formats and labelled codes.
    pub fn variables(&self) -> impl Iterator<Item = (&str, &VariableCodes)> {
        self.variables.iter().map(|(k, v)| (k.as_str(), v))
    }

    /// (code, category) pairs of `variable`, including the defaults it does not override:
    /// what a Polars `replace_strict` of the `__missing` column needs.
    pub(crate) fn mapping(&self, variable: &str) -> Vec<(String, MissingCategory)> {
        let mut m: BTreeMap<SasMissing, MissingCategory> = self.default.clone();
        if let Some(v) = self.variables.get(&variable.to_ascii_uppercase()) {
            for c in &v.codes {
                m.insert(c.code, c.category);
            }
        }
        m.into_iter().map(|(k, v)| (k.code(), v)).collect()
    }
}

/// Why `value` is missing, as a string column: null where it has a value, the category of its
/// SAS code `code` where missing, [`MissingCategory::Indistinct`] where missing without a code.
pub(crate) fn category_expr(variable: &str, value: Expr, code: Expr, table: &MissingTable) -> Expr {
    let mut chain = when(value.is_not_null())
        .then(lit(NULL).cast(DataType::String))
        .when(code.clone().is_null())
        .then(lit(MissingCategory::Indistinct.as_str()));
    for (c, category) in table.mapping(variable) {
        chain = chain
            .when(code.clone().eq(lit(c)))
            .then(lit(category.as_str()));
    }
    chain.otherwise(lit(MissingCategory::Unlabelled.as_str()))
}

/// `occupants` columns whose NASS variable can be missing, with that variable.
pub const OCCUPANT_MISSING: [(&str, &str); 8] = [
    ("mais", "MAIS"),
    ("height_cm", "HEIGHT"),
    ("age", "AGE"),
    ("sex", "SEX"),
    ("belt", "MANUSE"),
    ("airbag", "BAGAVAIL"),
    ("delta_v_kph", "DVTOTAL"),
    ("dv_est_band", "DVEST"),
];

/// The `<column>_missing` expressions of `occupants` (on the typed OA ⨝ GV frame). `fault`
/// names the column that says why the ingest set a variable's value unknown (see
/// `cds::quarantine`): such a value is `rejected`, whatever its SAS code.
pub(crate) fn occupant_missing_exprs(
    table: &MissingTable,
    fault: &dyn Fn(&str) -> String,
) -> Vec<Expr> {
    OCCUPANT_MISSING
        .iter()
        .map(|(out, var)| {
            when(col(fault(var).as_str()).is_not_null())
                .then(lit(MissingCategory::Rejected.as_str()))
                .otherwise(category_expr(
                    var,
                    col(*var),
                    col(missing_column(var)),
                    table,
                ))
                .alias(format!("{out}_missing"))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_parse_and_print() {
        assert_eq!(SasMissing::parse("."), Some(SasMissing::SYSTEM));
        assert_eq!(SasMissing::parse(".u").map(|c| c.code()), Some(".U".into()));
        assert_eq!(SasMissing::parse("._").and_then(|c| c.letter()), Some('_'));
        for bad in ["", "..", ".AB", "U", ".1", ". "] {
            assert_eq!(SasMissing::parse(bad), None, "{bad:?}");
        }
        assert_eq!(
            SasMissing::from_tag(b'N').map(|c| c.to_string()),
            Some(".N".into())
        );
        assert_eq!(SasMissing::from_tag(b'0'), None);
    }

    #[test]
    fn embedded_table_maps_nass_codes() {
        let t = MissingTable::embedded();
        let c = |v: &str, code: &str| t.category(v, SasMissing::parse(code).unwrap());
        assert_eq!(c("MAIS", ".U"), MissingCategory::Unknown);
        assert_eq!(c("mais", ".N"), MissingCategory::NotCollected);
        assert_eq!(c("MAIS", ".A"), MissingCategory::NotAisCompatible);
        assert_eq!(c("MAIS", "."), MissingCategory::Unlabelled);
        assert_eq!(c("MANUSE", "."), MissingCategory::NotCollected);
        assert_eq!(c("DVTOTAL", "."), MissingCategory::NotApplicable);
        // A variable the table does not list keeps the NASS-wide meanings of .U and .N.
        assert_eq!(c("RATWGT", ".U"), MissingCategory::Unknown);
        assert_eq!(c("RATWGT", ".N"), MissingCategory::NotCollected);
        assert_eq!(c("RATWGT", ".Q"), MissingCategory::Unlabelled);
        let m = t.mapping("MAIS");
        assert!(m.contains(&(".A".to_string(), MissingCategory::NotAisCompatible)));
        assert!(m.contains(&(".U".to_string(), MissingCategory::Unknown)));
    }

    #[test]
    fn category_column_from_values_and_codes() {
        let df = df!(
            "MAIS" => [Some(3), None, None, None, None, None],
            "MAIS__missing" => [None, None, Some(".U"), Some(".N"), Some(".A"), Some(".")],
        )
        .unwrap();
        let out = df
            .lazy()
            .select([category_expr(
                "MAIS",
                col("MAIS"),
                col("MAIS__missing"),
                &MissingTable::embedded(),
            )
            .alias("m")])
            .collect()
            .unwrap();
        let got: Vec<Option<&str>> = out.column("m").unwrap().str().unwrap().iter().collect();
        assert_eq!(
            got,
            [
                None,
                Some("indistinct"),
                Some("unknown"),
                Some("not_collected"),
                Some("not_ais_compatible"),
                Some("unlabelled"),
            ]
        );
    }

    #[test]
    fn bad_tables_are_errors_naming_the_entry() {
        let e = MissingTable::parse(
            "[default]\n\".U\" = \"unknown\"\n[variables.X]\nformat = \"X\"\ntags = [{ tag = \"U\", category = \"unknown\", label = \"L\" }]\n",
            "t.toml",
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("t.toml") && e.contains("variable X") && e.contains("`U`"),
            "{e}"
        );
        let e = MissingTable::parse("[default]\n\".U\" = \"unknwn\"\n[variables]\n", "t.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("t.toml") && e.contains("unknwn"), "{e}");
    }
}
