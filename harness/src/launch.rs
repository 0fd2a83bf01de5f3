//! Starting and stopping the processes of a run: the simulator (or a
//! bridge) and one agent runtime per robot. Children are always stopped —
//! SIGTERM, then SIGKILL after a grace period — also when the launcher fails.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};
use thiserror::Error;

/// Why processes could not be started.
#[derive(Debug, Error)]
pub enum LaunchError {
    /// A binary is missing and could not be built.
    #[error(
        "cannot find `{name}` next to {dir}; build it with `cargo build --release -p sim -p agent-runtime` or set ELHPLAN_BIN_DIR"
    )]
    Missing {
        /// Binary name.
        name: String,
        /// Where we looked.
        dir: String,
    },
    /// Building the sibling binaries failed.
    #[error("building the simulator and agent binaries failed ({0})")]
    Build(String),
    /// Spawning failed.
    #[error("cannot start `{name}`: {source}")]
    Spawn {
        /// Binary name.
        name: String,
        /// OS error.
        source: std::io::Error,
    },
}

/// Paths of the sibling binaries.
#[derive(Clone, Debug)]
pub struct Binaries {
    /// `elhplan-sim`.
    pub sim: PathBuf,
    /// `elhplan-agent`.
    pub agent: PathBuf,
}

fn candidates() -> Vec<PathBuf> {
    let mut dirs = Vec::new();
    if let Ok(d) = std::env::var("ELHPLAN_BIN_DIR") {
        dirs.push(PathBuf::from(d));
    }
    if let Ok(exe) = std::env::current_exe()
        && let Some(dir) = exe.parent()
    {
        dirs.push(dir.to_path_buf());
        // test binaries live in target/<profile>/deps
        if let Some(up) = dir.parent() {
            dirs.push(up.to_path_buf());
        }
    }
    dirs
}

fn find(name: &str) -> Option<PathBuf> {
    candidates()
        .into_iter()
        .map(|d| d.join(name))
        .find(|p| p.is_file())
}

/// Finds `elhplan-sim` and `elhplan-agent`. Under `cargo run` (the `CARGO`
/// variable is set) it first asks cargo to build them in the same profile,
/// so the README's one command works on a fresh clone.
pub fn locate_binaries() -> Result<Binaries, LaunchError> {
    if let Ok(cargo) = std::env::var("CARGO")
        && std::env::var_os("ELHPLAN_NO_BUILD").is_none()
    {
        let release = std::env::current_exe()
            .ok()
            .is_some_and(|p| p.components().any(|c| c.as_os_str() == "release"));
        let mut cmd = Command::new(cargo);
        cmd.args(["build", "--quiet", "-p", "sim", "-p", "agent-runtime"]);
        if release {
            cmd.arg("--release");
        }
        if let Ok(dir) = std::env::var("CARGO_MANIFEST_DIR") {
            cmd.current_dir(dir);
        }
        let status = cmd
            .status()
            .map_err(|e| LaunchError::Build(e.to_string()))?;
        if !status.success() {
            return Err(LaunchError::Build(status.to_string()));
        }
    }
    let dir = candidates()
        .first()
        .map(|d| d.display().to_string())
        .unwrap_or_default();
    let get = |name: &str| {
        find(name).ok_or_else(|| LaunchError::Missing {
            name: name.to_string(),
            dir: dir.clone(),
        })
    };
    Ok(Binaries {
        sim: get("elhplan-sim")?,
        agent: get("elhplan-agent")?,
    })
}

/// Sends SIGTERM (a polite stop; `Child::kill` is SIGKILL).
#[allow(unsafe_code)]
fn terminate(child: &Child) {
    if let Ok(pid) = i32::try_from(child.id()) {
        // SAFETY: kill(2) with a pid we own; no memory is touched.
        unsafe {
            libc::kill(pid, libc::SIGTERM);
        }
    }
}

/// The children of one run, stopped on drop.
#[derive(Default)]
pub struct Children {
    procs: Vec<(String, Child)>,
}

impl Children {
    /// Spawns `program args` with stdout discarded and stderr to `log`.
    pub fn spawn(
        &mut self,
        name: &str,
        program: &Path,
        args: &[String],
        log: Option<&Path>,
    ) -> Result<(), LaunchError> {
        let mut cmd = Command::new(program);
        cmd.args(args).stdin(Stdio::null()).stdout(Stdio::null());
        match log.and_then(|p| std::fs::File::create(p).ok()) {
            Some(f) => cmd.stderr(f),
            None => cmd.stderr(Stdio::null()),
        };
        let child = cmd.spawn().map_err(|source| LaunchError::Spawn {
            name: name.to_string(),
            source,
        })?;
        self.procs.push((name.to_string(), child));
        Ok(())
    }

    /// The first child that has exited, with its status.
    pub fn first_exited(&mut self) -> Option<(String, ExitStatus)> {
        for (name, child) in &mut self.procs {
            if let Ok(Some(status)) = child.try_wait() {
                return Some((name.clone(), status));
            }
        }
        None
    }

    /// Waits up to `timeout` for the child named `name` to exit by itself.
    pub fn wait_for(&mut self, name: &str, timeout: Duration) -> Option<ExitStatus> {
        let start = Instant::now();
        let (_, child) = self.procs.iter_mut().find(|(n, _)| n == name)?;
        while start.elapsed() < timeout {
            if let Ok(Some(s)) = child.try_wait() {
                return Some(s);
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        None
    }

    /// SIGTERM to all, SIGKILL after `grace`, then reap.
    pub fn stop_all(&mut self, grace: Duration) {
        for (_, child) in &self.procs {
            if let Ok(None) = child_status(child) {
                terminate(child);
            }
        }
        let start = Instant::now();
        for (_, child) in &mut self.procs {
            while start.elapsed() < grace {
                if let Ok(Some(_)) = child.try_wait() {
                    break;
                }
                std::thread::sleep(Duration::from_millis(10));
            }
            if let Ok(None) = child.try_wait() {
                let _ = child.kill();
            }
            let _ = child.wait();
        }
        self.procs.clear();
    }
}

fn child_status(child: &Child) -> std::io::Result<Option<ExitStatus>> {
    // try_wait needs &mut; a zero-signal probe needs no reaping.
    #[allow(unsafe_code)]
    let alive = i32::try_from(child.id()).is_ok_and(|pid| unsafe { libc::kill(pid, 0) } == 0);
    Ok(if alive {
        None
    } else {
        Some(ExitStatus::default())
    })
}

impl Drop for Children {
    fn drop(&mut self) {
        self.stop_all(Duration::from_secs(2));
    }
}
