//! The content-addressed cache of a stage's outputs, shared between run folders. The vehicle
//! and occupant stages use it: their simulations and training depend on the vehicle models, the
//! surrogate table, the design, the grid and the code, never on the accident years, so a run on
//! other years or into another folder copies their outputs instead of producing them again.
//!
//! An entry is the folder `<cache>/<stage>/<fingerprint>/`: the stage's outputs under their run
//! folder names and [`ENTRY`] (their hashes and the run that produced them). It appears only by
//! renaming a complete temporary folder into place, and is used only when every file hashes as
//! [`ENTRY`] says; anything else is ignored with a notice and replaced.
//!
//! Where: `$FSM_CACHE_DIR` when set, else `.cache/` beside the output folder (for the default
//! `derived/<name>`, `derived/.cache/`). Beside the run folder it is on the same file system (an
//! entry lands by one rename), it goes with `derived/`, the folders of one project share it, and
//! a test's temporary folder has its own — a user-wide cache would let one test's or checkout's
//! runs change what another reports.

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};

use super::runner::FileEntry;

/// The index of an entry, written last.
pub(crate) const ENTRY: &str = "entry.json";

/// What an entry records.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub(crate) struct Entry {
    pub(crate) stage: String,
    pub(crate) fingerprint: String,
    /// Start of the run that produced the outputs (ISO 8601 UTC) and the stage's seconds there.
    pub(crate) produced_at: Option<String>,
    pub(crate) seconds: f64,
    /// Paths relative to the run folder (and to the entry).
    pub(crate) outputs: Vec<FileEntry>,
}

/// The cache folder of a run writing into `output_dir`.
pub(crate) fn root_for(output_dir: &Path) -> Option<PathBuf> {
    if let Some(d) = std::env::var_os("FSM_CACHE_DIR").filter(|d| !d.is_empty()) {
        return Some(PathBuf::from(d));
    }
    let abs = std::path::absolute(output_dir).ok()?;
    Some(abs.parent()?.join(".cache"))
}

/// What a look-up found.
pub(crate) enum Lookup {
    /// A whole entry: its index and every output's bytes, each checked against its hash.
    Hit(Entry, Vec<(String, Vec<u8>)>),
    Miss,
    /// An entry that must not be used, and why.
    Bad(String),
}

fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// Look up the entry in `dir` for `stage` with `fingerprint`.
pub(crate) fn lookup(dir: &Path, stage: &str, fingerprint: &str) -> Lookup {
    if !dir.exists() {
        return Lookup::Miss;
    }
    let index = match std::fs::read(dir.join(ENTRY)) {
        Ok(b) => b,
        Err(e) => return Lookup::Bad(format!("no readable {ENTRY} ({e})")),
    };
    let entry: Entry = match serde_json::from_slice(&index) {
        Ok(e) => e,
        Err(e) => return Lookup::Bad(format!("{ENTRY} does not parse ({e})")),
    };
    if entry.stage != stage || entry.fingerprint != fingerprint {
        return Lookup::Bad(format!(
            "{ENTRY} names stage {} with fingerprint {}",
            entry.stage, entry.fingerprint
        ));
    }
    if entry.outputs.is_empty() {
        return Lookup::Bad(format!("{ENTRY} lists no outputs"));
    }
    let mut files = Vec::with_capacity(entry.outputs.len());
    for o in &entry.outputs {
        let rel = Path::new(&o.path);
        // an index naming a file outside its entry is not one this code wrote
        if rel.is_absolute()
            || rel
                .components()
                .any(|c| !matches!(c, std::path::Component::Normal(_)))
        {
            return Lookup::Bad(format!("{ENTRY} lists the path {}", o.path));
        }
        let bytes = match std::fs::read(dir.join(rel)) {
            Ok(b) => b,
            Err(e) => return Lookup::Bad(format!("{}: {e}", o.path)),
        };
        if bytes.len() as u64 != o.bytes || sha256_hex(&bytes) != o.sha256 {
            return Lookup::Bad(format!("{} does not hash as {ENTRY} says", o.path));
        }
        files.push((o.path.clone(), bytes));
    }
    Lookup::Hit(entry, files)
}

/// Store `entry` with the outputs read from the run folder `from` as the entry folder `dir`:
/// written into a temporary sibling, then renamed into place. An entry already there that
/// [`lookup`] accepts stays (another run stored the same outputs); an unusable one is replaced.
pub(crate) fn store(dir: &Path, entry: &Entry, from: &Path) -> Result<(), String> {
    let parent = dir
        .parent()
        .ok_or_else(|| format!("{}: no parent folder", dir.display()))?;
    std::fs::create_dir_all(parent).map_err(|e| format!("{}: {e}", parent.display()))?;
    let name = dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let stamp = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    let tmp = parent.join(format!(".{name}.{}.{stamp}.partial", std::process::id()));
    let written = (|| -> Result<(), String> {
        for o in &entry.outputs {
            let src = from.join(&o.path);
            let dst = tmp.join(&o.path);
            if let Some(d) = dst.parent() {
                std::fs::create_dir_all(d).map_err(|e| format!("{}: {e}", d.display()))?;
            }
            std::fs::copy(&src, &dst).map_err(|e| format!("{}: {e}", src.display()))?;
        }
        let json = serde_json::to_vec_pretty(entry).map_err(|e| e.to_string())?;
        std::fs::write(tmp.join(ENTRY), json).map_err(|e| format!("{}: {e}", tmp.display()))
    })();
    if let Err(e) = written {
        let _ = std::fs::remove_dir_all(&tmp);
        return Err(e);
    }
    if dir.exists() {
        if matches!(
            lookup(dir, &entry.stage, &entry.fingerprint),
            Lookup::Hit(..)
        ) {
            let _ = std::fs::remove_dir_all(&tmp);
            return Ok(());
        }
        // Out of the way by rename first, so no reader sees it half removed.
        let doomed = parent.join(format!(".{name}.{}.{stamp}.stale", std::process::id()));
        if std::fs::rename(dir, &doomed).is_ok() {
            let _ = std::fs::remove_dir_all(&doomed);
        }
    }
    match std::fs::rename(&tmp, dir) {
        Ok(()) => Ok(()),
        Err(e) => {
            let _ = std::fs::remove_dir_all(&tmp);
            // another run landed the same entry first
            if matches!(
                lookup(dir, &entry.stage, &entry.fingerprint),
                Lookup::Hit(..)
            ) {
                Ok(())
            } else {
                Err(format!("{}: {e}", dir.display()))
            }
        }
    }
}
