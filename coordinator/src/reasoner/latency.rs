//! A latency model for reasoners that answer at once (the heuristic, the
//! synthetic one), so planners can be compared against the time an LLM
//! takes without running one. Per call: overhead + uncached prompt tokens /
//! prefill rate + completion tokens / decode rate, times a mean-one
//! lognormal jitter drawn from (seed, request id), so lockstep episodes
//! repeat. Calls queue for a fixed number of server slots, as they would at
//! a real server; calls for different robots overlap up to that limit.
//!
//! The delay is real (a tokio sleep): in lockstep it costs wall time and
//! IT but no robot time (the sim waits); in realtime robots wait for it,
//! which is what `idle` measures.

use super::{BoxFuture, Reasoner, ReasonerError, ReasonerRequest, Usage};
use std::fmt;
use std::str::FromStr;
use std::sync::Arc;
use std::time::Duration;

/// How long a modelled call takes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LatencyModel {
    /// Fixed cost per call (network, queueing at the provider), seconds.
    pub overhead_s: f64,
    /// Uncached prompt tokens per second.
    pub prefill_tps: f64,
    /// Completion tokens per second.
    pub decode_tps: f64,
    /// Sigma of the lognormal jitter (0: none).
    pub jitter: f64,
    /// Calls served at once; the rest queue.
    pub slots: usize,
}

impl LatencyModel {
    /// Fitted to `bench/llm/household-00-smollm2.*` (SmolLM2-135M, llama.cpp
    /// on this project's 2-core CPU machine): per stage, uncached prompt and
    /// completion tokens against the summed latency give 228 tok/s prefill
    /// and 57 tok/s decode (the third stage is predicted within 0.4 %).
    pub const LOCAL_CPU: LatencyModel = LatencyModel {
        overhead_s: 0.0,
        prefill_tps: 228.0,
        decode_tps: 57.0,
        jitter: 0.2,
        slots: 3,
    };
    /// Assumed, not measured here: an 8B-class model on one consumer GPU
    /// (llama.cpp, 4-bit): 2 000 tok/s prefill, 40 tok/s decode.
    pub const LOCAL_8B: LatencyModel = LatencyModel {
        overhead_s: 0.05,
        prefill_tps: 2000.0,
        decode_tps: 40.0,
        jitter: 0.25,
        slots: 4,
    };
    /// Assumed, not measured here: a hosted chat API: 0.5 s to the first
    /// token, 10 000 tok/s prefill, 100 tok/s decode, wide jitter.
    pub const HOSTED: LatencyModel = LatencyModel {
        overhead_s: 0.5,
        prefill_tps: 10_000.0,
        decode_tps: 100.0,
        jitter: 0.4,
        slots: 8,
    };

    /// A fixed delay per call, no jitter, unlimited overlap up to `slots`.
    pub fn fixed(seconds: f64) -> LatencyModel {
        LatencyModel {
            overhead_s: seconds,
            prefill_tps: f64::INFINITY,
            decode_tps: f64::INFINITY,
            jitter: 0.0,
            slots: 8,
        }
    }

    /// The modelled time of a call that used `usage`; `z` is a standard
    /// normal draw.
    pub fn delay(&self, usage: &Usage, z: f64) -> Duration {
        let uncached = usage
            .prompt_tokens
            .saturating_sub(usage.cached_prompt_tokens) as f64;
        let base = self.overhead_s
            + uncached / self.prefill_tps
            + usage.completion_tokens as f64 / self.decode_tps;
        // mean-one lognormal: exp(sigma z - sigma^2 / 2)
        let factor = (self.jitter * z - self.jitter * self.jitter / 2.0).exp();
        let s = base * factor;
        if s.is_finite() && s > 0.0 {
            Duration::from_secs_f64(s.min(3600.0))
        } else {
            Duration::ZERO
        }
    }
}

impl fmt::Display for LatencyModel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (name, m) in [
            ("local-cpu", Self::LOCAL_CPU),
            ("local-8b", Self::LOCAL_8B),
            ("hosted", Self::HOSTED),
        ] {
            if *self == m {
                return f.write_str(name);
            }
        }
        if self.prefill_tps.is_infinite() && self.decode_tps.is_infinite() && self.jitter == 0.0 {
            return write!(f, "{}s", self.overhead_s);
        }
        write!(
            f,
            "overhead={},prefill={},decode={},jitter={},slots={}",
            self.overhead_s, self.prefill_tps, self.decode_tps, self.jitter, self.slots
        )
    }
}

/// Why a `--reasoner-latency` value does not parse.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "`{0}`: expected local-cpu, local-8b, hosted, a fixed time up to an hour (`2s`, `500ms`) or \
     overhead=S,prefill=TPS,decode=TPS,jitter=SIGMA,slots=N"
)]
pub struct LatencySpecError(String);

/// The longest modelled call, seconds: past an hour a "latency" is a typo
/// (`1e9s`) that would hang every episode, not a reasoner.
pub const MAX_LATENCY_S: f64 = 3600.0;

/// `2s`, `1.5s`, `500ms` as seconds (finite, 0 to [`MAX_LATENCY_S`]);
/// `None` for anything else. The one duration syntax of the CLI's values.
pub fn parse_seconds(v: &str) -> Option<f64> {
    let x = if let Some(ms) = v.strip_suffix("ms") {
        ms.parse::<f64>().ok()? / 1000.0
    } else {
        v.strip_suffix('s')?.parse::<f64>().ok()?
    };
    (x.is_finite() && (0.0..=MAX_LATENCY_S).contains(&x)).then_some(x)
}

impl FromStr for LatencyModel {
    type Err = LatencySpecError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let bad = || LatencySpecError(s.to_string());
        let t = s.trim();
        match t {
            "local-cpu" => return Ok(Self::LOCAL_CPU),
            "local-8b" => return Ok(Self::LOCAL_8B),
            "hosted" => return Ok(Self::HOSTED),
            _ => {}
        }
        if !t.contains('=') {
            return parse_seconds(t).map(Self::fixed).ok_or_else(bad);
        }
        let mut m = LatencyModel::fixed(0.0);
        for part in t.split(',') {
            let (k, v) = part.split_once('=').ok_or_else(bad)?;
            let num = v
                .trim()
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite() && *x >= 0.0);
            match k.trim() {
                "overhead" => m.overhead_s = parse_seconds(v.trim()).or(num).ok_or_else(bad)?,
                "prefill" => m.prefill_tps = num.filter(|x| *x > 0.0).ok_or_else(bad)?,
                "decode" => m.decode_tps = num.filter(|x| *x > 0.0).ok_or_else(bad)?,
                "jitter" => m.jitter = num.filter(|x| *x <= 3.0).ok_or_else(bad)?,
                "slots" => {
                    m.slots = v
                        .trim()
                        .parse::<usize>()
                        .ok()
                        .filter(|n| *n > 0)
                        .ok_or_else(bad)?
                }
                _ => return Err(bad()),
            }
        }
        Ok(m)
    }
}

/// A reasoner whose answers arrive after the modelled delay.
pub struct Delayed {
    inner: Arc<dyn Reasoner>,
    model: LatencyModel,
    seed: u64,
    slots: Arc<tokio::sync::Semaphore>,
}

impl Delayed {
    /// Wraps `inner`; `seed` fixes the jitter.
    pub fn new(inner: Arc<dyn Reasoner>, model: LatencyModel, seed: u64) -> Delayed {
        Delayed {
            slots: Arc::new(tokio::sync::Semaphore::new(model.slots.max(1))),
            inner,
            model,
            seed,
        }
    }
}

/// A standard normal draw from (seed, id): Box-Muller on two uniforms.
fn normal(seed: u64, id: u64) -> f64 {
    let mut rng = fastrand::Rng::with_seed(seed ^ id.wrapping_mul(0x9E37_79B9_7F4A_7C15));
    let u1 = rng.f64().max(f64::MIN_POSITIVE);
    let u2 = rng.f64();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

impl Reasoner for Delayed {
    fn name(&self) -> String {
        format!("{}+latency:{}", self.inner.name(), self.model)
    }

    fn call(
        &self,
        req: ReasonerRequest,
    ) -> BoxFuture<Result<super::ReasonerAnswer, ReasonerError>> {
        let z = normal(self.seed, req.id);
        let answer = self.inner.call(req);
        let model = self.model;
        let slots = Arc::clone(&self.slots);
        Box::pin(async move {
            let mut a = answer.await?;
            let wait = model.delay(&a.usage, z);
            // Queue for a server slot, then "compute"; the permit is held
            // for the modelled time only.
            let asked = tokio::time::Instant::now();
            let _permit = slots
                .acquire_owned()
                .await
                .map_err(|_| ReasonerError::Cancelled)?;
            tokio::time::sleep(wait).await;
            a.latency += asked.elapsed();
            Ok(a)
        })
    }

    fn for_episode(&self) -> Option<Arc<dyn Reasoner>> {
        // A server per episode: parallel benchmark episodes do not queue
        // behind each other.
        let inner = self
            .inner
            .for_episode()
            .unwrap_or_else(|| Arc::clone(&self.inner));
        Some(Arc::new(Delayed::new(inner, self.model, self.seed)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn usage(p: u64, cached: u64, c: u64) -> Usage {
        Usage {
            prompt_tokens: p,
            completion_tokens: c,
            cached_prompt_tokens: cached,
            estimated: true,
        }
    }

    #[test]
    fn local_cpu_reproduces_the_measured_smollm2_stages() {
        // bench/llm/household-00-smollm2.json, per stage: (prompt, cached,
        // completion, summed latency s)
        for (p, cached, c, measured) in [
            (21_048, 16_223, 3_840, 88.44),
            (15_064, 9_483, 2_304, 65.06),
            (46_060, 30_012, 5_015, 158.11),
        ] {
            let m = LatencyModel {
                jitter: 0.0,
                ..LatencyModel::LOCAL_CPU
            };
            let got = m.delay(&usage(p, cached, c), 0.0).as_secs_f64();
            assert!(
                (got - measured).abs() / measured < 0.02,
                "{got} vs {measured}"
            );
        }
    }

    #[test]
    fn specs_parse_and_print() {
        assert_eq!("2s".parse::<LatencyModel>(), Ok(LatencyModel::fixed(2.0)));
        assert_eq!(
            "500ms".parse::<LatencyModel>(),
            Ok(LatencyModel::fixed(0.5))
        );
        assert_eq!("hosted".parse(), Ok(LatencyModel::HOSTED));
        let m: LatencyModel = "prefill=1000,decode=50,overhead=0.2,slots=2"
            .parse()
            .expect("parses");
        assert_eq!((m.prefill_tps, m.decode_tps, m.slots), (1000.0, 50.0, 2));
        assert_eq!(m.to_string().parse::<LatencyModel>(), Ok(m));
        for bad in [
            "", "fast", "-1s", "infs", "NaNs", "slots=0", "decode=0", "x=1",
        ] {
            assert!(bad.parse::<LatencyModel>().is_err(), "{bad}");
        }
        assert_eq!(LatencyModel::fixed(2.0).to_string(), "2s");
    }

    #[test]
    fn jitter_has_mean_one_and_is_seeded() {
        let m = LatencyModel::fixed(1.0);
        let m = LatencyModel { jitter: 0.4, ..m };
        let n = 20_000;
        let mean: f64 = (0..n)
            .map(|i| m.delay(&Usage::default(), normal(7, i)).as_secs_f64())
            .sum::<f64>()
            / n as f64;
        assert!((mean - 1.0).abs() < 0.02, "{mean}");
        assert_eq!(normal(7, 3), normal(7, 3));
        assert_ne!(normal(7, 3), normal(8, 3));
    }

    fn request(id: u64) -> ReasonerRequest {
        use crate::memory::StateEstimate;
        use crate::planner::testkit;
        use shared_types::{RobotId, SuiteKind};
        let s = StateEstimate::from_brief(&testkit::brief(SuiteKind::Transport, 2, 1, 0))
            .expect("brief");
        ReasonerRequest {
            id,
            kind: super::super::RequestKind::Construct {
                robots: vec![RobotId(0), RobotId(1)],
            },
            state: Arc::new(s),
            chains: vec![None, None],
            with_intention: true,
        }
    }

    #[tokio::test(start_paused = true)]
    async fn calls_queue_for_slots() {
        let inner: Arc<dyn Reasoner> = Arc::new(crate::heuristic::HeuristicReasoner::new());
        let m = LatencyModel {
            slots: 2,
            ..LatencyModel::fixed(1.0)
        };
        let d = Delayed::new(inner, m, 0);
        let reqs = (1..=3).map(request);
        let t0 = tokio::time::Instant::now();
        let calls: Vec<_> = reqs.into_iter().map(|r| d.call(r)).collect();
        let mut done = Vec::new();
        for c in calls {
            let h = tokio::spawn(c);
            done.push(h);
        }
        let mut ends = Vec::new();
        for h in done {
            let a = h.await.expect("joins").expect("answers");
            assert!(a.latency >= Duration::from_secs(1));
            ends.push(t0.elapsed());
        }
        // two overlap, the third waits for a slot
        assert!(ends[2] >= Duration::from_secs(2), "{ends:?}");
        assert!(ends[1] < Duration::from_millis(1500), "{ends:?}");
    }
}
