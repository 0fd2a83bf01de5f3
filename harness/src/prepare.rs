//! What the launcher checks before it starts anything: the task (with the
//! simulator's own validator, [`sim::prepare_task`]), the command-line
//! values, and the output folder (writable, and not in use by another live
//! run). A refusal is a [`BadInput`] naming the field, flag or path; the
//! `elhplan` binary exits with code 2 on it and leaves no file behind.

use crate::spec::{EpisodeSpec, TaskRef};
use shared_types::task::TaskSpec;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// A task file, flag value or output path the run cannot use.
#[derive(Debug, Error)]
#[error("{0}")]
pub struct BadInput(pub String);

impl TaskRef {
    /// The simulator's name for the same task.
    pub fn source(&self) -> sim::TaskSource<'_> {
        match self {
            TaskRef::File(p) => sim::TaskSource::File(p),
            TaskRef::Site(p) => sim::TaskSource::Site(p),
            TaskRef::Suite { suite, index } => sim::TaskSource::Suite(*suite, *index),
        }
    }
}

/// A speed-up the run can keep: finite, above 0, and in realtime at most
/// [`shared_types::physical::MAX_REALTIME_SPEEDUP`].
pub fn check_speedup(clock: coordinator::runtime::ClockMode, speedup: f32) -> Result<(), BadInput> {
    if !speedup.is_finite() || speedup <= 0.0 {
        return Err(BadInput(format!(
            "--speedup {speedup}: must be a finite factor above 0"
        )));
    }
    let max = shared_types::physical::MAX_REALTIME_SPEEDUP;
    if clock == coordinator::runtime::ClockMode::Realtime && speedup > max {
        return Err(BadInput(format!(
            "--speedup {speedup}: at most {max} in realtime (a frame every {:.0} ms); beyond it \
             commands expire before the next frame and the run measures the machine, not the \
             planner (lockstep runs as fast as the machine allows)",
            1e3 * f64::from(shared_types::physical::FRAME_DT_S) / f64::from(max)
        )));
    }
    Ok(())
}

/// The task exactly as the sim will build it (the spec's team size and seed
/// applied), and its house; blocking work (a house is generated), so async
/// callers run it on a blocking thread.
pub fn check_spec(spec: &EpisodeSpec) -> Result<(TaskSpec, sim::House), BadInput> {
    check_speedup(spec.clock, spec.speedup)?;
    let overrides = sim::TaskOverrides {
        robots: Some(spec.robots),
        seed: spec.seed,
        horizon: spec.horizon,
    };
    sim::prepare_task(&spec.task.source(), overrides).map_err(|e| bad_task(&spec.task, e))
}

/// The sim's refusal of `task`, with the file named when the message does
/// not already name it.
pub fn bad_task(task: &TaskRef, e: sim::TaskError) -> BadInput {
    match (task, &e) {
        (
            TaskRef::File(p),
            sim::TaskError::Io { .. } | sim::TaskError::Json { .. } | sim::TaskError::Field { .. },
        ) => {
            let _ = p;
            BadInput(e.to_string())
        }
        (TaskRef::File(p), _) => BadInput(format!("task file `{}`: {e}", p.display())),
        _ => BadInput(e.to_string()),
    }
}

/// Creates `dir` if needed and proves a file can be written there, so an
/// episode never runs only to lose its results; the error names the path.
pub fn check_writable(dir: &Path) -> Result<(), BadInput> {
    let fail = |what: &str, p: &Path, e: std::io::Error| {
        BadInput(format!(
            "output folder {}: cannot {what} ({e})",
            p.display()
        ))
    };
    std::fs::create_dir_all(dir).map_err(|e| fail("create it", dir, e))?;
    let probe = dir.join(format!(".elhplan-probe-{}", std::process::id()));
    shared_types::outfile::write_atomic(&probe, b"probe")
        .map_err(|e| fail("write into it", dir, e))?;
    let _ = std::fs::remove_file(&probe);
    Ok(())
}

/// A claim on an output folder: `<dir>/.elhplan.lock` holds the pid of the
/// run using it. A second live run is refused; a lock whose pid is gone (a
/// killed run) is taken over, so re-running a command into the same folder
/// works. Removed on drop.
#[derive(Debug)]
pub struct OutLock {
    path: PathBuf,
}

impl OutLock {
    /// Name of the lock file inside the output folder.
    pub const FILE: &'static str = ".elhplan.lock";

    /// Claims `dir` (creating it) for this process.
    pub fn acquire(dir: &Path) -> Result<OutLock, BadInput> {
        use std::io::Write;
        check_writable(dir)?;
        let path = dir.join(Self::FILE);
        let me = std::process::id();
        for _ in 0..3 {
            match std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&path)
            {
                Ok(mut f) => {
                    f.write_all(format!("{me}\n").as_bytes()).map_err(|e| {
                        BadInput(format!("writing the lock {}: {e}", path.display()))
                    })?;
                    return Ok(OutLock { path });
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    let holder = std::fs::read_to_string(&path)
                        .ok()
                        .and_then(|t| t.trim().parse::<u32>().ok());
                    match holder {
                        Some(pid) if pid != me && pid_alive(pid) => {
                            return Err(BadInput(format!(
                                "--out {}: in use by the live run of pid {pid} (lock {}); choose another --out",
                                dir.display(),
                                path.display()
                            )));
                        }
                        // ours, stale (dead pid) or unreadable: take it over
                        _ => {
                            let _ = std::fs::remove_file(&path);
                        }
                    }
                }
                Err(e) => {
                    return Err(BadInput(format!(
                        "creating the lock {}: {e}",
                        path.display()
                    )));
                }
            }
        }
        Err(BadInput(format!(
            "--out {}: cannot take the lock {}",
            dir.display(),
            path.display()
        )))
    }
}

impl Drop for OutLock {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

/// Whether a process with this pid exists (a zombie counts as gone).
fn pid_alive(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        // state is the field after the parenthesised command name
        Ok(stat) => stat
            .rsplit_once(')')
            .and_then(|(_, rest)| rest.split_whitespace().next())
            .is_some_and(|state| state != "Z" && state != "X"),
        Err(_) => false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("elh-prepare-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn a_live_lock_refuses_a_stale_one_is_taken_over() {
        let d = tmp("lock");
        let first = OutLock::acquire(&d).unwrap();
        // the same process may claim again (re-running into the same folder)
        drop(first);
        // pid 1 is alive: a foreign live run
        std::fs::write(d.join(OutLock::FILE), "1\n").unwrap();
        let e = OutLock::acquire(&d).unwrap_err();
        assert!(e.0.contains("pid 1"), "{e}");
        // a pid that does not exist: stale, taken over
        std::fs::write(d.join(OutLock::FILE), format!("{}\n", u32::MAX - 1)).unwrap();
        let lock = OutLock::acquire(&d).unwrap();
        drop(lock);
        assert!(!d.join(OutLock::FILE).exists());
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn an_unwritable_folder_is_named() {
        let e = check_writable(Path::new("/proc/elhplan-out")).unwrap_err();
        assert!(e.0.contains("/proc/elhplan-out"), "{e}");
    }
}
