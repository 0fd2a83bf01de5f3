//! `--record`: the run's MCAP recording, started before the run's
//! providers publish and finished before its shared memory goes (a run
//! with a live node keeps its files), with the run's provenance as the
//! file's metadata and the reasoner exchanges on their own channel.

use crate::spec::EpisodeSpec;
use coordinator::exchange::Mirror;
use record::{EventTap, RecordOptions, RecordStats, Recording};
use shared_types::bus::RunId;
use std::collections::BTreeMap;
use std::sync::Arc;

/// The file of each episode's recording in a bench (`--record`).
pub const FILE_NAME: &str = "recording.mcap";

/// A recording in progress, or why it could not start.
pub type Started = Option<Result<Recording, String>>;

/// Starts recording `spec`'s run when it asks for it, on the service kind
/// of its runner (`ipc` for processes, `local` in-process).
pub fn start<S>(spec: &EpisodeSpec, run: &RunId) -> Started
where
    S: iceoryx2::prelude::Service + 'static,
{
    let path = spec.record.as_ref()?;
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty())
        && let Err(e) = std::fs::create_dir_all(dir)
    {
        return Some(Err(format!("{}: {e}", dir.display())));
    }
    let opts = RecordOptions::new(path.clone(), usize::from(spec.robots), provenance(spec))
        .in_background(spec.clock == coordinator::runtime::ClockMode::Realtime);
    Some(Recording::start::<S>(run, &opts).map_err(|e| e.to_string()))
}

/// The mirror that puts each exchange on the recording's channel.
pub fn exchange_mirror(started: &Started) -> Option<Mirror> {
    let tap: EventTap = started.as_ref()?.as_ref().ok()?.exchanges();
    Some(Box::new(move |line: &str| tap.send(line.to_string())))
}

/// The tap that puts the planner's events on the recording's channel.
pub fn planner_tap(started: &Started) -> Option<coordinator::runtime::PlannerTap> {
    let tap: EventTap = started.as_ref()?.as_ref().ok()?.planner_events();
    Some(coordinator::runtime::PlannerTap(Arc::new(
        move |line: String| tap.send(line),
    )))
}

/// Ends the recording; what it holds (or why there is none) for the result.
pub fn finish(started: Started) -> Option<RecordStats> {
    match started? {
        Ok(r) => {
            let stats = r.finish();
            if stats.dropped > 0 {
                tracing::warn!(
                    "recording {}: {} samples dropped (see its `elhplan.recorder` metadata)",
                    stats.path,
                    stats.dropped
                );
            }
            Some(stats)
        }
        Err(e) => {
            tracing::error!("{e}; the run goes on unrecorded");
            Some(RecordStats {
                error: Some(e),
                ..RecordStats::default()
            })
        }
    }
}

fn provenance(spec: &EpisodeSpec) -> BTreeMap<String, String> {
    let mut m = BTreeMap::from([
        ("task".to_string(), spec.task.label()),
        ("planner".to_string(), spec.planner.mode.to_string()),
        ("trial".to_string(), spec.trial.to_string()),
        (
            "clock".to_string(),
            format!("{:?}", spec.clock).to_lowercase(),
        ),
        (
            "commit".to_string(),
            coordinator::provenance::GIT_COMMIT.to_string(),
        ),
        (
            "prompts_hash".to_string(),
            coordinator::provenance::prompts_hash(),
        ),
        ("version".to_string(), crate::spec::version()),
    ]);
    if let Some(s) = spec.seed {
        m.insert("seed".into(), s.to_string());
    }
    match &spec.task {
        crate::spec::TaskRef::File(p) => {
            m.insert("task_file".into(), p.display().to_string());
        }
        crate::spec::TaskRef::Site(p) => {
            m.insert("site_file".into(), p.display().to_string());
        }
        crate::spec::TaskRef::Suite { .. } => {}
    }
    m
}
