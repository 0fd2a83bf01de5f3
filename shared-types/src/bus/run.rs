//! Run identity: the id in every service name and the iceoryx2 prefix
//! that keeps parallel runs apart, and the bus domain that keeps two
//! "hosts" of one run apart on one machine.

use super::BusError;
use iceoryx2::prelude::*;
use std::path::{Path as StdPath, PathBuf};
use std::sync::atomic::Ordering;

/// Environment variable naming this process's bus domain: the local bus
/// of one host of a run that spans hosts (`[a-z0-9]{1,8}`; unset: the
/// default domain). Processes of one host share it (a launcher's children
/// inherit it); two domains on one machine are two separate buses for the
/// same run id, joined only by relays (`elhplan-zenoh`), as two computers
/// would be. Service names and zenoh keys do not contain it.
pub const BUS_DOMAIN_ENV: &str = "ELHPLAN_BUS_DOMAIN";

/// The bus domain of this process from [`BUS_DOMAIN_ENV`]; `Ok(None)` when
/// unset or empty, an error naming the variable when malformed.
pub fn bus_domain() -> Result<Option<String>, BusError> {
    match std::env::var(BUS_DOMAIN_ENV) {
        Ok(d) if d.is_empty() => Ok(None),
        Ok(d) if valid_domain(&d) => Ok(Some(d)),
        Ok(d) => Err(BusError::InvalidDomain(d)),
        Err(_) => Ok(None),
    }
}

fn valid_domain(d: &str) -> bool {
    !d.is_empty()
        && d.len() <= 8
        && d.bytes()
            .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit())
}

/// A validated run identifier; part of every service name and of the
/// prefix. Carries the bus domain it was made in (see [`BUS_DOMAIN_ENV`]).
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct RunId {
    id: String,
    domain: Option<String>,
}

impl RunId {
    /// Accepts `[a-z0-9-]{1,24}`, in this process's bus domain (an
    /// error names [`BUS_DOMAIN_ENV`] when that is malformed).
    pub fn new(id: &str) -> Result<RunId, BusError> {
        let domain = bus_domain()?;
        Self::in_domain(id, domain.as_deref())
    }

    /// The run `id` on the bus of `domain` (`None`: the default domain),
    /// whatever the environment says: tests and a relay's probes name it.
    pub fn in_domain(id: &str, domain: Option<&str>) -> Result<RunId, BusError> {
        if let Some(d) = domain
            && !valid_domain(d)
        {
            return Err(BusError::InvalidDomain(d.to_string()));
        }
        let ok = !id.is_empty()
            && id.len() <= 24
            && id
                .bytes()
                .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'-');
        if ok {
            Ok(RunId {
                id: id.to_string(),
                domain: domain.map(str::to_string),
            })
        } else {
            Err(BusError::InvalidRunId(id.to_string()))
        }
    }

    /// A fresh id: the tag (up to 8 of `[a-z0-9]`) and 48 bits from the
    /// OS's random source, so no other user can predict the run's file names
    /// and create them first (an id from the pid and the clock could be, both
    /// being readable in /proc). In this process's bus domain (a malformed one
    /// is the default: launchers check [`bus_domain`] first and refuse it in
    /// the user's words).
    pub fn fresh(tag: &str) -> RunId {
        let tag: String = tag
            .bytes()
            .filter(|b| b.is_ascii_lowercase() || b.is_ascii_digit())
            .take(8)
            .map(char::from)
            .collect();
        RunId {
            id: format!("{tag}-{:012x}", random_bits() & 0xffff_ffff_ffff),
            domain: bus_domain().ok().flatten(),
        }
    }

    /// The id as text.
    pub fn as_str(&self) -> &str {
        &self.id
    }

    /// The bus domain this run id lives in (`None`: the default).
    pub fn domain(&self) -> Option<&str> {
        self.domain.as_deref()
    }

    /// The iceoryx2 file prefix of this run: `elh_<run>_`, or
    /// `elh_<run>.<domain>_` in a named domain (a run id has no `.`, so no
    /// run of one domain can share another's files or prefix).
    pub fn prefix(&self) -> String {
        let run = self.id.replace('-', "_");
        match &self.domain {
            Some(d) => format!("elh_{run}.{d}_"),
            None => format!("elh_{run}_"),
        }
    }
}

impl std::fmt::Display for RunId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.id)
    }
}

/// The uid of this process, without libc: the owner of `/proc/self`.
pub(crate) fn my_uid() -> Option<u32> {
    use std::os::unix::fs::MetadataExt;
    std::fs::metadata("/proc/self").map(|m| m.uid()).ok()
}

/// 64 unpredictable bits: `/dev/urandom`, else std's randomly keyed hasher
/// (seeded from the OS) over the pid, the clock and a counter.
pub(crate) fn random_bits() -> u64 {
    use std::hash::{BuildHasher, Hasher};
    use std::io::Read;
    let mut buf = [0u8; 8];
    if std::fs::File::open("/dev/urandom")
        .and_then(|mut f| f.read_exact(&mut buf))
        .is_ok()
    {
        return u64::from_le_bytes(buf);
    }
    static COUNTER: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let mut h = std::collections::hash_map::RandomState::new().build_hasher();
    h.write_u32(std::process::id());
    h.write_u64(crate::header::monotonic_ns());
    h.write_u64(COUNTER.fetch_add(1, Ordering::Relaxed));
    h.finish()
}

/// Environment variable naming the directory this user's runs keep
/// iceoryx2's node and service files in (absolute; default: see
/// [`bus_root`]). Every process of a run must see the same root; children of
/// `elhplan run` inherit it.
pub const BUS_ROOT_ENV: &str = "ELHPLAN_BUS_ROOT";

/// This user's bus root: [`BUS_ROOT_ENV`], else `$XDG_RUNTIME_DIR/elhplan`
/// (a per-user 0700 directory no other user can create), else
/// `/tmp/elhplan-<uid>`. Not iceoryx2's shared `/tmp/iceoryx2`: the first
/// user to create that one owns it, and every other user's run then fails.
pub fn bus_root() -> PathBuf {
    let absolute = |v: Option<std::ffi::OsString>| {
        v.map(PathBuf::from)
            .filter(|p| p.is_absolute() && p.as_os_str().len() < 200)
    };
    if let Some(p) = absolute(std::env::var_os(BUS_ROOT_ENV)) {
        return p;
    }
    if let Some(p) = absolute(std::env::var_os("XDG_RUNTIME_DIR")) {
        return p.join("elhplan");
    }
    let uid = my_uid().map_or_else(|| "unknown".to_string(), |u| u.to_string());
    PathBuf::from(format!("/tmp/elhplan-{uid}"))
}

/// Makes sure `root` is a directory only this user can enter: created 0700
/// when missing, tightened to 0700 when it is ours and only readable by
/// others, refused (naming path, owner and mode) when it is a link, another
/// user's, or writable by others, since whoever can write there can break
/// or impersonate the run's nodes.
pub fn ensure_bus_root(root: &StdPath) -> Result<(), BusError> {
    use std::os::unix::fs::{DirBuilderExt, MetadataExt, PermissionsExt};
    let unsafe_root = |reason: String| BusError::UnsafeRoot {
        path: root.display().to_string(),
        reason,
    };
    match std::fs::DirBuilder::new()
        .recursive(true)
        .mode(0o700)
        .create(root)
    {
        Ok(()) => {}
        Err(e) => return Err(unsafe_root(format!("cannot create it: {e}"))),
    }
    let meta = std::fs::symlink_metadata(root).map_err(|e| unsafe_root(e.to_string()))?;
    if !meta.file_type().is_dir() {
        return Err(unsafe_root(
            "it is not a directory (a link or a file)".into(),
        ));
    }
    let me = my_uid();
    if Some(meta.uid()) != me {
        return Err(unsafe_root(format!(
            "it belongs to uid {}, not to you (uid {}): another user created it first",
            meta.uid(),
            me.map_or_else(|| "?".to_string(), |u| u.to_string())
        )));
    }
    let mode = meta.permissions().mode() & 0o777;
    if mode & 0o022 != 0 {
        return Err(unsafe_root(format!(
            "its mode {mode:04o} lets other users write in it (needs 0700)"
        )));
    }
    if mode & 0o077 != 0 {
        std::fs::set_permissions(root, std::fs::Permissions::from_mode(0o700))
            .map_err(|e| unsafe_root(format!("cannot set its mode to 0700: {e}")))?;
    }
    Ok(())
}

/// iceoryx2's defaults with this user's [`bus_root`]: the base of every
/// config the project makes.
pub fn base_config() -> Config {
    let mut config = Config::default();
    let mut root = bus_root().display().to_string();
    if !root.ends_with('/') {
        root.push('/');
    }
    match iceoryx2::prelude::Path::new(root.as_bytes()) {
        Ok(path) => config.global.set_root_path(&path),
        Err(e) => tracing::error!("bus root `{root}` rejected by iceoryx2: {e:?}"),
    }
    config
}

/// The iceoryx2 config of a run: its own prefix, this user's root.
pub fn run_config(run: &RunId) -> Config {
    let mut config = base_config();
    match FileName::new(run.prefix().as_bytes()) {
        Ok(prefix) => config.global.prefix = prefix,
        Err(e) => tracing::error!("run prefix rejected by iceoryx2: {e:?}"),
    }
    config
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::fs::PermissionsExt;

    #[test]
    fn fresh_ids_carry_random_bits_not_the_pid_or_the_clock() {
        let pid = format!("{:x}", std::process::id());
        let mut seen = std::collections::BTreeSet::new();
        for _ in 0..500 {
            let id = RunId::fresh("Tag!");
            let (tag, random) = id.as_str().split_once('-').unwrap();
            assert_eq!(tag, "ag", "only [a-z0-9] of the tag");
            assert_eq!(random.len(), 12, "{id}");
            assert!(RunId::new(id.as_str()).is_ok(), "{id}");
            assert!(seen.insert(id.as_str().to_string()), "{id} twice");
        }
        // 500 draws of 48 bits: the pid's hex is in about none of them by chance
        let with_pid = seen
            .iter()
            .filter(|s| pid.len() >= 4 && s.contains(&pid))
            .count();
        assert!(with_pid <= 5, "{with_pid} ids contain the pid {pid}");
    }

    fn scratch(tag: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("elh-root-test-{tag}-{:x}", random_bits()));
        let _ = std::fs::remove_dir_all(&dir);
        dir
    }

    fn mode(p: &StdPath) -> u32 {
        std::fs::metadata(p).unwrap().permissions().mode() & 0o777
    }

    #[test]
    fn a_missing_root_is_made_owner_only_and_a_readable_one_of_ours_is_tightened() {
        let dir = scratch("new");
        let root = dir.join("a/b");
        ensure_bus_root(&root).unwrap();
        assert_eq!(mode(&root), 0o700);
        std::fs::set_permissions(&root, std::fs::Permissions::from_mode(0o755)).unwrap();
        ensure_bus_root(&root).unwrap();
        assert_eq!(
            mode(&root),
            0o700,
            "ours and only readable by others: tightened"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_root_others_can_write_a_link_or_another_users_is_refused_by_name() {
        let dir = scratch("bad");
        std::fs::create_dir_all(&dir).unwrap();
        let open = dir.join("open");
        std::fs::create_dir(&open).unwrap();
        std::fs::set_permissions(&open, std::fs::Permissions::from_mode(0o777)).unwrap();
        let e = ensure_bus_root(&open).unwrap_err().to_string();
        assert!(
            e.contains("0777") && e.contains(&open.display().to_string()),
            "{e}"
        );
        assert!(e.contains(BUS_ROOT_ENV), "says what to do: {e}");
        let link = dir.join("link");
        std::os::unix::fs::symlink(&open, &link).unwrap();
        let e = ensure_bus_root(&link).unwrap_err().to_string();
        assert!(e.contains("not a directory"), "{e}");
        // Another user's directory: only root can make one to test with.
        if super::my_uid() == Some(0) {
            let theirs = dir.join("theirs");
            std::fs::create_dir(&theirs).unwrap();
            std::fs::set_permissions(&theirs, std::fs::Permissions::from_mode(0o700)).unwrap();
            std::os::unix::fs::chown(&theirs, Some(65534), Some(65534)).unwrap();
            let e = ensure_bus_root(&theirs).unwrap_err().to_string();
            assert!(e.contains("uid 65534"), "{e}");
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
