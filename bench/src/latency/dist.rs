//! One latency distribution as the study reports it: percentiles in
//! microseconds and the fraction above the "late" threshold (0.2 period).

use hdrhistogram::Histogram;

/// A histogram of nanoseconds, 1 ns to 100 s, 3 significant digits.
pub fn hist() -> Histogram<u64> {
    Histogram::new_with_bounds(1, 100_000_000_000, 3).expect("valid histogram bounds")
}

/// Percentiles [us] and the late fraction of one distribution.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Dist {
    /// Values recorded (with coordinated-omission correction in realtime round trips).
    pub count: u64,
    /// Median [us].
    pub p50_us: f64,
    /// 90th percentile [us].
    pub p90_us: f64,
    /// 99th percentile [us].
    pub p99_us: f64,
    /// 99.9th percentile [us].
    pub p999_us: f64,
    /// Maximum [us].
    pub max_us: f64,
    /// Fraction of values above 0.2 period.
    pub late_fraction: f64,
}

impl Dist {
    /// The distribution of `h` (ns); late means more than `period_ns / 5`.
    pub fn of(h: &Histogram<u64>, period_ns: u64) -> Dist {
        if h.is_empty() {
            return Dist::default();
        }
        let us = |q: f64| h.value_at_quantile(q) as f64 / 1000.0;
        Dist {
            count: h.len(),
            p50_us: us(0.5),
            p90_us: us(0.9),
            p99_us: us(0.99),
            p999_us: us(0.999),
            max_us: h.max() as f64 / 1000.0,
            late_fraction: 1.0 - h.quantile_below(period_ns / 5),
        }
    }

    /// From the pipeline's percentile object (`p50`, ..., `count`, in us).
    pub fn from_percentiles(v: &serde_json::Value, late_fraction: f64) -> Dist {
        let f = |k: &str| v[k].as_f64().unwrap_or(f64::NAN);
        Dist {
            count: v["count"].as_u64().unwrap_or(0),
            p50_us: f("p50"),
            p90_us: f("p90"),
            p99_us: f("p99"),
            p999_us: f("p999"),
            max_us: f("max"),
            late_fraction,
        }
    }
}
