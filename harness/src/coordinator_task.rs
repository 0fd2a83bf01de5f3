//! The coordinator as a task of the launcher: waiting until it listens on
//! every robot's services, and aborting it when an episode ends early.
//! Both runners use these.

use coordinator::runtime::{EpisodeOutcome, RuntimeError};
use std::time::Duration;

/// Waits until the coordinator listens on every robot's services (agents
/// may start then); its own error if it ended first.
pub(crate) async fn coordinator_ready(
    coordinator: &mut tokio::task::JoinHandle<Result<EpisodeOutcome, RuntimeError>>,
    ready: tokio::sync::oneshot::Receiver<()>,
    hint: &str,
) -> anyhow::Result<()> {
    if let Ok(Ok(())) = tokio::time::timeout(Duration::from_secs(40), ready).await {
        return Ok(());
    }
    if coordinator.is_finished() {
        return match coordinator.await {
            Ok(Err(e)) => Err(e.into()),
            _ => Err(anyhow::anyhow!("coordinator ended before it was ready")),
        };
    }
    anyhow::bail!("coordinator not ready within 40 s{hint}");
}

/// Aborts the coordinator task when the episode ends early.
pub(crate) struct AbortOnDrop(pub(crate) tokio::task::AbortHandle);

impl Drop for AbortOnDrop {
    fn drop(&mut self) {
        self.0.abort();
    }
}
