//! Run-level atomicity: a run writes into a staging folder beside its output folder and the two
//! are swapped when the run has finished, so the output folder always holds one whole run — the
//! last finished one — whose manifest matches every file, whatever kills a run and when.
//!
//! - **Begin** (under the [run lock](super::lock)): recover from an interrupted run (below),
//!   remove orphan `*.partial` files, and build the staging folder `.<name>.fsm-staging` as a
//!   hard-link copy of the output folder (so unchanged stages are reused and nothing the folder
//!   held is lost; files are only ever replaced by rename, never written in place, so the links
//!   cannot change the committed run).
//! - **Commit**: mark the staging folder complete (`.fsm-ready`), then exchange it with the output
//!   folder in one `renameat2(RENAME_EXCHANGE)` (Linux), and remove what is now the old run.
//!   Where the exchange is not available: rename the output folder to `.<name>.fsm-old`, rename
//!   the staging folder into place, remove the old one.
//! - **Recovery**: a leftover staging folder is an unfinished run or the old run after an
//!   exchange; it is removed, unless the output folder is missing (a fallback swap cut between
//!   its renames): then a complete staging folder is moved into place, or else the old folder
//!   is moved back.
//! - **Abort**: a run that fails removes its staging folder; the output folder is untouched.

use std::path::{Path, PathBuf};

use crate::layout;

use super::error::PipelineError;
use super::lock::{RunLock, Wait};

/// Marker of a staging folder whose run has finished (written last, before the swap).
pub(crate) const READY: &str = ".fsm-ready";
/// Files that mark a folder as written by fsm.
const MARKERS: [&str; 2] = [layout::MANIFEST, layout::STATE];

fn io(path: &Path) -> impl Fn(std::io::Error) -> PipelineError + '_ {
    move |source| PipelineError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// An output folder being rewritten by one run.
#[derive(Debug)]
pub(crate) struct Transaction {
    live: PathBuf,
    staging: PathBuf,
    old: PathBuf,
    committed: bool,
    // Held for its `Drop`, which comes last: the lock outlives the staging folder's removal.
    _lock: RunLock,
}

/// The sibling path `.<name>.<suffix>` of `live`.
fn sibling(live: &Path, suffix: &str) -> PathBuf {
    let name = live
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".into());
    live.with_file_name(format!(".{name}.{suffix}"))
}

/// Check that `dir` can be an output folder: no part of the path is a file. Returns the folder
/// with its parent made absolute and symbolic links resolved (the swap renames the real folder).
pub(crate) fn output_path(dir: &Path) -> Result<PathBuf, PipelineError> {
    let not_a_folder = |file: &Path| PipelineError::OutputPath {
        dir: dir.to_path_buf(),
        file: file.to_path_buf(),
    };
    for a in dir.ancestors().filter(|a| !a.as_os_str().is_empty()) {
        match std::fs::metadata(a) {
            Ok(m) if m.is_dir() => break,
            Ok(_) => return Err(not_a_folder(a)),
            Err(_) => continue,
        }
    }
    let name = dir.file_name().ok_or_else(|| PipelineError::Stage {
        stage: "output".into(),
        message: format!(
            "{}: the output folder needs a name (not `/`, `.` or `..`)",
            dir.display()
        ),
    })?;
    let parent = match dir.parent().filter(|p| !p.as_os_str().is_empty()) {
        Some(p) => p.to_path_buf(),
        None => PathBuf::from("."),
    };
    std::fs::create_dir_all(&parent).map_err(io(&parent))?;
    let parent = std::fs::canonicalize(&parent).map_err(io(&parent))?;
    let live = parent.join(name);
    match std::fs::symlink_metadata(&live) {
        Ok(m) if m.file_type().is_symlink() => {
            std::fs::canonicalize(&live).map_err(|_| not_a_folder(&live))
        }
        _ => Ok(live),
    }
}

impl Transaction {
    /// Lock `live` and prepare its staging folder.
    pub(crate) fn begin(live: &Path, wait: Wait) -> Result<Transaction, PipelineError> {
        let live = output_path(live)?;
        if live.exists() && !live.is_dir() {
            return Err(PipelineError::OutputPath {
                dir: live.clone(),
                file: live.clone(),
            });
        }
        let lock = RunLock::acquire(&sibling(&live, "fsm-lock"), &live, wait)?;
        let tx = Transaction {
            staging: sibling(&live, "fsm-staging"),
            old: sibling(&live, "fsm-old"),
            live,
            committed: false,
            _lock: lock,
        };
        tx.recover()?;
        if tx.live.is_dir() {
            check_adoptable(&tx.live)?;
            remove_partials(&tx.live)?;
        }
        std::fs::create_dir(&tx.staging).map_err(io(&tx.staging))?;
        if tx.live.is_dir() {
            link_tree(&tx.live, &tx.staging)?;
        }
        Ok(tx)
    }

    /// Where this run writes.
    pub(crate) fn staging(&self) -> &Path {
        &self.staging
    }

    /// Finish an interrupted run's swap or discard its leftovers.
    fn recover(&self) -> Result<(), PipelineError> {
        let live_there = self.live.exists();
        if !live_there && self.staging.join(READY).is_file() {
            eprintln!(
                "note: completing the interrupted commit of the last run into {}",
                self.live.display()
            );
            std::fs::rename(&self.staging, &self.live).map_err(io(&self.live))?;
        } else if !live_there && self.old.is_dir() {
            eprintln!(
                "note: restoring {} from the interrupted commit of the last run",
                self.live.display()
            );
            std::fs::rename(&self.old, &self.live).map_err(io(&self.live))?;
        }
        for leftover in [&self.staging, &self.old] {
            if leftover.exists() {
                eprintln!(
                    "note: removing {} left by an interrupted run",
                    leftover.display()
                );
                std::fs::remove_dir_all(leftover).map_err(io(leftover))?;
            }
        }
        let _ = std::fs::remove_file(self.live.join(READY));
        Ok(())
    }

    /// Make the staging folder the output folder.
    pub(crate) fn commit(mut self) -> Result<PathBuf, PipelineError> {
        let ready = self.staging.join(READY);
        crate::table::write_text(&ready, "finished\n")?;
        if self.live.exists() {
            if !exchange(&self.staging, &self.live) {
                std::fs::rename(&self.live, &self.old).map_err(io(&self.old))?;
                std::fs::rename(&self.staging, &self.live).map_err(io(&self.live))?;
                std::fs::remove_dir_all(&self.old).map_err(io(&self.old))?;
            }
        } else {
            std::fs::rename(&self.staging, &self.live).map_err(io(&self.live))?;
        }
        self.committed = true;
        let _ = std::fs::remove_file(self.live.join(READY));
        // After an exchange the old run sits at the staging path.
        if self.staging.exists() {
            std::fs::remove_dir_all(&self.staging).map_err(io(&self.staging))?;
        }
        sync_dir(self.live.parent());
        Ok(self.live.clone())
    }
}

impl Drop for Transaction {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_dir_all(&self.staging);
        }
    }
}

/// Swap two folders atomically; false when the system cannot (the caller falls back).
fn exchange(a: &Path, b: &Path) -> bool {
    #[cfg(target_os = "linux")]
    {
        use std::ffi::CString;
        use std::os::unix::ffi::OsStrExt;
        let (Ok(ca), Ok(cb)) = (
            CString::new(a.as_os_str().as_bytes()),
            CString::new(b.as_os_str().as_bytes()),
        ) else {
            return false;
        };
        // SAFETY: two valid NUL-terminated paths; renameat2 only reads them.
        let r = unsafe {
            libc::syscall(
                libc::SYS_renameat2,
                libc::AT_FDCWD,
                ca.as_ptr(),
                libc::AT_FDCWD,
                cb.as_ptr(),
                libc::RENAME_EXCHANGE,
            )
        };
        r == 0
    }
    #[cfg(not(target_os = "linux"))]
    {
        let _ = (a, b);
        false
    }
}

fn sync_dir(dir: Option<&Path>) {
    if let Some(d) = dir {
        if let Ok(f) = std::fs::File::open(d) {
            let _ = f.sync_all();
        }
    }
}

/// A folder fsm did not write is replaced only if it holds nothing but files: a run carries
/// them over, but a tree of folders (a home directory, say) is not ours to swap.
fn check_adoptable(live: &Path) -> Result<(), PipelineError> {
    if MARKERS.iter().any(|m| live.join(m).is_file()) {
        return Ok(());
    }
    let entries = std::fs::read_dir(live).map_err(io(live))?;
    for e in entries.flatten() {
        if e.file_type().map(|t| t.is_dir()).unwrap_or(false) {
            return Err(PipelineError::ForeignOutput {
                dir: live.to_path_buf(),
                sub: e.path(),
            });
        }
    }
    Ok(())
}

/// Whether a file name is a temporary file of an interrupted write (`table::OutputSet`).
pub(crate) fn is_partial(name: &str) -> bool {
    name.starts_with('.') && name.ends_with(".partial")
}

/// Remove orphan temporary files under `dir` (no run writes there while we hold the lock).
fn remove_partials(dir: &Path) -> Result<(), PipelineError> {
    for e in std::fs::read_dir(dir).map_err(io(dir))?.flatten() {
        let path = e.path();
        let ty = e.file_type().map_err(io(&path))?;
        if ty.is_dir() {
            remove_partials(&path)?;
        } else if is_partial(&e.file_name().to_string_lossy()) {
            std::fs::remove_file(&path).map_err(io(&path))?;
        }
    }
    Ok(())
}

/// Recreate the tree `from` under `to` (an existing empty folder) with hard links to its files
/// (copies where the file system has no hard links), leaving out commit markers.
fn link_tree(from: &Path, to: &Path) -> Result<(), PipelineError> {
    for e in std::fs::read_dir(from).map_err(io(from))?.flatten() {
        let (src, name) = (e.path(), e.file_name());
        let dest = to.join(&name);
        let ty = e.file_type().map_err(io(&src))?;
        if ty.is_dir() {
            std::fs::create_dir(&dest).map_err(io(&dest))?;
            link_tree(&src, &dest)?;
        } else if ty.is_symlink() {
            let target = std::fs::read_link(&src).map_err(io(&src))?;
            #[cfg(unix)]
            std::os::unix::fs::symlink(&target, &dest).map_err(io(&dest))?;
            #[cfg(not(unix))]
            std::fs::copy(&src, &dest).map_err(io(&dest))?;
        } else if name != READY && std::fs::hard_link(&src, &dest).is_err() {
            std::fs::copy(&src, &dest).map_err(io(&dest))?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn files(dir: &Path) -> Vec<String> {
        let mut out = Vec::new();
        for e in walk(dir) {
            out.push(e.strip_prefix(dir).unwrap().to_string_lossy().into_owned());
        }
        out.sort();
        out
    }

    fn walk(dir: &Path) -> Vec<PathBuf> {
        let mut out = Vec::new();
        for e in std::fs::read_dir(dir).unwrap().flatten() {
            if e.path().is_dir() {
                out.extend(walk(&e.path()));
            } else {
                out.push(e.path());
            }
        }
        out
    }

    #[test]
    fn a_run_lands_whole_or_not_at_all() {
        let d = tempfile::tempdir().unwrap();
        let live = d.path().join("out");
        std::fs::create_dir_all(live.join("sub")).unwrap();
        std::fs::write(live.join(layout::MANIFEST), "{}").unwrap();
        std::fs::write(live.join("a.txt"), "old a").unwrap();
        std::fs::write(live.join("sub/b.txt"), "old b").unwrap();
        std::fs::write(live.join(".a.txt.123.partial"), "junk").unwrap();

        // A run that fails changes nothing and leaves no staging folder.
        let tx = Transaction::begin(&live, Wait::NoWait).unwrap();
        crate::table::write_text(tx.staging().join("a.txt"), "new a").unwrap();
        drop(tx);
        assert_eq!(
            std::fs::read_to_string(live.join("a.txt")).unwrap(),
            "old a"
        );
        assert!(!sibling(&live, "fsm-staging").exists());
        assert!(!live.join(".a.txt.123.partial").exists(), "orphan removed");

        // A run that commits replaces the folder as a whole; files it did not touch are kept.
        let tx = Transaction::begin(&live, Wait::NoWait).unwrap();
        crate::table::write_text(tx.staging().join("a.txt"), "new a").unwrap();
        crate::table::write_text(tx.staging().join("c.txt"), "new c").unwrap();
        tx.commit().unwrap();
        assert_eq!(
            std::fs::read_to_string(live.join("a.txt")).unwrap(),
            "new a"
        );
        assert_eq!(
            files(&live),
            vec!["a.txt", "c.txt", "manifest.json", "sub/b.txt"]
        );
        let leftovers: Vec<_> = std::fs::read_dir(d.path())
            .unwrap()
            .flatten()
            .map(|e| e.file_name())
            .collect();
        assert_eq!(leftovers, vec![std::ffi::OsString::from("out")]);
    }

    #[test]
    fn an_interrupted_fallback_swap_is_completed_or_rolled_back() {
        for complete in [true, false] {
            let d = tempfile::tempdir().unwrap();
            let live = d.path().join("out");
            let (staging, old) = (sibling(&live, "fsm-staging"), sibling(&live, "fsm-old"));
            // Killed between the fallback's two renames: no output folder, the old run beside.
            std::fs::create_dir_all(&old).unwrap();
            std::fs::write(old.join("x"), "old").unwrap();
            std::fs::create_dir_all(&staging).unwrap();
            std::fs::write(staging.join("x"), "new").unwrap();
            if complete {
                std::fs::write(staging.join(READY), "").unwrap();
            }
            let tx = Transaction::begin(&live, Wait::NoWait).unwrap();
            drop(tx);
            let want = if complete { "new" } else { "old" };
            assert_eq!(std::fs::read_to_string(live.join("x")).unwrap(), want);
            assert!(!staging.exists() && !old.exists() && !live.join(READY).exists());
        }
    }

    #[test]
    fn an_output_below_a_file_or_over_a_foreign_tree_is_refused() {
        let d = tempfile::tempdir().unwrap();
        std::fs::write(d.path().join("f"), "").unwrap();
        let e = Transaction::begin(&d.path().join("f/out"), Wait::NoWait)
            .unwrap_err()
            .to_string();
        assert!(e.contains("is a file"), "{e}");
        std::fs::create_dir_all(d.path().join("home/docs")).unwrap();
        let e = Transaction::begin(&d.path().join("home"), Wait::NoWait)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("docs") && e.contains("not written by fsm"),
            "{e}"
        );
    }
}
