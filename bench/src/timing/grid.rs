//! The study's grid: control rates × command delays (each the centre of a
//! jitter distribution) × controllers, under one loss probability and one
//! set of actuator limits. Every cell's delay is written as the `--inject`
//! text that `refspread run` takes, and parsed back by the same parser
//! ([`Delay::parse`]): the in-process study and the three-process pipeline
//! (`--validate-pipeline`) draw from one distribution, bit for bit.

use refspread::control::ControllerKind;
use refspread_plant::timing::{DelaySource, Hgrm, parse_duration};
use std::path::Path;
use std::sync::Arc;

/// Most delays (or rates) one study takes.
const MAX_POINTS: usize = 200;

/// Parse `--rates`: control rates [Hz], each in `[1, 1e6]`.
pub fn parse_rates(values: &[f64]) -> Result<Vec<f64>, String> {
    if values.is_empty() || values.len() > MAX_POINTS {
        return Err(format!(
            "--rates: give 1 to {MAX_POINTS} control rates, e.g. 250,500,1000"
        ));
    }
    let mut out = vec![];
    for &r in values {
        if !(r.is_finite() && (1.0..=1e6).contains(&r)) {
            return Err(format!(
                "--rates: {r} is not a control rate (must be in [1, 1e6] Hz)"
            ));
        }
        if !out.contains(&r) {
            out.push(r);
        }
    }
    out.sort_by(f64::total_cmp);
    Ok(out)
}

/// Parse `--delays`: `LO:HI:N` (N evenly spaced delays from LO to HI,
/// e.g. `0:2ms:9`) or a list `0,500us,1ms`. Delays are durations
/// ([`parse_duration`]) and never negative.
pub fn parse_delays(text: &str) -> Result<Vec<f64>, String> {
    const FLAG: &str = "--delays";
    let parts: Vec<&str> = text.split(':').collect();
    let mut out = if let [lo, hi, n] = parts[..] {
        let (lo, hi) = (parse_duration(lo, FLAG)?, parse_duration(hi, FLAG)?);
        let n: usize = n.trim().parse().map_err(|_| {
            format!("{FLAG}: N {n:?} is not a whole number (expected LO:HI:N, e.g. 0:2ms:9)")
        })?;
        if hi < lo {
            return Err(format!("{FLAG}: {text:?}: HI is below LO"));
        }
        if n == 0 || n > MAX_POINTS || (n == 1 && hi != lo) {
            return Err(format!(
                "{FLAG}: {text:?}: N must be in 2..={MAX_POINTS} (or 1 with LO = HI)"
            ));
        }
        // On the nanosecond grid, so that 0:200ms:9 gives 75 ms, not 75.00000000000001.
        (0..n)
            .map(|i| {
                if i + 1 == n {
                    hi
                } else {
                    let d = lo + (hi - lo) * i as f64 / (n - 1).max(1) as f64;
                    (d * 1e9).round() / 1e9
                }
            })
            .collect()
    } else if parts.len() == 1 {
        text.split(',')
            .map(|d| parse_duration(d, FLAG))
            .collect::<Result<Vec<f64>, String>>()?
    } else {
        return Err(format!(
            "{FLAG}: {text:?}: expected LO:HI:N (e.g. 0:2ms:9) or a list (e.g. 0,500us,1ms)"
        ));
    };
    if out.len() > MAX_POINTS {
        return Err(format!("{FLAG}: at most {MAX_POINTS} delays"));
    }
    out.sort_by(f64::total_cmp);
    out.dedup();
    Ok(out)
}

/// `--jitter`: how the delay of a cell varies around its grid value `d`.
#[derive(Debug, Clone, PartialEq)]
pub enum Jitter {
    /// Every command is delayed by exactly `d`.
    None,
    /// Uniform of width `w` centred on `d`, its lower end clipped at 0.
    Uniform(f64),
    /// Normal with mean `d` and this standard deviation, truncated at 0.
    Normal(f64),
    /// `d` plus an exponential draw with this mean.
    Exp(f64),
    /// `d` plus a draw of this recorded latency distribution.
    Hgrm(String, Arc<Hgrm>),
    /// `d` plus the delay a realtime run recorded for each tick (its
    /// `timing.csv` or its directory; lost where it was lost).
    Trace(String),
}

impl Jitter {
    /// Parse `none|uniform:W|normal:SD|exp:MEAN|hgrm:FILE|trace:RUN`.
    pub fn parse(text: &str) -> Result<Jitter, String> {
        const FLAG: &str = "--jitter";
        let t = text.trim();
        if t == "none" {
            return Ok(Jitter::None);
        }
        let expected = "expected none, uniform:W, normal:SD, exp:MEAN, hgrm:FILE or trace:RUN";
        let Some((kind, arg)) = t.split_once(':') else {
            return Err(format!("{FLAG}: {text:?}: {expected}"));
        };
        match kind {
            "uniform" => parse_duration(arg, FLAG).map(Jitter::Uniform),
            "normal" => parse_duration(arg, FLAG).map(Jitter::Normal),
            "exp" => parse_duration(arg, FLAG).map(Jitter::Exp),
            "hgrm" => Hgrm::read(Path::new(arg))
                .map(|h| Jitter::Hgrm(arg.to_owned(), Arc::new(h)))
                .map_err(|e| format!("{FLAG}: {e}")),
            "trace" => DelaySource::parse(t, FLAG).map(|_| Jitter::Trace(arg.to_owned())),
            _ => Err(format!("{FLAG}: {text:?}: {expected}")),
        }
    }

    /// The text form, as given.
    pub fn label(&self) -> String {
        match self {
            Jitter::None => "none".into(),
            Jitter::Uniform(w) => format!("uniform:{}", duration(*w)),
            Jitter::Normal(sd) => format!("normal:{}", duration(*sd)),
            Jitter::Exp(m) => format!("exp:{}", duration(*m)),
            Jitter::Hgrm(file, _) => format!("hgrm:{file}"),
            Jitter::Trace(run) => format!("trace:{run}"),
        }
    }

    /// The command-delay distribution of a cell with delay `d`, as the
    /// `--inject` text of `refspread run` (durations in seconds, in Rust's
    /// shortest round-trip form, so that parsing gives back the same
    /// `f64`s).
    pub fn inject(&self, d: f64) -> String {
        let s = |x: f64| format!("{x}s");
        match self {
            Jitter::None => s(d),
            Jitter::Uniform(w) => {
                format!("uniform:{}..{}", s((d - w / 2.0).max(0.0)), s(d + w / 2.0))
            }
            Jitter::Normal(sd) => format!("normal:{},{}", s(d), s(*sd)),
            Jitter::Exp(m) => format!("{}+exp:{}", s(d), s(*m)),
            Jitter::Hgrm(file, _) => format!("{}+hgrm:{file}", s(d)),
            Jitter::Trace(run) => format!("{}+trace:{run}", s(d)),
        }
    }
}

/// A delay in microseconds, rounded to the nanosecond (for reports).
pub fn micros(seconds: f64) -> f64 {
    (seconds * 1e9).round() / 1e3
}

/// A duration for labels: `250us`, `1.5ms`.
pub fn duration(seconds: f64) -> String {
    let us = seconds * 1e6;
    if us != 0.0 && us.abs() >= 1000.0 {
        format!("{}ms", round6(us / 1000.0))
    } else {
        format!("{}us", round6(us))
    }
}

fn round6(x: f64) -> f64 {
    (x * 1e6).round() / 1e6
}

/// One cell of the grid.
#[derive(Debug, Clone, PartialEq)]
pub struct Cell {
    /// Index into the study's rates.
    pub rate: usize,
    /// Index into the study's delays.
    pub delay: usize,
    /// The controller.
    pub controller: ControllerKind,
    /// The cell's command-delay distribution as `--inject` text.
    pub inject: String,
    /// ... and parsed.
    pub dist: DelaySource,
}

/// Every cell: rates outermost, then delays, then controllers.
pub fn cells(
    rates: &[f64],
    delays: &[f64],
    controllers: &[ControllerKind],
    jitter: &Jitter,
) -> Result<Vec<Cell>, String> {
    let mut out = vec![];
    for rate in 0..rates.len() {
        for (delay, &d) in delays.iter().enumerate() {
            let inject = jitter.inject(d);
            let dist = DelaySource::parse(&inject, "--delays/--jitter")?;
            for &controller in controllers {
                out.push(Cell {
                    rate,
                    delay,
                    controller,
                    inject: inject.clone(),
                    dist: dist.clone(),
                });
            }
        }
    }
    Ok(out)
}

/// Parse `--controllers rs,classic`.
pub fn parse_controllers(text: &str) -> Result<Vec<ControllerKind>, String> {
    let mut out = vec![];
    for c in text.split(',') {
        let k: ControllerKind = c
            .trim()
            .parse()
            .map_err(|e: String| format!("--controllers: {e}"))?;
        if !out.contains(&k) {
            out.push(k);
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use refspread_plant::timing::Delay;

    #[test]
    fn delays_are_an_even_range_or_a_list_and_never_negative() {
        let d = parse_delays("0:2ms:9").unwrap();
        assert_eq!(d.len(), 9);
        assert_eq!((d[0], d[4], d[8]), (0.0, 1e-3, 2e-3));
        assert!(d.windows(2).all(|w| (w[1] - w[0] - 2.5e-4).abs() < 1e-15));
        assert_eq!(parse_delays("0:200ms:9").unwrap()[3], 0.075);
        assert_eq!(parse_delays("1ms,0,500us").unwrap(), [0.0, 5e-4, 1e-3]);
        for (bad, says) in [
            ("-1ms", "--delays: \"-1ms\" is a negative delay"),
            ("0:-1ms:3", "negative delay"),
            ("2ms:1ms:3", "HI is below LO"),
            ("0:1ms:0", "N must be"),
            ("0:1ms", "expected LO:HI:N"),
            ("1", "has no unit"),
        ] {
            let e = parse_delays(bad).unwrap_err();
            assert!(
                e.starts_with("--delays: ") && e.contains(says),
                "{bad}: {e}"
            );
        }
    }

    #[test]
    fn rates_must_be_positive() {
        assert_eq!(
            parse_rates(&[1000.0, 250.0, 1000.0]).unwrap(),
            [250.0, 1000.0]
        );
        for bad in [0.0, -5.0, f64::NAN, 2e6] {
            let e = parse_rates(&[bad]).unwrap_err();
            assert!(e.starts_with("--rates: "), "{e}");
        }
    }

    /// The `--inject` text of a cell parses back to the distribution meant,
    /// with the grid's delays bit for bit.
    #[test]
    fn a_cells_inject_text_is_its_distribution() {
        for d in parse_delays("0:2ms:9").unwrap() {
            assert_eq!(
                Delay::parse(&Jitter::None.inject(d), "x").unwrap(),
                Delay::Fixed(d)
            );
            assert_eq!(
                Delay::parse(&Jitter::Normal(2e-4).inject(d), "x").unwrap(),
                Delay::Normal { mean: d, sd: 2e-4 }
            );
        }
        assert_eq!(
            Delay::parse(&Jitter::Uniform(1e-3).inject(2e-3), "x").unwrap(),
            Delay::Uniform {
                lo: 2e-3 - 5e-4,
                hi: 2e-3 + 5e-4
            }
        );
        assert_eq!(
            Delay::parse(&Jitter::Uniform(1e-3).inject(2.5e-4), "x").unwrap(),
            Delay::Uniform {
                lo: 0.0,
                hi: 2.5e-4 + 5e-4
            }
        );
        assert_eq!(
            Delay::parse(&Jitter::Exp(5e-4).inject(1e-3), "x").unwrap(),
            Delay::Offset(1e-3, Box::new(Delay::Exp { mean: 5e-4 }))
        );
        assert_eq!(
            Jitter::parse("uniform:200us").unwrap(),
            Jitter::Uniform(2e-4)
        );
        assert_eq!(
            Jitter::parse("uniform:200us").unwrap().label(),
            "uniform:200us"
        );
        for (bad, says) in [
            ("gauss:1ms", "expected none"),
            ("normal:-1ms", "negative delay"),
            ("hgrm:/nonexistent.hgrm", "cannot read the .hgrm file"),
        ] {
            let e = Jitter::parse(bad).unwrap_err();
            assert!(
                e.starts_with("--jitter: ") && e.contains(says),
                "{bad}: {e}"
            );
        }
    }

    #[test]
    fn controllers_parse_and_unknown_ones_are_named() {
        assert_eq!(
            parse_controllers("rs,classic,rs").unwrap(),
            [ControllerKind::Rs, ControllerKind::Classic]
        );
        assert!(
            parse_controllers("pid")
                .unwrap_err()
                .starts_with("--controllers: ")
        );
    }

    /// An `.hgrm` file as `run` writes it (the analyzer's histogram and
    /// writer) reads back with the same total, and every printed row reads
    /// back as printed: `P(d <= value) = TotalCount / total`.
    #[test]
    fn hgrm_input_round_trips_the_histograms_run_writes() {
        use hdrhistogram::Histogram;
        use refspread_analyzer::output::percentile_distribution;
        use refspread_plant::timing::SplitMix64;
        let mut h = Histogram::<u64>::new_with_bounds(1, 100_000_000_000, 3).unwrap();
        let mut r = SplitMix64::new(9);
        // Latencies of 20 us to a few ms [ns], a long right tail.
        for _ in 0..50_000 {
            let ns = 20_000.0 + 150_000.0 * r.standard_exp() * (1.0 + 10.0 * r.uniform().powi(8));
            h.record(ns as u64).unwrap();
        }
        let text = percentile_distribution(&h, 1000.0);
        let parsed = Hgrm::parse(&text, "round_trip.hgrm").unwrap();
        assert_eq!(parsed.count(), h.len());
        let cdf = |v_ns: u64| -> u64 {
            parsed
                .counts()
                .filter(|(v, _)| *v <= v_ns)
                .map(|(_, n)| n)
                .sum()
        };
        let mut rows = 0;
        for line in text.lines() {
            let f: Vec<&str> = line.split_whitespace().collect();
            let (Some(v), Some(total)) = (
                f.first().and_then(|v| v.parse::<f64>().ok()),
                f.get(2).and_then(|c| c.parse::<u64>().ok()),
            ) else {
                continue;
            };
            assert_eq!(cdf((v * 1000.0).round() as u64), total, "row {line}");
            rows += 1;
        }
        assert!(rows > 50, "{rows} rows");
        assert_eq!(
            parsed.counts().map(|(v, _)| v).max(),
            Some(h.highest_equivalent(h.max())),
            "the maximum reads back"
        );
        // The file holds the distribution at HdrHistogram's percentile steps
        // only: the count of a step is drawn at the step's upper value, so the
        // mean read back is an upper bound of the histogram's, and the mean
        // with each step's count at the step's lower value a lower bound.
        let values: Vec<(u64, u64)> = parsed.counts().collect();
        let lower: f64 = values
            .iter()
            .enumerate()
            .map(|(i, &(v, n))| values[i.saturating_sub(1)].0.min(v) as f64 * n as f64)
            .sum::<f64>()
            / h.len() as f64;
        let (mean_ns, upper) = (h.mean(), parsed.mean() * 1e9);
        assert!(
            lower <= mean_ns && mean_ns <= upper,
            "{lower} <= {mean_ns} <= {upper}"
        );
        eprintln!(
            "hgrm mean read back {upper:.0} ns, histogram's {mean_ns:.0} ns, lower bound {lower:.0} ns"
        );
    }
}
