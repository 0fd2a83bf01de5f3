//! A run's files on disk: dead nodes' leftovers, removal and counting.
//! Everything a run creates carries its prefix, so it can go as a set.

use super::{RunId, run_config};
use iceoryx2::prelude::*;
use std::path::{Path as StdPath, PathBuf};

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

/// Directories where iceoryx2 keeps a run's files.
fn resource_dirs(config: &Config) -> Vec<PathBuf> {
    let root = PathBuf::from(config.global.root_path().to_string());
    vec![root, PathBuf::from("/dev/shm")]
}

fn remove_matching(dir: &StdPath, prefix: &str, removed: &mut usize) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        let name = entry.file_name();
        let name = name.to_string_lossy();
        let Ok(kind) = entry.file_type() else {
            continue;
        };
        if kind.is_dir() {
            remove_matching(&path, prefix, removed);
        } else if name.starts_with(prefix) && std::fs::remove_file(&path).is_ok() {
            *removed += 1;
        }
    }
}

/// Removes every file of a run (call after all its processes ended, or to
/// clean up after a crashed run). Returns how many files were removed.
pub fn remove_run_files(run: &RunId) -> usize {
    let config = run_config(run);
    remove_dead_nodes::<ipc::Service>(&config);
    let mut removed = 0;
    for dir in resource_dirs(&config) {
        remove_matching(&dir, &run.prefix(), &mut removed);
    }
    removed
}

/// Counts the files a run still has on disk (tests use it to prove cleanup).
pub fn count_run_files(run: &RunId) -> usize {
    fn count(dir: &StdPath, prefix: &str, n: &mut usize) {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return;
        };
        for entry in entries.flatten() {
            let Ok(kind) = entry.file_type() else {
                continue;
            };
            if kind.is_dir() {
                count(&entry.path(), prefix, n);
            } else if entry.file_name().to_string_lossy().starts_with(prefix) {
                *n += 1;
            }
        }
    }
    let config = run_config(run);
    let mut n = 0;
    for dir in resource_dirs(&config) {
        count(&dir, &run.prefix(), &mut n);
    }
    n
}
