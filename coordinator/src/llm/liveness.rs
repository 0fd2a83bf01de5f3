//! A hung server told from a slow one. When a request has had no answer for
//! [`LlmConfig::liveness_probe_ms`](super::LlmConfig::liveness_probe_ms),
//! one short `GET {base}/models` asks whether the server answers at all.
//! No answer within [`PROBE_TIMEOUT`]: the request ends as
//! [`ChatError::Hung`] (the reasoner falls back, the circuit breaker counts
//! it), so a hung server costs about 5 s per request, not the whole
//! deadline. An answer of any status (a 401 too): the server lives, and the
//! request goes on to its deadline. The request itself keeps running while
//! the probe is out, and its answer wins if it comes first. A server that
//! cannot answer `/models` while it generates (a single-threaded one) would
//! be taken for hung: set `liveness-probe-ms` to 0 for it.

use super::completion::ChatResponse;
use super::error::ChatError;
use std::future::Future;
use std::time::{Duration, Instant};

/// How long the probe waits for any answer: long enough for a new TLS
/// connection to a remote API, short enough that probe and wait together
/// stay within 5 s of a hung server.
pub const PROBE_TIMEOUT: Duration = Duration::from_secs(2);

/// One `GET {base_url}/models`: `Ok` on any HTTP answer.
pub(super) async fn probe(http: &reqwest::Client, base_url: &str) -> Result<(), String> {
    let url = format!("{}/models", base_url.trim_end_matches('/'));
    match http.get(&url).timeout(PROBE_TIMEOUT).send().await {
        Ok(_) => Ok(()),
        Err(e) if e.is_timeout() => Err(format!("GET {url}: no answer within {PROBE_TIMEOUT:?}")),
        Err(e) => Err(format!("GET {url}: {e}")),
    }
}

/// `work` within `deadline`, probing the server once after `probe_after`
/// (`None`: never) with `probe`.
pub(super) async fn within<W, P>(
    work: W,
    deadline: Duration,
    probe_after: Option<Duration>,
    probe: impl FnOnce() -> P,
) -> Result<ChatResponse, ChatError>
where
    W: Future<Output = Result<ChatResponse, ChatError>>,
    P: Future<Output = Result<(), String>>,
{
    let started = Instant::now();
    tokio::pin!(work);
    let Some(after) = probe_after.filter(|a| *a < deadline) else {
        return tokio::time::timeout(deadline, work)
            .await
            .unwrap_or(Err(ChatError::Deadline(deadline)));
    };
    if let Ok(done) = tokio::time::timeout(after, &mut work).await {
        return done;
    }
    let check = probe();
    tokio::pin!(check);
    tokio::select! {
        done = &mut work => return done,
        alive = &mut check => {
            if let Err(why) = alive {
                return Err(ChatError::Hung { after, why });
            }
        }
    }
    let left = deadline.saturating_sub(started.elapsed());
    tokio::time::timeout(left, work)
        .await
        .unwrap_or(Err(ChatError::Deadline(deadline)))
}

#[cfg(test)]
mod tests {
    use super::*;

    const DEADLINE: Duration = Duration::from_secs(90);

    /// A request whose answer (an error standing for one) comes after `d`.
    async fn answer_after(d: Duration) -> Result<ChatResponse, ChatError> {
        tokio::time::sleep(d).await;
        Err(ChatError::BadBody("stands for an answer".into()))
    }

    /// A probe the server never answers.
    async fn unanswered() -> Result<(), String> {
        tokio::time::sleep(PROBE_TIMEOUT).await;
        Err("no answer".to_string())
    }

    async fn answered() -> Result<(), String> {
        Ok(())
    }

    #[tokio::test(start_paused = true)]
    async fn a_hung_server_ends_the_request_after_the_probe() {
        let t0 = tokio::time::Instant::now();
        let work = answer_after(Duration::from_secs(600));
        let r = within(work, DEADLINE, Some(Duration::from_secs(3)), unanswered).await;
        assert!(matches!(r, Err(ChatError::Hung { .. })), "{r:?}");
        assert_eq!(t0.elapsed(), Duration::from_secs(3) + PROBE_TIMEOUT);
    }

    #[tokio::test(start_paused = true)]
    async fn a_slow_live_server_is_waited_for_until_the_deadline() {
        let t0 = tokio::time::Instant::now();
        let work = answer_after(Duration::from_secs(20));
        let r = within(work, DEADLINE, Some(Duration::from_secs(4)), answered).await;
        assert!(matches!(r, Err(ChatError::BadBody(_))), "the answer: {r:?}");
        assert_eq!(t0.elapsed(), Duration::from_secs(20));
        let work = answer_after(Duration::from_secs(600));
        let r = within(work, DEADLINE, Some(Duration::from_secs(4)), answered).await;
        assert!(matches!(r, Err(ChatError::Deadline(_))), "{r:?}");
    }

    #[tokio::test(start_paused = true)]
    async fn an_answer_during_the_probe_wins() {
        let work = answer_after(Duration::from_millis(4500));
        let r = within(work, DEADLINE, Some(Duration::from_secs(4)), unanswered).await;
        assert!(matches!(r, Err(ChatError::BadBody(_))), "{r:?}");
    }
}
