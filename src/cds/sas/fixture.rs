//! SAS test fixtures built from CSV tables at run time (never committed): the CSV is written as
//! a Stata `.dta` by `polars-readstat-rs`'s writer and converted by Debian's `readstat` tool
//! (ReadStat, an independent C implementation), so the reader is checked against files it did
//! not write. Used by the tests and the read-speed benchmark.
//!
//! ReadStat 1.1.8 does not carry Stata's extended missing values `.a`–`.z` to SAS (SAS7BDAT
//! gets an untagged NaN, XPT a bogus finite number), so special missing values are planted
//! instead as sentinel numbers in the `.dta` and patched into their SAS encoding in the output:
//! SAS7BDAT `.X` is the little-endian double `0xFFFF_xx00_0000_0000` with `xx = !b'X'`, XPT `.X`
//! is the byte `X` followed by seven zero bytes. Each patch counts its replacements, so a
//! sentinel that also occurred elsewhere in the file would be an error, not a wrong fixture.

use polars::prelude::*;
use polars_readstat_rs::StataWriter;
use std::path::{Path, PathBuf};
use std::process::Command;

use super::missing::SasMissing;
use super::read::SasFormat;

/// Errors building a fixture (test support: the message is what matters).
#[derive(Debug, thiserror::Error)]
#[error("SAS fixture {path}: {message}")]
pub struct FixtureError {
    pub(crate) path: PathBuf,
    pub(crate) message: String,
}

fn err(path: &Path, e: impl std::fmt::Display) -> FixtureError {
    FixtureError {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// The `readstat` command, if it is installed.
pub fn readstat_tool() -> Option<PathBuf> {
    let out = Command::new("readstat").arg("--version").output().ok()?;
    let text = String::from_utf8_lossy(&out.stdout);
    text.contains("ReadStat").then(|| PathBuf::from("readstat"))
}

/// A CSV export as the NHTSA exporter wrote it, typed by inference (`NA` and empty are null),
/// without the exporter's unnamed row-index column.
pub fn read_export_csv(path: &Path) -> Result<DataFrame, FixtureError> {
    let df = crate::delimited::read_frame(path, &["NA", ""]).map_err(|e| err(path, e))?;
    let keep: Vec<PlSmallStr> = df
        .get_column_names()
        .into_iter()
        .filter(|n| !n.is_empty())
        .cloned()
        .collect();
    df.select(keep).map_err(|e| err(path, e))
}

/// A cell to turn into a SAS special missing value: (column, row, code).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Plant {
    pub column: String,
    pub row: usize,
    pub code: SasMissing,
}

/// The sentinel number standing for `code` in the `.dta`: a negative integer no NASS variable
/// takes, exact in IEEE and IBM floating point.
fn sentinel(code: SasMissing) -> f64 {
    let k = code.letter().map_or(0, |c| c as u32);
    -(987_000_000.0 + f64::from(k))
}

/// SAS7BDAT little-endian bytes of a missing value.
fn sas7bdat_bytes(code: SasMissing) -> [u8; 8] {
    let tag = code.letter().map_or(b'.', |c| c as u8);
    (0xFFFF_0000_0000_0000u64 | (u64::from(!tag) << 40)).to_le_bytes()
}

/// IBM hexadecimal floating-point bytes of an integer-valued `v` (|v| < 2^56), as XPT stores it.
fn ibm_bytes(v: f64) -> [u8; 8] {
    let sign = if v < 0.0 { 0x80u8 } else { 0 };
    let m = v.abs() as u64;
    if m == 0 {
        return [0; 8];
    }
    let bits = 64 - m.leading_zeros();
    let exp = bits.div_ceil(4);
    let mantissa = m << (56 - 4 * exp);
    let mut out = [0u8; 8];
    out[0] = sign | (64 + exp as u8);
    out[1..].copy_from_slice(&mantissa.to_be_bytes()[1..]);
    out
}

fn xport_bytes(code: SasMissing) -> [u8; 8] {
    let mut out = [0u8; 8];
    out[0] = code.letter().map_or(b'.', |c| c as u8);
    out
}

/// Put the sentinels of `plants` into `df` (the columns become `f64`).
fn plant_sentinels(df: &mut DataFrame, plants: &[Plant]) -> Result<(), FixtureError> {
    let here = Path::new("(frame)");
    let mut names: Vec<&str> = plants.iter().map(|p| p.column.as_str()).collect();
    names.sort_unstable();
    names.dedup();
    for name in names {
        let c = df.column(name).map_err(|e| err(here, e))?;
        let mut v: Vec<Option<f64>> = c
            .cast(&DataType::Float64)
            .and_then(|c| c.f64().map(|a| a.iter().collect()))
            .map_err(|e| err(here, e))?;
        for p in plants.iter().filter(|p| p.column == name) {
            let cell = v
                .get_mut(p.row)
                .ok_or_else(|| err(here, format!("{name}: no row {}", p.row)))?;
            *cell = Some(sentinel(p.code));
        }
        df.with_column(Column::new(name.into(), v))
            .map_err(|e| err(here, e))?;
    }
    Ok(())
}

/// Replace each planted code's sentinel encoding in `bytes`; the count must match the plants.
fn patch(
    path: &Path,
    bytes: &mut [u8],
    plants: &[Plant],
    format: SasFormat,
) -> Result<(), FixtureError> {
    let mut codes: Vec<SasMissing> = plants.iter().map(|p| p.code).collect();
    codes.sort_unstable();
    codes.dedup();
    for code in codes {
        let (from, to) = match format {
            SasFormat::Sas7bdat => (sentinel(code).to_le_bytes(), sas7bdat_bytes(code)),
            SasFormat::Xport => (ibm_bytes(sentinel(code)), xport_bytes(code)),
        };
        let want = plants.iter().filter(|p| p.code == code).count();
        let mut found = 0;
        let mut i = 0;
        while i + 8 <= bytes.len() {
            if bytes[i..i + 8] == from {
                bytes[i..i + 8].copy_from_slice(&to);
                found += 1;
                i += 8;
            } else {
                i += 1;
            }
        }
        if found != want {
            return Err(err(
                path,
                format!("planted {want} × {code} but found {found} sentinels to patch"),
            ));
        }
    }
    Ok(())
}

/// Write `df` as `out` (`.sas7bdat` or `.xpt`, by extension) through a `.dta` and `readstat`,
/// with `plants` turned into SAS special missing values.
pub fn write_sas(
    tool: &Path,
    df: &DataFrame,
    out: &Path,
    plants: &[Plant],
) -> Result<(), FixtureError> {
    let format = SasFormat::of(out).ok_or_else(|| err(out, "not a .sas7bdat or .xpt name"))?;
    let mut df = df.clone();
    plant_sentinels(&mut df, plants)?;
    let dta = out.with_extension("fixture.dta");
    StataWriter::new(&dta)
        .write_df(&df)
        .map_err(|e| err(&dta, e))?;
    // `readstat` picks the output format by a lower-case extension and exits 0 after printing
    // its usage for anything else, so it writes a lower-case temporary that is then renamed.
    let tmp = out.with_extension(match format {
        SasFormat::Sas7bdat => "fixture.sas7bdat",
        SasFormat::Xport => "fixture.xpt",
    });
    for p in [out, tmp.as_path()] {
        if p.exists() {
            std::fs::remove_file(p).map_err(|e| err(p, e))?;
        }
    }
    let run = Command::new(tool)
        .arg(&dta)
        .arg(&tmp)
        .output()
        .map_err(|e| err(out, format!("cannot run {}: {e}", tool.display())))?;
    if !run.status.success() || !tmp.is_file() {
        return Err(err(
            out,
            format!(
                "readstat failed: {}{}",
                String::from_utf8_lossy(&run.stdout),
                String::from_utf8_lossy(&run.stderr)
            ),
        ));
    }
    std::fs::remove_file(&dta).map_err(|e| err(&dta, e))?;
    std::fs::rename(&tmp, out).map_err(|e| err(out, e))?;
    if !plants.is_empty() {
        let mut bytes = std::fs::read(out).map_err(|e| err(out, e))?;
        patch(out, &mut bytes, plants, format)?;
        std::fs::write(out, bytes).map_err(|e| err(out, e))?;
    }
    Ok(())
}

/// Convert the CSV export `csv` to `out` (see [`write_sas`]).
pub fn convert_csv(
    tool: &Path,
    csv: &Path,
    out: &Path,
    plants: &[Plant],
) -> Result<(), FixtureError> {
    write_sas(tool, &read_export_csv(csv)?, out, plants)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ibm_encoding_of_integers() {
        // 1.0 = 0x41 10 00.., 100 = 0x42 64 00.., -118.625 is not integral; -987000085 checked
        // by decoding: value = mantissa / 2^56 * 16^(exp-64).
        assert_eq!(ibm_bytes(1.0), [0x41, 0x10, 0, 0, 0, 0, 0, 0]);
        assert_eq!(ibm_bytes(100.0), [0x42, 0x64, 0, 0, 0, 0, 0, 0]);
        let b = ibm_bytes(sentinel(SasMissing::parse(".U").unwrap()));
        let mantissa = u64::from_be_bytes([0, b[1], b[2], b[3], b[4], b[5], b[6], b[7]]);
        let exp = i32::from(b[0] & 0x7f) - 64;
        let v = mantissa as f64 / 2f64.powi(56) * 16f64.powi(exp);
        assert_eq!(b[0] & 0x80, 0x80);
        assert_eq!(-v, sentinel(SasMissing::parse(".U").unwrap()));
    }

    #[test]
    fn sas7bdat_missing_bytes_decode_as_sas_does() {
        // Type byte (bits 40–47) is the complement of the code: `.` → 0xD1, `.A` → 0xBE.
        let bits = |c: &str| u64::from_le_bytes(sas7bdat_bytes(SasMissing::parse(c).unwrap()));
        assert_eq!((bits(".") >> 40) & 0xFF, 0xD1);
        assert_eq!((bits(".A") >> 40) & 0xFF, 0xBE);
        assert!(f64::from_bits(bits(".Z")).is_nan());
    }
}
