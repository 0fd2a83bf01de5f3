//! A run's files on disk: dead nodes' leftovers, liveness, removal, counting
//! and permissions. Everything a run creates carries its prefix, so it can go
//! as a set; a run is *live* while any of its nodes is alive, and nothing
//! here removes a file of a live run.

use super::run::{RunId, base_config, my_uid, run_config};
use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;
use std::path::{Path as StdPath, PathBuf};

/// Every run's iceoryx2 prefix starts with this (see [`RunId::prefix`]).
pub const RUN_PREFIX: &str = "elh_";

/// Removes the resources of dead nodes under this config (a SIGKILLed
/// process leaves its node and ports behind). Returns how many were removed.
pub fn remove_dead_nodes<S: Service>(config: &Config) -> usize {
    let mut dead = Vec::new();
    let listed = Node::<S>::list(config, |state| {
        if let NodeState::Dead(view) = state {
            dead.push(view);
        }
        CallbackProgression::Continue
    });
    if let Err(e) = listed {
        tracing::warn!("cannot list nodes: {e:?}");
    }
    let mut removed = 0;
    for view in dead {
        match view.try_remove_stale_resources() {
            Ok(()) => removed += 1,
            Err(e) => tracing::warn!("cannot remove a dead node's resources: {e:?}"),
        }
    }
    removed
}

/// The nodes of a run that are not known to be dead, by name. A node whose
/// state cannot be read (another user's, or one half created) counts as
/// alive: cleanup must never take a live run's files.
pub fn live_nodes<S: Service>(config: &Config) -> Vec<LiveNode> {
    let mut live = Vec::new();
    let listed = Node::<S>::list(config, |state| {
        match state {
            NodeState::Alive(view) => {
                let (name, pid) = view.details().as_ref().map_or((String::new(), 0), |d| {
                    (d.name().as_str().to_string(), d.process_id().value())
                });
                live.push(LiveNode {
                    id: Some(*view.id()),
                    name,
                    pid,
                    known: true,
                });
            }
            NodeState::Inaccessible(id) | NodeState::Undefined(id) => live.push(LiveNode {
                id: Some(id),
                name: String::new(),
                pid: 0,
                known: false,
            }),
            NodeState::Dead(_) => {}
        }
        CallbackProgression::Continue
    });
    if let Err(e) = listed {
        tracing::warn!("cannot list nodes: {e:?}");
        // Unknown means alive: an unreadable node directory is not ours to clear.
        live.push(LiveNode {
            id: None,
            name: String::new(),
            pid: 0,
            known: false,
        });
    }
    live
}

/// A node that is alive (or whose state could not be read).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LiveNode {
    /// iceoryx2's id of the node, when listed.
    pub id: Option<iceoryx2::identifiers::UniqueNodeId>,
    /// The node's name (`coordinator`, `sim`, `agent0`, ...); empty if unknown.
    pub name: String,
    /// Its process id; 0 if unknown.
    pub pid: i32,
    /// `false` when iceoryx2 could not tell whether the node lives.
    pub known: bool,
}

/// Whether any node of `run` is alive (the run's files are then in use).
pub fn run_is_live(run: &RunId) -> bool {
    !live_nodes::<ipc::Service>(&run_config(run)).is_empty()
}

/// Directories where iceoryx2 keeps a run's files.
fn resource_dirs(config: &Config) -> Vec<PathBuf> {
    let root = PathBuf::from(config.global.root_path().to_string());
    vec![root, PathBuf::from("/dev/shm")]
}

/// Calls `f` on every file (recursively) under the resource dirs whose name
/// starts with `prefix`.
fn for_each_file(prefix: &str, f: &mut dyn FnMut(&StdPath)) {
    fn walk(dir: &StdPath, prefix: &str, f: &mut dyn FnMut(&StdPath)) {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return;
        };
        for entry in entries.flatten() {
            let Ok(kind) = entry.file_type() else {
                continue;
            };
            let path = entry.path();
            if kind.is_dir() {
                walk(&path, prefix, f);
            } else if entry.file_name().to_string_lossy().starts_with(prefix) {
                f(&path);
            }
        }
    }
    for dir in resource_dirs(&base_config()) {
        walk(&dir, prefix, f);
    }
}

/// Removes a file and then its directory if that is a node's directory
/// (named by the node id, all digits) left empty: nothing else can be
/// created in it, node ids are unique.
fn remove_file_and_node_dir(path: &StdPath) -> bool {
    if std::fs::remove_file(path).is_err() {
        return false;
    }
    if let Some(dir) = path.parent()
        && dir
            .file_name()
            .and_then(|n| n.to_str())
            .is_some_and(|n| !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()))
    {
        // Fails (and is meant to) while other files are in it.
        let _ = std::fs::remove_dir(dir);
    }
    true
}

/// The paths of every file of a run, for tests and for `elhplan clean`.
pub fn run_files(run: &RunId) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for_each_file(&run.prefix(), &mut |p| out.push(p.to_path_buf()));
    // the HAL providers' operator-stop sockets (`hal::inbox`)
    out.extend(crate::hal::inbox::stop_dir_entries(
        &iceoryx2_root(&run_config(run)),
        &run.prefix(),
    ));
    out.sort();
    out
}

/// iceoryx2's root directory under `config` (this user's [`super::bus_root`]).
fn iceoryx2_root(config: &Config) -> PathBuf {
    PathBuf::from(config.global.root_path().to_string())
}

/// Removes every file of a run (call after all its processes ended, or to
/// clean up after a crashed run). Returns how many files were removed.
/// Refuses (returns 0) while a node of the run is alive.
pub fn remove_run_files(run: &RunId) -> usize {
    let config = run_config(run);
    remove_dead_nodes::<ipc::Service>(&config);
    if !live_nodes::<ipc::Service>(&config).is_empty() {
        tracing::debug!(run = %run, "run still has live nodes; its files stay");
        return 0;
    }
    let mut removed = 0;
    for_each_file(&run.prefix(), &mut |p| {
        if remove_file_and_node_dir(p) {
            removed += 1;
        }
    });
    removed + crate::hal::inbox::remove_dead_stop_dirs(&iceoryx2_root(&config), &run.prefix())
}

/// Counts the files a run still has on disk (tests use it to prove cleanup).
pub fn count_run_files(run: &RunId) -> usize {
    run_files(run).len()
}

/// What [`clean_dead_runs`] did.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct CleanReport {
    /// Prefixes whose files were removed (runs with no live node).
    pub removed_runs: Vec<String>,
    /// Files removed.
    pub removed_files: usize,
    /// Prefixes left alone because a node of theirs is alive.
    pub live_runs: Vec<String>,
}

/// The config of a raw prefix (as found on disk), if iceoryx2 accepts it.
fn prefix_config(prefix: &str) -> Option<Config> {
    let mut config = base_config();
    config.global.prefix = FileName::new(prefix.as_bytes()).ok()?;
    Some(config)
}

/// The candidate run prefixes a file name could belong to. A run id maps
/// `-` to `_`, so `elh_a_b_x` may be run `a` or run `a-b`; every split is a
/// candidate and a file goes only if none of them is live.
fn candidate_prefixes(name: &str) -> Vec<String> {
    let Some(rest) = name.strip_prefix(RUN_PREFIX) else {
        return Vec::new();
    };
    rest.char_indices()
        .filter(|(i, c)| *c == '_' && *i > 0)
        .map(|(i, _)| format!("{RUN_PREFIX}{}", &rest[..=i]))
        // a run id (24) and a domain (`.` and 8) before the closing `_`
        .filter(|p| p.len() <= RUN_PREFIX.len() + 34)
        .collect()
}

/// The runs of this host that have a live node, as run ids (`a-b`, or
/// `a-b.domain` for a run in a bus domain), for messages that must say
/// which runs exist (a mistyped `elhplan estop --run-id`). Read-only.
pub fn live_runs() -> Vec<String> {
    let mut prefixes = std::collections::BTreeSet::new();
    for_each_file(RUN_PREFIX, &mut |p| {
        let name = p
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        prefixes.extend(candidate_prefixes(&name));
    });
    prefixes
        .into_iter()
        .filter(|p| prefix_config(p).is_some_and(|c| !live_nodes::<ipc::Service>(&c).is_empty()))
        .map(|p| {
            // a run id has no `_`: the prefix maps its `-` to `_`, exactly invertible
            p.trim_start_matches(RUN_PREFIX)
                .trim_end_matches('_')
                .replace('_', "-")
        })
        .collect()
}

/// Removes what dead runs left behind: dead nodes' resources, then every
/// `elh_` file none of whose candidate runs has a live node. A parallel run
/// that is alive keeps all its files.
pub fn clean_dead_runs() -> CleanReport {
    use std::collections::{BTreeMap, BTreeSet};
    let mut files: Vec<(PathBuf, Vec<String>)> = Vec::new();
    let mut prefixes = BTreeSet::new();
    for_each_file(RUN_PREFIX, &mut |p| {
        let name = p
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let cands = candidate_prefixes(&name);
        prefixes.extend(cands.iter().cloned());
        files.push((p.to_path_buf(), cands));
    });
    let mut live: BTreeMap<String, bool> = BTreeMap::new();
    for p in &prefixes {
        let is_live = match prefix_config(p) {
            Some(config) => {
                remove_dead_nodes::<ipc::Service>(&config);
                !live_nodes::<ipc::Service>(&config).is_empty()
            }
            None => true,
        };
        live.insert(p.clone(), is_live);
    }
    let mut report = CleanReport::default();
    let mut removed = BTreeSet::new();
    for (path, cands) in &files {
        let held = cands.is_empty() || cands.iter().any(|c| live.get(c) != Some(&false));
        if !held {
            remove_file_and_node_dir(path);
        }
    }
    // Counted by what is gone, whoever removed it: iceoryx2's dead-node
    // cleanup above takes most of a dead run's files itself.
    for (path, cands) in &files {
        if !path.exists() {
            report.removed_files += 1;
            if let Some(c) = cands.last() {
                removed.insert(c.clone());
            }
        }
    }
    // operator-stop sockets of killed providers (a live one refuses nothing)
    report.removed_files +=
        crate::hal::inbox::remove_dead_stop_dirs(&iceoryx2_root(&base_config()), RUN_PREFIX);
    report.removed_runs = removed.into_iter().collect();
    report.live_runs = live
        .into_iter()
        .filter(|(p, l)| *l && !report.removed_runs.contains(p))
        .map(|(p, _)| p)
        .collect();
    report
}

/// The files of `run` that another user owns, with their owner: names a
/// stranger predicted and created first (shown when a node cannot be made).
pub(crate) fn foreign_files(run: &RunId) -> Vec<(PathBuf, u32)> {
    use std::os::unix::fs::MetadataExt;
    let me = my_uid();
    let mut out = Vec::new();
    for_each_file(&run.prefix(), &mut |p| {
        if let Ok(meta) = std::fs::symlink_metadata(p)
            && Some(meta.uid()) != me
        {
            out.push((p.to_path_buf(), meta.uid()));
        }
    });
    out
}

/// Tightens a live run's files to owner-only (0600 files; iceoryx2 creates
/// some shared ones group/world accessible, see docs/architecture.md's safety
/// section). Only files of `run` owned by this user are touched. Returns how
/// many modes were changed.
pub fn restrict_run_files(run: &RunId) -> usize {
    use std::os::unix::fs::{MetadataExt, PermissionsExt};
    let me = my_uid();
    let mut changed = 0;
    for_each_file(&run.prefix(), &mut |p| {
        let Ok(meta) = std::fs::symlink_metadata(p) else {
            return;
        };
        if Some(meta.uid()) != me || !meta.file_type().is_file() {
            return;
        }
        let mode = meta.permissions().mode() & 0o777;
        let tight = mode & 0o700;
        if mode != tight
            && std::fs::set_permissions(p, std::fs::Permissions::from_mode(tight)).is_ok()
        {
            changed += 1;
        }
    });
    changed
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn candidates_cover_every_split() {
        assert_eq!(
            candidate_prefixes("elh_a_b_1f2"),
            vec!["elh_a_".to_string(), "elh_a_b_".to_string()]
        );
        assert!(candidate_prefixes("other_a_").is_empty());
        // a named domain's file is its own run's, never the default domain's
        assert_eq!(
            candidate_prefixes("elh_a.hosta_1f2"),
            vec!["elh_a.hosta_".to_string()]
        );
    }
}
