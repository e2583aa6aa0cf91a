//! Per-year folders as NHTSA distributes NASS CDS: one folder per accident year whose name holds
//! the year (`2005`, `CDS2005`, `NASS CDS 2005`, …), with the tables as `GV.SAS7BDAT`,
//! `oa.xpt`, `gv2005.csv`, … directly in it or in subfolders (e.g. `2005/Unformatted/`).
//! Names are matched case-insensitively; the flat `gvYYYY.ext` files beside the year folders
//! are found by [`super::find_files`] itself, which also keeps those of this folder walk that a
//! reader handles.

use std::path::{Path, PathBuf};

use super::TableKind;
use crate::cds::CdsError;

/// How deep below a year folder tables are looked for (the folder itself is depth 0).
pub(crate) const MAX_DEPTH: usize = 3;

/// A table file in a year folder.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct YearFolderFile {
    pub(crate) table: TableKind,
    pub(crate) year: u16,
    pub(crate) path: PathBuf,
    /// Lower-case extension, without the dot.
    pub(crate) extension: String,
}

/// The accident year a folder name stands for: its one 4-digit run of digits, if in `years`.
pub(crate) fn folder_year(name: &str, years: &[u16]) -> Option<u16> {
    let runs: Vec<&str> = name
        .split(|c: char| !c.is_ascii_digit())
        .filter(|r| r.len() == 4)
        .collect();
    match runs.as_slice() {
        [one] => one.parse().ok().filter(|y| years.contains(y)),
        _ => None,
    }
}

/// The table of a file name inside the folder of `year`: `gv.ext` or `gv<year>.ext`.
pub(crate) fn table_in_folder(name: &str, year: u16) -> Option<(TableKind, String)> {
    let lower = name.to_ascii_lowercase();
    let (stem, ext) = lower.rsplit_once('.')?;
    let prefix = stem.get(..2)?;
    let rest = stem.get(2..)?;
    if !(rest.is_empty() || rest == year.to_string()) {
        return None;
    }
    let table = TableKind::ALL.into_iter().find(|t| t.name() == prefix)?;
    Some((table, ext.to_string()))
}

/// Every table file in the year folders of `dir` for `years` (any extension: the caller keeps
/// those a reader handles).
pub(crate) fn year_folder_files(
    dir: &Path,
    years: &[u16],
) -> Result<Vec<YearFolderFile>, CdsError> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(|e| CdsError::io(dir, e))? {
        let entry = entry.map_err(|e| CdsError::io(dir, e))?;
        let path = entry.path();
        let Some(year) = entry
            .file_name()
            .to_str()
            .and_then(|n| folder_year(n, years))
        else {
            continue;
        };
        if path.is_dir() {
            walk(&path, year, 0, &mut out)?;
        }
    }
    Ok(out)
}

fn walk(
    dir: &Path,
    year: u16,
    depth: usize,
    out: &mut Vec<YearFolderFile>,
) -> Result<(), CdsError> {
    for entry in std::fs::read_dir(dir).map_err(|e| CdsError::io(dir, e))? {
        let entry = entry.map_err(|e| CdsError::io(dir, e))?;
        let path = entry.path();
        let Some(name) = entry.file_name().to_str().map(str::to_string) else {
            continue;
        };
        if path.is_dir() {
            if depth < MAX_DEPTH {
                walk(&path, year, depth + 1, out)?;
            }
        } else if let Some((table, extension)) = table_in_folder(&name, year) {
            out.push(YearFolderFile {
                table,
                year,
                path,
                extension,
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn year_folder_names() {
        let y = [2005, 2006];
        assert_eq!(folder_year("2005", &y), Some(2005));
        assert_eq!(folder_year("CDS2006", &y), Some(2006));
        assert_eq!(folder_year("NASS CDS 2005 SAS", &y), Some(2005));
        assert_eq!(folder_year("2007", &y), None);
        assert_eq!(folder_year("2005-2006", &y), None);
        assert_eq!(folder_year("20051", &y), None);
        assert_eq!(folder_year("sample", &y), None);
    }

    #[test]
    fn table_names_in_a_year_folder() {
        let t = |n: &str| table_in_folder(n, 2005);
        assert_eq!(t("GV.SAS7BDAT"), Some((TableKind::Gv, "sas7bdat".into())));
        assert_eq!(t("oa.xpt"), Some((TableKind::Oa, "xpt".into())));
        assert_eq!(t("Ve2005.csv"), Some((TableKind::Ve, "csv".into())));
        assert_eq!(t("ve2006.csv"), None);
        assert_eq!(t("accident.sas7bdat"), None);
        assert_eq!(t("gvx.sas7bdat"), None);
        assert_eq!(t("gv"), None);
    }

    #[test]
    fn nested_folders_are_walked_to_a_limit() {
        let d = tempfile::tempdir().unwrap();
        let deep = d.path().join("CDS2005").join("SAS").join("Unformatted");
        std::fs::create_dir_all(&deep).unwrap();
        std::fs::write(deep.join("GV.SAS7BDAT"), "x").unwrap();
        std::fs::write(d.path().join("CDS2005").join("readme.txt"), "x").unwrap();
        let too_deep = d.path().join("2006/a/b/c/d");
        std::fs::create_dir_all(&too_deep).unwrap();
        std::fs::write(too_deep.join("gv.xpt"), "x").unwrap();
        let f = year_folder_files(d.path(), &[2005, 2006]).unwrap();
        assert_eq!(f.len(), 1, "{f:?}");
        assert_eq!((f[0].table, f[0].year), (TableKind::Gv, 2005));
        assert_eq!(f[0].path, deep.join("GV.SAS7BDAT"));
    }
}
