//! Typed tables on disk: atomic Parquet (and text) writes, Parquet reads, and column access that
//! names the file and column when a table is not what a stage expects.
//!
//! Every stage writes its outputs through [`OutputSet`], so a run that fails part-way leaves the
//! previous outputs in place and never a half-written file: each file is written beside its
//! destination under a temporary name, synced, and renamed into place only once all files of the
//! set were written.

use polars::prelude::*;
use std::fs::{self, File};
use std::io::Write;
use std::path::{Path, PathBuf};

/// Errors reading or writing a stage table.
#[derive(Debug, thiserror::Error)]
pub enum TableError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: {source}")]
    Polars {
        path: PathBuf,
        #[source]
        source: PolarsError,
    },
    #[error("{path}: column `{column}` {problem}")]
    Column {
        path: PathBuf,
        column: String,
        problem: String,
    },
}

impl TableError {
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        TableError::Io {
            path: path.into(),
            source,
        }
    }
    pub fn polars(path: impl Into<PathBuf>, source: PolarsError) -> Self {
        TableError::Polars {
            path: path.into(),
            source,
        }
    }
}

/// A set of outputs that land together: all files or none.
#[derive(Default)]
pub struct OutputSet {
    staged: Vec<(PathBuf, PathBuf)>,
}

impl OutputSet {
    pub fn new() -> Self {
        Self::default()
    }

    /// Stage a DataFrame as Parquet at `path`.
    pub fn parquet(
        &mut self,
        path: impl AsRef<Path>,
        df: &mut DataFrame,
    ) -> Result<(), TableError> {
        let path = path.as_ref();
        let tmp = self.temp_for(path)?;
        let file = File::create(&tmp).map_err(|e| TableError::io(&tmp, e))?;
        ParquetWriter::new(&file)
            .with_statistics(StatisticsOptions::default())
            .finish(df)
            .map_err(|e| TableError::polars(path, e))?;
        file.sync_all().map_err(|e| TableError::io(&tmp, e))?;
        self.staged.push((tmp, path.to_path_buf()));
        Ok(())
    }

    /// Stage a text or binary file (JSON, SVG, HTML, TOML…) at `path`.
    pub fn bytes(&mut self, path: impl AsRef<Path>, contents: &[u8]) -> Result<(), TableError> {
        let path = path.as_ref();
        let tmp = self.temp_for(path)?;
        let mut file = File::create(&tmp).map_err(|e| TableError::io(&tmp, e))?;
        file.write_all(contents)
            .map_err(|e| TableError::io(&tmp, e))?;
        file.sync_all().map_err(|e| TableError::io(&tmp, e))?;
        self.staged.push((tmp, path.to_path_buf()));
        Ok(())
    }

    /// Paths that will exist once the set is committed.
    pub fn paths(&self) -> impl Iterator<Item = &Path> {
        self.staged.iter().map(|(_, p)| p.as_path())
    }

    /// Move every staged file into place.
    pub fn commit(mut self) -> Result<Vec<PathBuf>, TableError> {
        let staged = std::mem::take(&mut self.staged);
        let mut done = Vec::with_capacity(staged.len());
        for (tmp, dest) in staged {
            fs::rename(&tmp, &dest).map_err(|e| TableError::io(&dest, e))?;
            done.push(dest);
        }
        Ok(done)
    }

    fn temp_for(&self, path: &Path) -> Result<PathBuf, TableError> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            fs::create_dir_all(dir).map_err(|e| TableError::io(dir, e))?;
        }
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "output".into());
        Ok(path.with_file_name(format!(".{name}.{}.partial", std::process::id())))
    }
}

impl Drop for OutputSet {
    fn drop(&mut self) {
        // An uncommitted set (an error part-way) removes its temporary files.
        for (tmp, _) in &self.staged {
            let _ = fs::remove_file(tmp);
        }
    }
}

/// Write one DataFrame atomically.
pub fn write_parquet(path: impl AsRef<Path>, df: &mut DataFrame) -> Result<(), TableError> {
    let mut set = OutputSet::new();
    set.parquet(path, df)?;
    set.commit().map(|_| ())
}

/// Write one text file atomically.
pub fn write_text(path: impl AsRef<Path>, text: &str) -> Result<(), TableError> {
    let mut set = OutputSet::new();
    set.bytes(path, text.as_bytes())?;
    set.commit().map(|_| ())
}

/// Read a whole Parquet file.
pub fn read_parquet(path: impl AsRef<Path>) -> Result<DataFrame, TableError> {
    let path = path.as_ref();
    let file = File::open(path).map_err(|e| TableError::io(path, e))?;
    ParquetReader::new(file)
        .finish()
        .map_err(|e| TableError::polars(path, e))
}

/// Column access for a table read from `path`, with errors that name the file and column.
pub struct Columns<'a> {
    pub df: &'a DataFrame,
    pub path: &'a Path,
}

impl<'a> Columns<'a> {
    pub fn new(df: &'a DataFrame, path: &'a Path) -> Self {
        Columns { df, path }
    }

    fn column(&self, name: &str) -> Result<&'a Column, TableError> {
        self.df.column(name).map_err(|_| TableError::Column {
            path: self.path.to_path_buf(),
            column: name.to_string(),
            problem: "is missing".into(),
        })
    }

    fn wrong_type(&self, name: &str, want: &str, got: &DataType) -> TableError {
        TableError::Column {
            path: self.path.to_path_buf(),
            column: name.to_string(),
            problem: format!("has type {got}, expected {want}"),
        }
    }

    /// A float column (integer columns are widened), nulls as `None`.
    pub fn f64(&self, name: &str) -> Result<Vec<Option<f64>>, TableError> {
        let col = self.column(name)?;
        let cast = col
            .cast(&DataType::Float64)
            .map_err(|_| self.wrong_type(name, "a number", col.dtype()))?;
        let ca = cast
            .f64()
            .map_err(|_| self.wrong_type(name, "a number", col.dtype()))?;
        Ok(ca.iter().collect())
    }

    /// A float column that must have no nulls.
    pub fn f64_required(&self, name: &str) -> Result<Vec<f64>, TableError> {
        self.f64(name)?
            .into_iter()
            .enumerate()
            .map(|(i, v)| {
                v.ok_or_else(|| TableError::Column {
                    path: self.path.to_path_buf(),
                    column: name.to_string(),
                    problem: format!("is null in row {}", i + 1),
                })
            })
            .collect()
    }

    /// An integer column, nulls as `None`.
    pub fn i64(&self, name: &str) -> Result<Vec<Option<i64>>, TableError> {
        let col = self.column(name)?;
        if !col.dtype().is_integer() {
            return Err(self.wrong_type(name, "an integer", col.dtype()));
        }
        let cast = col
            .cast(&DataType::Int64)
            .map_err(|_| self.wrong_type(name, "an integer", col.dtype()))?;
        let ca = cast
            .i64()
            .map_err(|_| self.wrong_type(name, "an integer", col.dtype()))?;
        Ok(ca.iter().collect())
    }

    /// A boolean column, nulls as `None`.
    pub fn bool(&self, name: &str) -> Result<Vec<Option<bool>>, TableError> {
        let col = self.column(name)?;
        let ca = col
            .bool()
            .map_err(|_| self.wrong_type(name, "a boolean", col.dtype()))?;
        Ok(ca.iter().collect())
    }

    /// A string column, nulls as `None`.
    pub fn str(&self, name: &str) -> Result<Vec<Option<String>>, TableError> {
        let col = self.column(name)?;
        let ca = col
            .str()
            .map_err(|_| self.wrong_type(name, "a string", col.dtype()))?;
        Ok(ca.iter().map(|v| v.map(str::to_string)).collect())
    }

    /// A string column parsed into a category, erroring on the first row that is not a level.
    pub fn label<L: crate::domain::Label>(&self, name: &str) -> Result<Vec<L>, TableError> {
        self.str(name)?
            .into_iter()
            .enumerate()
            .map(|(i, v)| {
                let s = v.unwrap_or_default();
                L::parse_label(&s).ok_or_else(|| TableError::Column {
                    path: self.path.to_path_buf(),
                    column: name.to_string(),
                    problem: format!(
                        "row {}: `{s}` is not a level of {} ({})",
                        i + 1,
                        L::VARIABLE,
                        L::ALL
                            .iter()
                            .map(|l| l.as_str())
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                })
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn output_set_round_trips_and_cleans_up_on_drop() {
        let dir = tempfile::tempdir().unwrap();
        let a = dir.path().join("a.parquet");
        let mut df = df!("x" => [1.0f64, 2.0], "s" => ["car", "ltv"]).unwrap();
        {
            let mut set = OutputSet::new();
            set.parquet(&a, &mut df).unwrap();
            // dropped without commit: nothing lands, no temp file stays
        }
        assert!(!a.exists());
        assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 0);
        write_parquet(&a, &mut df).unwrap();
        let back = read_parquet(&a).unwrap();
        assert!(back.equals(&df));
        let cols = Columns::new(&back, &a);
        assert_eq!(cols.f64_required("x").unwrap(), vec![1.0, 2.0]);
        let e = cols.f64("missing").unwrap_err().to_string();
        assert!(
            e.contains("a.parquet") && e.contains("`missing` is missing"),
            "{e}"
        );
        let labels: Vec<crate::domain::VehicleClass> = cols.label("s").unwrap();
        assert_eq!(labels.len(), 2);
    }
}
