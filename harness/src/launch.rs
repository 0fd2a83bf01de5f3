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

/// The signal a child gets when the launcher dies. SIGKILL, not SIGTERM: a
/// child in the middle of something slow (a debug build symbolising an error
/// backtrace took 3 s) must still be gone within a second; what it leaves
/// on disk belongs to a dead run, which the next `run` or `elhplan clean`
/// removes.
const DEATH_SIGNAL: libc::c_int = libc::SIGKILL;

/// One request to the spawner thread.
struct SpawnRequest {
    cmd: Command,
    reply: tokio::sync::oneshot::Sender<std::io::Result<Child>>,
}

/// The one thread that forks every child. `PR_SET_PDEATHSIG` fires when the
/// *thread* that forked the child ends, not the process, and tokio retires
/// idle blocking threads; so children are forked from a thread that lives
/// as long as the launcher process (it is never joined and never returns
/// while a sender exists, and the sender is a static).
fn spawner() -> Option<&'static std::sync::mpsc::Sender<SpawnRequest>> {
    static SPAWNER: std::sync::OnceLock<Option<std::sync::mpsc::Sender<SpawnRequest>>> =
        std::sync::OnceLock::new();
    SPAWNER
        .get_or_init(|| {
            let (tx, rx) = std::sync::mpsc::channel::<SpawnRequest>();
            let started = std::thread::Builder::new()
                .name("elhplan-spawner".into())
                .spawn(move || {
                    for SpawnRequest { mut cmd, reply } in rx {
                        let _ = reply.send(cmd.spawn());
                    }
                });
            match started {
                Ok(_) => Some(tx),
                Err(e) => {
                    tracing::error!("cannot start the spawner thread: {e}");
                    None
                }
            }
        })
        .as_ref()
}

/// Makes `cmd` die with the launcher: `PR_SET_PDEATHSIG` in the child, and
/// a check that the launcher did not die before the prctl took effect.
#[allow(unsafe_code)]
fn die_with_launcher(cmd: &mut Command) {
    use std::os::unix::process::CommandExt;
    let launcher = std::process::id();
    cmd.env(shared_types::bus::PARENT_PID_ENV, launcher.to_string());
    // SAFETY: the closure runs in the forked child before exec, where only
    // async-signal-safe calls are allowed: prctl(2) and getppid(2) are plain
    // system calls, and the error path builds an io::Error from a raw errno
    // without allocating. Nothing is borrowed from the parent's memory
    // except the copied `launcher` integer.
    unsafe {
        cmd.pre_exec(move || {
            if libc::prctl(
                libc::PR_SET_PDEATHSIG,
                DEATH_SIGNAL as libc::c_ulong,
                0,
                0,
                0,
            ) != 0
            {
                return Err(std::io::Error::last_os_error());
            }
            // The launcher may have died between fork and prctl: then we were
            // already re-parented and no death signal will come.
            if u32::try_from(libc::getppid()).ok() != Some(launcher) {
                return Err(std::io::Error::from_raw_os_error(libc::ESRCH));
            }
            Ok(())
        });
    }
}

/// Spawns `cmd` on the spawner thread, so it dies with the launcher; the
/// answer is awaited, so the fork never blocks a tokio worker.
async fn spawn_supervised(mut cmd: Command) -> std::io::Result<Child> {
    die_with_launcher(&mut cmd);
    let Some(spawner) = spawner() else {
        return Err(std::io::Error::other("no spawner thread"));
    };
    let (reply, answer) = tokio::sync::oneshot::channel();
    spawner
        .send(SpawnRequest { cmd, reply })
        .map_err(|_| std::io::Error::other("the spawner thread is gone"))?;
    answer
        .await
        .map_err(|_| std::io::Error::other("the spawner thread did not answer"))?
}

/// How a child was started, so a supervisor can start it again.
struct SpawnSpec {
    name: String,
    program: PathBuf,
    args: Vec<String>,
    log: Option<PathBuf>,
}

/// The children of one run, stopped on drop.
#[derive(Default)]
pub struct Children {
    procs: Vec<(String, Child)>,
    specs: Vec<SpawnSpec>,
}

impl Children {
    /// Spawns `program args` with stdout discarded and stderr to `log`. The
    /// child is forked by the spawner thread with `PR_SET_PDEATHSIG`, so it
    /// gets SIGKILL when the launcher dies, however it dies.
    pub async fn spawn(
        &mut self,
        name: &str,
        program: &Path,
        args: &[String],
        log: Option<&Path>,
    ) -> Result<(), LaunchError> {
        self.specs.retain(|s| s.name != name);
        self.specs.push(SpawnSpec {
            name: name.to_string(),
            program: program.to_path_buf(),
            args: args.to_vec(),
            log: log.map(Path::to_path_buf),
        });
        self.start(name, program, args, log, false).await
    }

    /// Starts the child `name` again as it was first started; its log is
    /// appended to, so the dead one's last words stay.
    pub async fn respawn(&mut self, name: &str) -> Result<(), LaunchError> {
        let Some(spec) = self.specs.iter().find(|s| s.name == name) else {
            return Err(LaunchError::Spawn {
                name: name.to_string(),
                source: std::io::Error::other("never started"),
            });
        };
        let (program, args, log) = (spec.program.clone(), spec.args.clone(), spec.log.clone());
        self.start(name, &program, &args, log.as_deref(), true)
            .await
    }

    async fn start(
        &mut self,
        name: &str,
        program: &Path,
        args: &[String],
        log: Option<&Path>,
        append: bool,
    ) -> Result<(), LaunchError> {
        let mut cmd = Command::new(program);
        // logs are files: no colour codes in them (tracing-subscriber reads NO_COLOR)
        cmd.args(args)
            .env("NO_COLOR", "1")
            .stdin(Stdio::null())
            .stdout(Stdio::null());
        match log.and_then(|p| shared_types::outfile::create_private(p, append).ok()) {
            Some(f) => cmd.stderr(f),
            None => cmd.stderr(Stdio::null()),
        };
        let child = spawn_supervised(cmd)
            .await
            .map_err(|source| LaunchError::Spawn {
                name: name.to_string(),
                source,
            })?;
        self.procs.push((name.to_string(), child));
        Ok(())
    }

    /// Process ids of the children still held, by name.
    pub fn pids(&self) -> Vec<(String, u32)> {
        self.procs
            .iter()
            .map(|(n, c)| (n.clone(), c.id()))
            .collect()
    }

    /// Sends `signal` to the child `name` if it is still running (fault
    /// injection); its pid, or `None` when there is no such live child.
    #[allow(unsafe_code)]
    pub fn signal(&mut self, name: &str, signal: i32) -> Option<u32> {
        let (_, child) = self.procs.iter_mut().find(|(n, _)| n == name)?;
        if !matches!(child.try_wait(), Ok(None)) {
            return None;
        }
        let pid = i32::try_from(child.id()).ok()?;
        // SAFETY: kill(2) on a child we own and have not reaped; no memory
        // is touched.
        let rc = unsafe { libc::kill(pid, signal) };
        (rc == 0).then_some(child.id())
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

    /// Removes and returns the first child other than `keep` that has
    /// exited (a supervisor decides what happens to it).
    pub fn take_exited(&mut self, keep: &str) -> Option<(String, ExitStatus)> {
        let i = self
            .procs
            .iter_mut()
            .position(|(name, child)| name != keep && matches!(child.try_wait(), Ok(Some(_))))?;
        let (name, mut child) = self.procs.remove(i);
        let status = child.try_wait().ok().flatten()?;
        Some((name, status))
    }

    /// The exit status of the child named `name`, once it has exited.
    pub fn status_of(&mut self, name: &str) -> Option<ExitStatus> {
        let (_, child) = self.procs.iter_mut().find(|(n, _)| n == name)?;
        child.try_wait().ok().flatten()
    }

    /// The first child that has exited and should not have, with its own
    /// words: the last lines of its log (`<dir>/<name>.log`), ANSI removed.
    /// `sim_may_end`: the simulator ends by itself once the episode is over.
    pub fn exited_early(&mut self, dir: &Path, sim_may_end: bool) -> Option<String> {
        let (name, status) = self.first_exited()?;
        if sim_may_end && name == "sim" && status.success() {
            return None;
        }
        Some(describe_exit(dir, &name, status))
    }
}

/// "`name` exited early (status): <last lines of its log>", ANSI removed.
pub fn describe_exit(dir: &Path, name: &str, status: ExitStatus) -> String {
    let log = dir.join(format!("{name}.log"));
    let text = std::fs::read_to_string(&log).unwrap_or_default();
    let text = shared_types::outfile::strip_ansi(&text);
    let lines: Vec<&str> = text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect();
    let tail = lines[lines.len().saturating_sub(5)..].join(" | ");
    if tail.is_empty() {
        format!(
            "{name} exited early ({status}); its log {} is empty",
            log.display()
        )
    } else {
        format!("{name} exited early ({status}): {tail}")
    }
}

impl Children {
    /// Waits up to `timeout` for the child named `name` to exit by itself,
    /// without blocking the async runtime's thread.
    pub async fn wait_for(&mut self, name: &str, timeout: Duration) -> Option<ExitStatus> {
        let start = Instant::now();
        let (_, child) = self.procs.iter_mut().find(|(n, _)| n == name)?;
        while start.elapsed() < timeout {
            if let Ok(Some(s)) = child.try_wait() {
                return Some(s);
            }
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
        None
    }

    /// SIGTERM to all, SIGKILL after `grace`, then reap; waits with
    /// `tokio::time::sleep`, never blocking the runtime's thread.
    pub async fn stop_all(&mut self, grace: Duration) {
        for (_, child) in &mut self.procs {
            if let Ok(None) = child.try_wait() {
                terminate(child);
            }
        }
        let start = Instant::now();
        while start.elapsed() < grace && !self.all_exited() {
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
        self.kill_rest();
        while !self.all_exited() && start.elapsed() < grace + Duration::from_secs(2) {
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        self.procs.clear();
    }

    fn all_exited(&mut self) -> bool {
        self.procs
            .iter_mut()
            .all(|(_, c)| !matches!(c.try_wait(), Ok(None)))
    }

    fn kill_rest(&mut self) {
        for (_, child) in &mut self.procs {
            if let Ok(None) = child.try_wait() {
                let _ = child.kill();
            }
        }
    }
}

impl Drop for Children {
    /// A dropped (cancelled or failed) episode: SIGTERM now, and a helper
    /// thread kills what is left after 2 s and reaps, so the caller (often a
    /// tokio worker) never blocks.
    fn drop(&mut self) {
        if self.procs.is_empty() {
            return;
        }
        for (_, child) in &mut self.procs {
            if let Ok(None) = child.try_wait() {
                terminate(child);
            }
        }
        let mut procs = std::mem::take(&mut self.procs);
        let reaper = std::thread::Builder::new()
            .name("elhplan-reaper".into())
            .spawn(move || {
                let start = Instant::now();
                for (_, child) in &mut procs {
                    while start.elapsed() < Duration::from_secs(2) {
                        if !matches!(child.try_wait(), Ok(None)) {
                            break;
                        }
                        std::thread::sleep(Duration::from_millis(10));
                    }
                    if let Ok(None) = child.try_wait() {
                        let _ = child.kill();
                    }
                    let _ = child.wait();
                }
            });
        if let Err(e) = reaper {
            tracing::warn!("cannot start a reaper thread ({e}); the children had SIGTERM");
        }
    }
}
