//! Bounded per-step latency statistics of a cut link: a fixed-size uniform reservoir of
//! samples (Vitter's algorithm R), so memory stays constant however long a run lasts,
//! plus the exact count, sum and maximum. Quantiles are those of the reservoir: exact
//! while a run has at most [`RESERVOIR`] steps, a uniform sample of them after that.

use super::protocol::LinkLatency;

/// Samples kept (32 KB of f64 per cut): enough for a p99 within a fraction of a per cent
/// of rank on any run length.
pub const RESERVOIR: usize = 4096;

/// The waits of one cut, in seconds.
#[derive(Debug, Clone)]
pub struct Reservoir {
    kept: Vec<f64>,
    count: u64,
    sum_secs: f64,
    max_secs: f64,
    /// xorshift64 state: which sample a new one replaces (deterministic; no RNG crate).
    rng: u64,
}

impl Default for Reservoir {
    fn default() -> Reservoir {
        Reservoir { kept: Vec::new(), count: 0, sum_secs: 0.0, max_secs: 0.0, rng: 0x9e37_79b9_7f4a_7c15 }
    }
}

impl Reservoir {
    /// One sample (seconds; negative or NaN is recorded as 0: "no wait").
    pub fn record(&mut self, secs: f64) {
        let secs = if secs.is_finite() && secs > 0.0 { secs } else { 0.0 };
        self.count += 1;
        self.sum_secs += secs;
        self.max_secs = self.max_secs.max(secs);
        if self.kept.len() < RESERVOIR {
            self.kept.push(secs);
            return;
        }
        self.rng ^= self.rng << 13;
        self.rng ^= self.rng >> 7;
        self.rng ^= self.rng << 17;
        let i = self.rng % self.count;
        if let Some(slot) = self.kept.get_mut(i as usize) {
            *slot = secs;
        }
    }

    pub fn count(&self) -> u64 {
        self.count
    }

    /// The figures of the cut `from` (the remote robot) -> `to` (the local cut robot), in
    /// microseconds; all zero with no sample.
    pub fn latency(&self, from: usize, to: usize) -> LinkLatency {
        // The quantile rule of the link bench's round trips (one copy of it).
        let q = super::ping::RoundTrips::of(self.kept.clone());
        LinkLatency {
            from,
            to,
            samples: self.count,
            median_us: q.median_us,
            p99_us: q.p99_us,
            max_us: self.max_secs * 1e6,
            mean_us: if self.count == 0 { 0.0 } else { self.sum_secs / self.count as f64 * 1e6 },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn small_runs_are_exact() {
        let mut r = Reservoir::default();
        for i in 1..=100 {
            r.record(i as f64 * 1e-6);
        }
        r.record(-1.0);
        let l = r.latency(5, 4);
        assert_eq!((l.from, l.to, l.samples), (5, 4, 101));
        assert!((l.median_us - 50.0).abs() < 1e-9, "{l:?}");
        assert!((l.p99_us - 99.0).abs() < 1e-9, "{l:?}");
        assert!((l.max_us - 100.0).abs() < 1e-9, "{l:?}");
        assert!(l.median_us <= l.p99_us && l.p99_us <= l.max_us);
    }

    #[test]
    fn long_runs_stay_bounded_and_representative() {
        let mut r = Reservoir::default();
        let n = 200_000u64;
        for i in 0..n {
            // Uniform over 0..1000 us, in a scrambled order.
            r.record(((i * 7919) % n) as f64 / n as f64 * 1e-3);
        }
        assert_eq!(r.kept.len(), RESERVOIR);
        let l = r.latency(0, 1);
        assert_eq!(l.samples, n);
        assert!((l.median_us - 500.0).abs() < 40.0, "{l:?}");
        assert!((l.p99_us - 990.0).abs() < 15.0, "{l:?}");
        assert!(l.max_us <= 1000.0 && l.max_us > 999.0, "{l:?}");
    }

    #[test]
    fn no_samples_no_figures() {
        let l = Reservoir::default().latency(1, 2);
        assert_eq!((l.samples, l.median_us, l.p99_us, l.max_us), (0, 0.0, 0.0, 0.0));
    }
}
