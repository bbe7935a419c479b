//! Reading the `.hgrm` files that `refspread run` and `soak` write
//! (`latency/<hop>.hgrm`): HdrHistogram's *percentile distribution* text
//! (Java's `outputPercentileDistribution`, not the compressed V2 log
//! encoding), values in microseconds. Each row is a value, its percentile,
//! the total count up to it and `1/(1-percentile)`; the footer has the mean,
//! the maximum and the total count.
//!
//! The rows are the histogram's cumulative distribution at HdrHistogram's
//! percentile steps: the count between two rows is attributed to the upper
//! row's value (the highest value of its bucket, what the writer prints), so
//! sampling draws a recorded value with its recorded frequency, and every
//! printed percentile reads back as printed.

use super::rng::SplitMix64;
use std::path::Path;

/// An empirical latency distribution read from an `.hgrm` file.
#[derive(Debug, Clone, PartialEq)]
pub struct Hgrm {
    /// Distinct values [ns], increasing.
    values_ns: Vec<u64>,
    /// Cumulative count up to and including each value.
    cumulative: Vec<u64>,
    /// Where it came from.
    pub path: String,
}

impl Hgrm {
    /// Read and check an `.hgrm` file.
    pub fn read(path: &Path) -> Result<Hgrm, String> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| format!("cannot read the .hgrm file {}: {e}", path.display()))?;
        Hgrm::parse(&text, &path.display().to_string())
    }

    /// Parse the text of an `.hgrm` file (`origin` names it in errors).
    pub fn parse(text: &str, origin: &str) -> Result<Hgrm, String> {
        let bad = |line: usize, why: &str| {
            format!(
                "{origin}: line {line}: {why} (not an .hgrm percentile distribution as `refspread run` writes)"
            )
        };
        let mut values_ns: Vec<u64> = vec![];
        let mut cumulative: Vec<u64> = vec![];
        let mut header = false;
        let mut footer_total = None;
        for (i, line) in text.lines().enumerate() {
            let n = i + 1;
            let l = line.trim();
            if l.is_empty() {
                continue;
            }
            if l.starts_with("Value") {
                header = true;
                continue;
            }
            if let Some(rest) = l.strip_prefix("#[") {
                if let Some((_, total)) = rest.split_once("Total count") {
                    let total = total.trim_start_matches([' ', '=']).trim_end_matches(']');
                    footer_total = Some(
                        total
                            .trim()
                            .parse::<u64>()
                            .map_err(|_| bad(n, "unreadable total count"))?,
                    );
                }
                continue;
            }
            if !header {
                return Err(bad(
                    n,
                    "no `Value Percentile TotalCount` header before the rows",
                ));
            }
            let f: Vec<&str> = l.split_whitespace().collect();
            if !(3..=4).contains(&f.len()) {
                return Err(bad(
                    n,
                    "expected value, percentile, total count[, 1/(1-percentile)]",
                ));
            }
            let us: f64 = f[0]
                .parse()
                .map_err(|_| bad(n, "the value is not a number"))?;
            let q: f64 = f[1]
                .parse()
                .map_err(|_| bad(n, "the percentile is not a number"))?;
            let count: u64 = f[2]
                .parse()
                .map_err(|_| bad(n, "the total count is not a whole number"))?;
            if !(us.is_finite() && us >= 0.0) {
                return Err(bad(n, "the value must be a latency >= 0"));
            }
            if !(0.0..=1.0).contains(&q) {
                return Err(bad(n, "the percentile must be in [0, 1]"));
            }
            let ns = (us * 1000.0).round() as u64;
            match (values_ns.last(), cumulative.last()) {
                (Some(&v), Some(&c)) if ns < v || count < c => {
                    return Err(bad(n, "values and counts must not decrease"));
                }
                (Some(&v), Some(&c)) if ns == v || count == c => {
                    // The same bucket on the next percentile step, or no count between.
                    if count > c {
                        *cumulative.last_mut().expect("non-empty") = count;
                    }
                }
                _ => {
                    values_ns.push(ns);
                    cumulative.push(count);
                }
            }
        }
        let total = cumulative.last().copied().unwrap_or(0);
        if total == 0 {
            return Err(format!(
                "{origin}: no recorded values (an empty .hgrm file)"
            ));
        }
        if let Some(t) = footer_total
            && t != total
        {
            return Err(format!(
                "{origin}: the rows count {total} values but the footer says {t} (a truncated .hgrm file?)"
            ));
        }
        Ok(Hgrm {
            values_ns,
            cumulative,
            path: origin.to_owned(),
        })
    }

    /// Values recorded.
    pub fn count(&self) -> u64 {
        *self.cumulative.last().expect("checked non-empty")
    }

    /// The distinct values [ns] and their own counts.
    pub fn counts(&self) -> impl Iterator<Item = (u64, u64)> + '_ {
        let mut previous = 0;
        self.values_ns
            .iter()
            .zip(&self.cumulative)
            .map(move |(&v, &c)| {
                let n = c - previous;
                previous = c;
                (v, n)
            })
    }

    /// The mean [s].
    pub fn mean(&self) -> f64 {
        let sum: f64 = self.counts().map(|(v, n)| v as f64 * n as f64).sum();
        sum / self.count() as f64 * 1e-9
    }

    /// One draw [s]: a recorded value with its recorded frequency.
    pub fn sample(&self, rng: &mut SplitMix64) -> f64 {
        let r = (rng.uniform() * self.count() as f64) as u64;
        let i = self.cumulative.partition_point(|&c| c <= r);
        self.values_ns[i.min(self.values_ns.len() - 1)] as f64 * 1e-9
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SMALL: &str = "       Value     Percentile TotalCount 1/(1-Percentile)

       1.000 0.000000000000          1           1.00
       2.000 0.500000000000          2           2.00
       2.000 0.750000000000          2           4.00
       9.000 1.000000000000          4
#[Mean    =        3.500, StdDeviation   =        3.279]
#[Max     =        9.000, Total count    =            4]
#[Buckets =           27, SubBuckets     =         2048]
";

    #[test]
    fn rows_become_values_with_their_own_counts() {
        let h = Hgrm::parse(SMALL, "small.hgrm").unwrap();
        assert_eq!(
            h.counts().collect::<Vec<_>>(),
            [(1000, 1), (2000, 1), (9000, 2)]
        );
        assert_eq!(h.count(), 4);
        assert!((h.mean() - 5.25e-6).abs() < 1e-15);
        let mut r = SplitMix64::new(1);
        let n = 40_000;
        let nines = (0..n).filter(|_| h.sample(&mut r) == 9e-6).count();
        assert!((nines as f64 / n as f64 - 0.5).abs() < 0.01, "{nines}");
    }

    #[test]
    fn malformed_hgrm_files_are_refused_naming_the_file_and_line() {
        for (text, says) in [
            ("", "empty"),
            ("1.0 0.5 3\n", "line 1: no `Value"),
            (
                "Value Percentile TotalCount\n1.0 x 3\n",
                "line 2: the percentile",
            ),
            (
                "Value Percentile TotalCount\n2.0 0.5 3\n1.0 0.9 4\n",
                "line 3: values and counts must not decrease",
            ),
            (
                "Value Percentile TotalCount\n2.0 0.5 3\n#[Max = 2.0, Total count = 9]\n",
                "footer says 9",
            ),
        ] {
            let e = Hgrm::parse(text, "x.hgrm").unwrap_err();
            assert!(e.starts_with("x.hgrm: "), "{e}");
            assert!(e.contains(says), "{text:?}: {e}");
        }
    }
}
