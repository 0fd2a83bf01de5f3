//! The operator stop's second path, which no publisher slot can refuse: a
//! Unix datagram socket the HAL provider owns, in a 0700 directory of its
//! run whose name has a random part (so only its user, and root, can reach
//! it, and nobody can pre-create it to keep the provider from starting). `elhplan estop` sends
//! each stop there as well as on the latched `estop` service; the service
//! admits a fixed number of writers (`Topology::operators`) and a stray
//! process holding them all would otherwise block every stop. The service
//! still carries the stop to the coordinator and across hosts.
//!
//! Datagrams are postcard-encoded [`OperatorStop`]s (the wire codec): one
//! that does not decode or validate is counted and dropped.

use crate::OperatorStop;
use crate::bus::run::{RunId, my_uid, random_bits, run_config};
use crate::codec;
use crate::validate::{Limits, Validate};
use std::os::unix::fs::{DirBuilderExt, MetadataExt, PermissionsExt};
use std::os::unix::net::UnixDatagram;
use std::path::{Path, PathBuf};

/// Largest datagram read (an encoded `OperatorStop` is well below it).
const MAX_DATAGRAM: usize = 256;

/// Datagrams one [`StopInbox::drain`] reads at most, so a flood from the
/// same user cannot hold a control loop; the rest wait for the next call.
const MAX_PER_DRAIN: usize = 32;

/// Where a run's control directories live: this user's bus root
/// ([`crate::bus::bus_root`]), each named `<run prefix>ctl.<random>`; a provider
/// removes its own on the way out, and [`remove_dead_stop_dirs`] (the run's
/// cleanup, `elhplan clean`) those of providers that were killed.
fn root(run: &RunId) -> PathBuf {
    PathBuf::from(run_config(run).global.root_path().to_string())
}

fn control_prefix(run: &RunId) -> String {
    format!("{}ctl.", run.prefix())
}

/// The control directories under `root` whose name starts with `prefix`
/// (a run's prefix, or every run's `elh_`), with their metadata (not
/// followed through a link): the one scan every use below filters.
fn control_dirs(root: &Path, prefix: &str) -> Vec<(PathBuf, std::fs::Metadata)> {
    let Ok(entries) = std::fs::read_dir(root) else {
        return Vec::new();
    };
    entries
        .flatten()
        .filter(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            name.starts_with(prefix) && name.contains("ctl.")
        })
        .filter_map(|e| {
            std::fs::symlink_metadata(e.path())
                .ok()
                .map(|m| (e.path(), m))
        })
        .filter(|(_, m)| m.is_dir())
        .collect()
}

/// The stop sockets of `run` on this host that this user's providers made
/// (a directory of another owner, or one others can enter, is skipped).
pub fn stop_sockets(run: &RunId) -> Vec<PathBuf> {
    let me = my_uid();
    control_dirs(&root(run), &control_prefix(run))
        .into_iter()
        .filter(|(_, m)| Some(m.uid()) == me && m.mode() & 0o077 == 0)
        .map(|(dir, _)| dir.join("estop.sock"))
        .filter(|p| p.exists())
        .collect()
}

/// Why the inbox could not be opened or read.
#[derive(Debug, thiserror::Error)]
pub enum InboxError {
    /// Creating the directory or the socket failed.
    #[error("operator-stop socket {path}: {source}")]
    Io {
        /// The path.
        path: String,
        /// Why.
        source: std::io::Error,
    },
}

/// The provider's end: a non-blocking socket, removed when dropped.
#[derive(Debug)]
pub struct StopInbox {
    sock: UnixDatagram,
    dir: PathBuf,
    path: PathBuf,
    buf: [u8; MAX_DATAGRAM],
    /// Datagrams that did not decode or validate.
    pub rejected: u64,
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> InboxError + '_ {
    move |source| InboxError::Io {
        path: path.display().to_string(),
        source,
    }
}

impl StopInbox {
    /// Creates a fresh control directory of the run (0700, a random name:
    /// one that exists already is never reused) and binds the socket in it
    /// (0600).
    pub fn open(run: &RunId) -> Result<StopInbox, InboxError> {
        let root = root(run);
        std::fs::create_dir_all(&root).map_err(io(&root))?;
        let mut tries = 0;
        let dir = loop {
            let dir = root.join(format!("{}{:016x}", control_prefix(run), random_bits()));
            match std::fs::DirBuilder::new().mode(0o700).create(&dir) {
                Ok(()) => break dir,
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists && tries < 8 => {
                    tries += 1;
                }
                Err(e) => return Err(io(&dir)(e)),
            }
        };
        let path = dir.join("estop.sock");
        let sock = UnixDatagram::bind(&path).map_err(io(&path))?;
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600))
            .map_err(io(&path))?;
        sock.set_nonblocking(true).map_err(io(&path))?;
        Ok(StopInbox {
            sock,
            dir,
            path,
            buf: [0; MAX_DATAGRAM],
            rejected: 0,
        })
    }

    /// Hands the valid stops that arrived to `f`, oldest first, without
    /// waiting (at most [`MAX_PER_DRAIN`] a call).
    pub fn drain(&mut self, mut f: impl FnMut(&OperatorStop)) -> Result<(), InboxError> {
        for _ in 0..MAX_PER_DRAIN {
            match self.sock.recv(&mut self.buf) {
                Ok(n) => match codec::decode::<OperatorStop>(&self.buf[..n]) {
                    Ok(m) if m.validate(&Limits::MAX).is_ok() => f(&m),
                    _ => self.rejected += 1,
                },
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => return Ok(()),
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(io(&self.path)(e)),
            }
        }
        Ok(())
    }
}

impl Drop for StopInbox {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
        let _ = std::fs::remove_dir(&self.dir);
    }
}

/// The operator's end: sends `stop` to every provider inbox of the run on
/// this host, never waiting (a provider whose queue is full, or that is
/// wedged, is skipped: the caller still has the service); returns how many
/// took it (0: none here, a remote provider or one of an older build).
pub fn send_stop(run: &RunId, stop: &OperatorStop) -> Result<usize, InboxError> {
    let mut buf = [0u8; MAX_DATAGRAM];
    let bytes = codec::encode_into(stop, &mut buf).map_err(|e| InboxError::Io {
        path: "(encoding)".into(),
        source: std::io::Error::other(e.to_string()),
    })?;
    let sock = UnixDatagram::unbound().map_err(io(Path::new("(unbound socket)")))?;
    sock.set_nonblocking(true)
        .map_err(io(Path::new("(unbound socket)")))?;
    let mut sent = 0;
    let mut last_err = None;
    for path in stop_sockets(run) {
        match sock.send_to(&*bytes, &path) {
            Ok(_) => sent += 1,
            // a dead provider's socket (ECONNREFUSED) is not an error
            Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => {}
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                tracing::warn!(
                    socket = %path.display(),
                    "a HAL provider's stop queue is full (provider busy or wedged): not sent there"
                );
            }
            Err(e) => last_err = Some(io(&path)(e)),
        }
    }
    match (sent, last_err) {
        (0, Some(e)) => Err(e),
        _ => Ok(sent),
    }
}

/// Whether nobody is bound to the socket at `path` any more (its provider
/// died without removing it).
fn is_dead(path: &Path) -> bool {
    match UnixDatagram::unbound().and_then(|s| s.connect(path)) {
        Ok(()) => false,
        Err(e) => matches!(
            e.kind(),
            std::io::ErrorKind::ConnectionRefused | std::io::ErrorKind::NotFound
        ),
    }
}

/// Removes the control directories under iceoryx2's `root` whose name
/// starts with `prefix` (a run's, or every run's `elh_`) and whose provider
/// is gone (a SIGKILLed provider skips its own cleanup). This user's only;
/// a live provider's socket is kept. Returns how many went.
pub fn remove_dead_stop_dirs(root: &Path, prefix: &str) -> usize {
    let me = my_uid();
    let mut removed = 0;
    for (dir, meta) in control_dirs(root, prefix) {
        let sock = dir.join("estop.sock");
        if Some(meta.uid()) == me && is_dead(&sock) {
            let _ = std::fs::remove_file(&sock);
            if std::fs::remove_dir(&dir).is_ok() {
                removed += 1;
            }
        }
    }
    removed
}

/// The stop sockets (or their empty directories) under `root` whose
/// directory name starts with `prefix`, live or dead: what a run's file
/// listing must show so a leak is seen.
pub(crate) fn stop_dir_entries(root: &Path, prefix: &str) -> Vec<PathBuf> {
    control_dirs(root, prefix)
        .into_iter()
        .map(|(dir, _)| {
            let sock = dir.join("estop.sock");
            if sock.exists() { sock } else { dir }
        })
        .collect()
}
