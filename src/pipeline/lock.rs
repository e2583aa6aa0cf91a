//! The run lock of an output folder: one run at a time writes a folder. The lock is an advisory
//! `flock` on a file beside the folder (`.<name>.fsm-lock`, beside rather than inside because a
//! run replaces the folder as a whole), holding the holder's PID, start time and command line for
//! the messages of whoever waits. The kernel releases the lock when its holder dies, so a lock
//! file left by a killed run is stale by construction and the next run takes it over (and says
//! so); a clean exit removes the file.

use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read, Seek, Write};
use std::path::{Path, PathBuf};

use super::error::PipelineError;

/// A held run lock; dropping it releases the lock and removes the file.
#[derive(Debug)]
pub(crate) struct RunLock {
    path: PathBuf,
    file: File,
}

/// What a lock file says about its holder.
#[derive(Debug, Clone, Default, PartialEq)]
pub(crate) struct Holder {
    pub(crate) pid: Option<u32>,
    pub(crate) started: Option<String>,
    pub(crate) command: Option<String>,
}

impl Holder {
    fn parse(text: &str) -> Holder {
        let mut h = Holder::default();
        for line in text.lines() {
            let Some((k, v)) = line.split_once('=') else {
                continue;
            };
            let v = v.trim().trim_matches('"').to_string();
            match k.trim() {
                "pid" => h.pid = v.parse().ok(),
                "started" => h.started = Some(v),
                "command" => h.command = Some(v),
                _ => {}
            }
        }
        h
    }

    fn describe(&self) -> String {
        let pid = self
            .pid
            .map_or("an unknown process".to_string(), |p| format!("PID {p}"));
        match &self.started {
            Some(s) => format!("{pid} (started {s})"),
            None => pid,
        }
    }
}

/// How to behave when another run holds the lock.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Wait {
    /// Wait for it, saying so once on stderr.
    Wait,
    /// Fail at once with an error naming the holder.
    NoWait,
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> PipelineError + '_ {
    move |source| PipelineError::Io {
        path: path.to_path_buf(),
        source,
    }
}

#[cfg(unix)]
fn same_file(a: &std::fs::Metadata, b: &std::fs::Metadata) -> bool {
    use std::os::unix::fs::MetadataExt;
    a.dev() == b.dev() && a.ino() == b.ino()
}

#[cfg(not(unix))]
fn same_file(_: &std::fs::Metadata, _: &std::fs::Metadata) -> bool {
    true
}

/// Whether a process with this PID is running (on Unix; elsewhere: unknown, so assumed).
pub(crate) fn process_alive(pid: u32) -> bool {
    #[cfg(unix)]
    {
        let Ok(pid) = libc::pid_t::try_from(pid) else {
            return false;
        };
        // SAFETY: kill with signal 0 only checks that the process exists.
        let r = unsafe { libc::kill(pid, 0) };
        r == 0 || std::io::Error::last_os_error().raw_os_error() == Some(libc::EPERM)
    }
    #[cfg(not(unix))]
    {
        let _ = pid;
        true
    }
}

/// Seconds since the Unix epoch as an ISO 8601 UTC timestamp, `2025-06-30T14:03:09Z`.
pub(crate) fn iso_utc(unix_s: u64) -> String {
    let days = (unix_s / 86_400) as i64;
    let secs = unix_s % 86_400;
    // Howard Hinnant's days-to-civil algorithm.
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}Z",
        secs / 3600,
        secs % 3600 / 60,
        secs % 60
    )
}

/// Now, as [`iso_utc`].
pub(crate) fn now_iso() -> String {
    iso_utc(unix_now())
}

pub(crate) fn unix_now() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0)
}

impl RunLock {
    #[cfg(test)]
    fn path(&self) -> &Path {
        &self.path
    }

    /// Take the lock of the output folder `live` (the lock file is its sibling).
    pub(crate) fn acquire(
        lock_path: &Path,
        live: &Path,
        wait: Wait,
    ) -> Result<RunLock, PipelineError> {
        let mut said_waiting = false;
        loop {
            let mut file = OpenOptions::new()
                .read(true)
                .write(true)
                .create(true)
                .truncate(false)
                .open(lock_path)
                .map_err(io(lock_path))?;
            match file.try_lock() {
                Ok(()) => {}
                Err(TryLockError::WouldBlock) => {
                    let holder = read_holder(&mut file);
                    match wait {
                        Wait::NoWait => {
                            return Err(PipelineError::Locked {
                                dir: live.to_path_buf(),
                                lock: lock_path.to_path_buf(),
                                holder: holder.describe(),
                            })
                        }
                        Wait::Wait => {
                            if !said_waiting {
                                eprintln!(
                                    "waiting: another fsm run, {}, is writing {} (lock {}); \
                                     this run starts when it ends (--no-wait fails instead)",
                                    holder.describe(),
                                    live.display(),
                                    lock_path.display()
                                );
                                said_waiting = true;
                            }
                            file.lock().map_err(io(lock_path))?;
                        }
                    }
                }
                Err(TryLockError::Error(e)) => {
                    // A file system without flock: say that runs are not protected and go on.
                    eprintln!(
                        "warning: cannot lock {} ({e}); concurrent runs into {} are not prevented",
                        lock_path.display(),
                        live.display()
                    );
                }
            }
            // The holder we waited for removes the file before releasing it: a lock on a file
            // no longer at the path protects nothing, so start over.
            let (Ok(mine), Ok(now)) = (file.metadata(), std::fs::metadata(lock_path)) else {
                continue;
            };
            if !same_file(&mine, &now) {
                continue;
            }
            let previous = read_holder(&mut file);
            if previous.pid.is_some() && previous.pid != Some(std::process::id()) {
                let state = match previous.pid {
                    Some(p) if process_alive(p) => "which no longer holds it",
                    _ => "which is no longer running",
                };
                eprintln!(
                    "note: taking over the stale lock on {} left by {}, {state}",
                    live.display(),
                    previous.describe()
                );
            }
            let command: Vec<String> = std::env::args().collect();
            let text = format!(
                "pid = {}\nstarted = \"{}\"\ncommand = \"{}\"\n",
                std::process::id(),
                now_iso(),
                command.join(" ").replace('"', "'")
            );
            file.set_len(0).map_err(io(lock_path))?;
            file.rewind().map_err(io(lock_path))?;
            file.write_all(text.as_bytes()).map_err(io(lock_path))?;
            file.sync_all().map_err(io(lock_path))?;
            return Ok(RunLock {
                path: lock_path.to_path_buf(),
                file,
            });
        }
    }
}

fn read_holder(file: &mut File) -> Holder {
    let mut text = String::new();
    if file.rewind().is_ok() && file.read_to_string(&mut text).is_ok() {
        Holder::parse(&text)
    } else {
        Holder::default()
    }
}

impl Drop for RunLock {
    fn drop(&mut self) {
        // Remove the file while still holding the lock (see `acquire`), then release it.
        let _ = std::fs::remove_file(&self.path);
        let _ = self.file.unlock();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iso_timestamps() {
        assert_eq!(iso_utc(0), "1970-01-01T00:00:00Z");
        assert_eq!(iso_utc(951_782_400), "2000-02-29T00:00:00Z");
        assert_eq!(iso_utc(1_767_225_599), "2025-12-31T23:59:59Z");
    }

    #[test]
    fn a_second_lock_fails_without_waiting_and_a_stale_file_is_taken_over() {
        let d = tempfile::tempdir().unwrap();
        let (lock, live) = (d.path().join(".out.fsm-lock"), d.path().join("out"));
        let held = RunLock::acquire(&lock, &live, Wait::NoWait).unwrap();
        let e = RunLock::acquire(&lock, &live, Wait::NoWait)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains(&format!("PID {}", std::process::id())) && e.contains("out"),
            "{e}"
        );
        drop(held);
        assert!(!lock.exists(), "a released lock removes its file");
        // A file left by a dead run (no flock held) is taken over.
        std::fs::write(
            &lock,
            "pid = 999999999\nstarted = \"2001-01-01T00:00:00Z\"\n",
        )
        .unwrap();
        let l = RunLock::acquire(&lock, &live, Wait::NoWait).unwrap();
        let text = std::fs::read_to_string(l.path()).unwrap();
        assert!(
            text.contains(&format!("pid = {}", std::process::id())),
            "{text}"
        );
    }
}
