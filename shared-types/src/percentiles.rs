//! Median, tail and maximum of a set of durations: one definition of p50
//! and p99 for every figure the project reports (the coordinator's
//! dispatch and tick costs, `elhplan inspect`'s report -> action).

use serde::{Deserialize, Serialize};

/// Median, tail and maximum of a set of durations, in microseconds.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, rename_all = "kebab-case")]
pub struct Percentiles {
    /// How many samples.
    pub samples: u64,
    /// Median, µs.
    pub p50_us: f64,
    /// 99th percentile, µs.
    pub p99_us: f64,
    /// Largest, µs.
    pub max_us: f64,
}

impl Percentiles {
    /// From raw samples in nanoseconds (sorted in place).
    pub fn of(samples: &mut [u64]) -> Percentiles {
        if samples.is_empty() {
            return Percentiles::default();
        }
        samples.sort_unstable();
        let at = |q: f64| {
            let i = ((samples.len() - 1) as f64 * q).round() as usize;
            samples[i.min(samples.len() - 1)] as f64 / 1000.0
        };
        Percentiles {
            samples: samples.len() as u64,
            p50_us: at(0.5),
            p99_us: at(0.99),
            max_us: at(1.0),
        }
    }
}
