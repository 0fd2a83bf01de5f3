//! Period statistics of the realtime loop: a fixed histogram of period
//! error (1 µs bins), so recording never allocates and percentiles are exact
//! to the microsecond.

/// Histogram range; errors beyond it land in the last bin (max is exact).
const BINS: usize = 20_000;

/// Period error and overrun statistics.
#[derive(Debug, Clone)]
pub struct PeriodStats {
    bins: Box<[u32]>,
    count: u64,
    max_ns: u64,
    sum_ns: u64,
    overruns: u64,
}

/// A summary for logs and the bench.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Summary {
    /// Iterations recorded.
    pub count: u64,
    /// Median period error, µs.
    pub p50_us: f64,
    /// 99th percentile, µs.
    pub p99_us: f64,
    /// 99.9th percentile, µs.
    pub p999_us: f64,
    /// Largest error, µs.
    pub max_us: f64,
    /// Mean error, µs.
    pub mean_us: f64,
    /// Iterations that started a full period late or more.
    pub overruns: u64,
}

impl Default for PeriodStats {
    fn default() -> Self {
        PeriodStats::new()
    }
}

impl PeriodStats {
    /// Empty statistics (allocates the histogram once).
    pub fn new() -> PeriodStats {
        PeriodStats {
            bins: vec![0; BINS].into_boxed_slice(),
            count: 0,
            max_ns: 0,
            sum_ns: 0,
            overruns: 0,
        }
    }

    /// Records how far an iteration started from its deadline.
    pub fn record(&mut self, error_ns: u64) {
        let bin = ((error_ns / 1000) as usize).min(BINS - 1);
        self.bins[bin] += 1;
        self.count += 1;
        self.max_ns = self.max_ns.max(error_ns);
        self.sum_ns = self.sum_ns.saturating_add(error_ns);
    }

    /// Counts a missed period.
    pub fn overrun(&mut self) {
        self.overruns += 1;
    }

    /// Forgets everything (after warm-up).
    pub fn reset(&mut self) {
        self.bins.iter_mut().for_each(|b| *b = 0);
        self.count = 0;
        self.max_ns = 0;
        self.sum_ns = 0;
        self.overruns = 0;
    }

    fn percentile_us(&self, p: f64) -> f64 {
        if self.count == 0 {
            return 0.0;
        }
        let want = ((self.count as f64) * p).ceil().max(1.0) as u64;
        let mut acc = 0u64;
        for (i, &b) in self.bins.iter().enumerate() {
            acc += b as u64;
            if acc >= want {
                return i as f64;
            }
        }
        (BINS - 1) as f64
    }

    /// p50/p99/p99.9/max/mean and overruns.
    pub fn summary(&self) -> Summary {
        Summary {
            count: self.count,
            p50_us: self.percentile_us(0.5),
            p99_us: self.percentile_us(0.99),
            p999_us: self.percentile_us(0.999),
            max_us: self.max_ns as f64 / 1000.0,
            mean_us: if self.count == 0 {
                0.0
            } else {
                self.sum_ns as f64 / self.count as f64 / 1000.0
            },
            overruns: self.overruns,
        }
    }
}

impl std::fmt::Display for Summary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "n={} p50={:.0}us p99={:.0}us p99.9={:.0}us max={:.1}us mean={:.1}us overruns={}",
            self.count,
            self.p50_us,
            self.p99_us,
            self.p999_us,
            self.max_us,
            self.mean_us,
            self.overruns
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles() {
        let mut s = PeriodStats::new();
        for i in 0..100u64 {
            s.record(i * 1000);
        }
        s.overrun();
        let m = s.summary();
        assert_eq!(m.count, 100);
        assert_eq!(m.p50_us, 49.0);
        assert_eq!(m.p99_us, 98.0);
        assert_eq!(m.max_us, 99.0);
        assert_eq!(m.overruns, 1);
        s.reset();
        assert_eq!(s.summary().count, 0);
    }
}
