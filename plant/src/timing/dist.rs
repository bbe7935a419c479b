//! Command-latency distributions: a fixed delay, a seeded uniform, normal
//! (truncated at 0) or exponential draw, an `.hgrm` percentile file, or a
//! fixed base plus one of those (`2ms+exp:500us`).
//!
//! Text form (`--inject`, `--jitter`):
//! * `DURATION` — a fixed delay: a number with a unit `s`, `ms`, `us` or
//!   `ns` (`0` needs none), e.g. `1.5ms`;
//! * `uniform:LO..HI` — uniform on `[LO, HI]`;
//! * `normal:MEAN,SD` — normal, truncated at 0 (redrawn while negative);
//! * `exp:MEAN` — exponential with that mean;
//! * `hgrm:FILE` — the empirical distribution of an `.hgrm` file that
//!   `refspread run` or `soak` wrote (`latency/round_trip.hgrm`), see
//!   [`super::hgrm`];
//! * `BASE+DIST` — a fixed `BASE` plus a draw of `DIST`;
//! * `trace:RUN` and `BASE+trace:RUN` — not a distribution but the
//!   per-tick delays and losses a realtime run recorded (`RUN`: its
//!   `timing.csv` or its directory): command k gets tick k's, wrapping past
//!   the record's end ([`super::DelaySource::parse`]; every flag that takes
//!   a delay parses through it).

use super::hgrm::Hgrm;
use super::rng::SplitMix64;
use std::path::Path;
use std::sync::Arc;

/// A distribution of command latency, in seconds.
#[derive(Debug, Clone, PartialEq)]
pub enum Delay {
    /// Always this delay.
    Fixed(f64),
    /// Uniform on `[lo, hi]`.
    Uniform {
        /// Lower end.
        lo: f64,
        /// Upper end.
        hi: f64,
    },
    /// Normal, conditioned on being non-negative.
    Normal {
        /// Mean before truncation.
        mean: f64,
        /// Standard deviation before truncation.
        sd: f64,
    },
    /// Exponential.
    Exp {
        /// Mean.
        mean: f64,
    },
    /// The empirical distribution of an `.hgrm` file.
    Hgrm(Arc<Hgrm>),
    /// `base` plus a draw of the inner distribution.
    Offset(f64, Box<Delay>),
}

impl Default for Delay {
    /// No delay.
    fn default() -> Self {
        Delay::Fixed(0.0)
    }
}

/// Parse a duration: a number and a unit (`s`, `ms`, `us`, `ns`; `0` needs
/// none), never negative. `what` names the flag in errors.
pub fn parse_duration(text: &str, what: &str) -> Result<f64, String> {
    let t = text.trim();
    // Divisors, not factors: 1000 / 1e9 is 1e-6 exactly rounded, 1000 * 1e-9 is not.
    let (number, scale) = [("ms", 1e3), ("us", 1e6), ("ns", 1e9), ("s", 1.0)]
        .iter()
        .find_map(|(unit, scale)| t.strip_suffix(unit).map(|n| (n, *scale)))
        .unwrap_or((t, f64::NAN));
    let v: f64 = number.trim().parse().map_err(|_| {
        format!(
            "{what}: {text:?} is not a duration (a number with a unit s, ms, us or ns, e.g. 2ms)"
        )
    })?;
    let v = if scale.is_nan() {
        if v == 0.0 {
            0.0
        } else {
            return Err(format!(
                "{what}: {text:?} has no unit; write e.g. {text}ms or {text}us"
            ));
        }
    } else {
        v / scale
    };
    if !v.is_finite() {
        return Err(format!("{what}: {text:?} is not a finite duration"));
    }
    if v < 0.0 {
        return Err(format!("{what}: {text:?} is a negative delay"));
    }
    Ok(v)
}

impl Delay {
    /// Parse the text form (module docs); `what` names the flag in errors.
    pub fn parse(text: &str, what: &str) -> Result<Delay, String> {
        let t = text.trim();
        if let Some((base, rest)) = split_offset(t) {
            let base = parse_duration(base, what)?;
            let inner = Delay::parse(rest, what)?;
            if matches!(inner, Delay::Offset(..)) {
                return Err(format!("{what}: {text:?}: only one BASE+ is allowed"));
            }
            return Ok(match inner {
                Delay::Fixed(d) => Delay::Fixed(base + d),
                inner => Delay::Offset(base, Box::new(inner)),
            });
        }
        let Some((kind, args)) = t.split_once(':') else {
            return parse_duration(t, what).map(Delay::Fixed);
        };
        let bad = |why: &str| format!("{what}: {text:?}: {why}");
        match kind {
            "uniform" => {
                let (lo, hi) = args
                    .split_once("..")
                    .ok_or_else(|| bad("expected uniform:LO..HI, e.g. uniform:0..2ms"))?;
                let (lo, hi) = (parse_duration(lo, what)?, parse_duration(hi, what)?);
                if hi < lo {
                    return Err(bad("HI is below LO"));
                }
                Ok(Delay::Uniform { lo, hi })
            }
            "normal" => {
                let (mean, sd) = args
                    .split_once(',')
                    .ok_or_else(|| bad("expected normal:MEAN,SD, e.g. normal:1ms,200us"))?;
                Ok(Delay::Normal {
                    mean: parse_duration(mean, what)?,
                    sd: parse_duration(sd, what)?,
                })
            }
            "exp" => Ok(Delay::Exp {
                mean: parse_duration(args, what)?,
            }),
            "hgrm" => Hgrm::read(Path::new(args))
                .map(|h| Delay::Hgrm(Arc::new(h)))
                .map_err(|e| format!("{what}: {e}")),
            _ => Err(bad(
                "expected a duration, uniform:LO..HI, normal:MEAN,SD, exp:MEAN, hgrm:FILE, trace:RUN or BASE+DIST",
            )),
        }
    }

    /// True when every draw is zero (then nothing is drawn at all).
    pub fn is_zero(&self) -> bool {
        *self == Delay::Fixed(0.0)
    }

    /// One draw [s], from `rng`.
    pub fn sample(&self, rng: &mut SplitMix64) -> f64 {
        match self {
            Delay::Fixed(d) => *d,
            Delay::Uniform { lo, hi } => lo + (hi - lo) * rng.uniform(),
            Delay::Normal { mean, sd } => loop {
                // The mean is >= 0, so at least half the draws are kept.
                let d = mean + sd * rng.standard_normal();
                if d >= 0.0 {
                    break d;
                }
            },
            Delay::Exp { mean } => mean * rng.standard_exp(),
            Delay::Hgrm(h) => h.sample(rng),
            Delay::Offset(base, inner) => base + inner.sample(rng),
        }
    }

    /// The mean of the distribution [s] (for reports; the truncated
    /// normal's exact mean, `mean + sd phi(a) / (1 - Phi(a))` with
    /// `a = -mean / sd`).
    pub fn mean(&self) -> f64 {
        match self {
            Delay::Fixed(d) => *d,
            Delay::Uniform { lo, hi } => 0.5 * (lo + hi),
            Delay::Normal { mean, sd } if *sd == 0.0 => *mean,
            Delay::Normal { mean, sd } => {
                let a = -mean / sd;
                mean + sd * std_normal_pdf(a) / (1.0 - std_normal_cdf(a))
            }
            Delay::Exp { mean } => *mean,
            Delay::Hgrm(h) => h.mean(),
            Delay::Offset(base, inner) => base + inner.mean(),
        }
    }
}

/// `BASE+DIST`: split at the first `+` that is not part of a number's
/// exponent (`1e+3us`) and whose left side is a plain duration.
pub(super) fn split_offset(t: &str) -> Option<(&str, &str)> {
    t.char_indices()
        .filter(|&(i, c)| c == '+' && i > 0 && !matches!(t.as_bytes()[i - 1], b'e' | b'E'))
        .map(|(i, _)| (&t[..i], &t[i + 1..]))
        .find(|(base, _)| !base.contains(':'))
}

fn std_normal_pdf(x: f64) -> f64 {
    (-0.5 * x * x).exp() / (std::f64::consts::TAU).sqrt()
}

/// `Phi(x)` by the complementary error function (Numerical Recipes'
/// `erfcc`, relative error below 1.2e-7).
fn std_normal_cdf(x: f64) -> f64 {
    let z = x.abs() / std::f64::consts::SQRT_2;
    let t = 1.0 / (1.0 + 0.5 * z);
    let poly = -z * z - 1.265_512_23
        + t * (1.000_023_68
            + t * (0.374_091_96
                + t * (0.096_784_18
                    + t * (-0.186_288_06
                        + t * (0.278_868_07
                            + t * (-1.135_203_98
                                + t * (1.488_515_87 + t * (-0.822_152_23 + t * 0.170_872_77))))))));
    let erfc = t * poly.exp();
    if x >= 0.0 {
        1.0 - 0.5 * erfc
    } else {
        0.5 * erfc
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn moments(d: &Delay, n: usize, seed: u64) -> (f64, f64) {
        let mut r = SplitMix64::new(seed);
        let v: Vec<f64> = (0..n).map(|_| d.sample(&mut r)).collect();
        let mean = v.iter().sum::<f64>() / n as f64;
        let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
        (mean, var.sqrt())
    }

    /// Mean and standard deviation over 1e5 seeded draws against the
    /// distribution's own: within 4 standard errors of the mean
    /// (`sd / sqrt(n)`) and 2 % of the spread.
    fn assert_moments(text: &str, mean: f64, sd: f64) {
        let d = Delay::parse(text, "--inject").unwrap();
        let n = 100_000;
        let (m, s) = moments(&d, n, 42);
        let se = sd / (n as f64).sqrt();
        assert!(
            (m - mean).abs() <= 4.0 * se + 1e-9 * mean,
            "{text}: mean {m} vs {mean} (se {se})"
        );
        assert!(
            (s - sd).abs() <= 0.02 * sd + 1e-9 * mean,
            "{text}: sd {s} vs {sd}"
        );
        assert!(
            (d.mean() - mean).abs() <= 1e-6 * mean.max(1e-9),
            "{text}: mean() {}",
            d.mean()
        );
    }

    #[test]
    fn the_delay_distributions_have_their_mean_and_spread_over_1e5_draws() {
        assert_moments("1ms", 1e-3, 0.0);
        let w: f64 = 2e-3;
        assert_moments("uniform:1ms..3ms", 2e-3, w / 12f64.sqrt());
        assert_moments("exp:500us", 5e-4, 5e-4);
        assert_moments("2ms+exp:500us", 2.5e-3, 5e-4);
        assert_moments("normal:2ms,200us", 2e-3, 2e-4);
        // Truncated at 0 with the mean at 0: the half-normal,
        // mean sd sqrt(2/pi), spread sd sqrt(1 - 2/pi).
        let sd = 1e-3;
        let pi = std::f64::consts::PI;
        assert_moments(
            "normal:0ms,1ms",
            sd * (2.0 / pi).sqrt(),
            sd * (1.0 - 2.0 / pi).sqrt(),
        );
        // Mean one sd above 0: alpha = -1, lambda = phi(alpha) / (1 - Phi(alpha)),
        // variance sd^2 (1 + alpha lambda - lambda^2).
        let alpha = -1.0;
        let lambda = std_normal_pdf(alpha) / (1.0 - std_normal_cdf(alpha));
        let var = 1.0 + alpha * lambda - lambda * lambda;
        assert_moments("normal:1ms,1ms", 1e-3 + 1e-3 * lambda, 1e-3 * var.sqrt());
    }

    #[test]
    fn no_draw_is_negative() {
        let mut r = SplitMix64::new(3);
        for text in ["normal:0ms,1ms", "uniform:0..1us", "exp:1ns", "0"] {
            let d = Delay::parse(text, "--jitter").unwrap();
            assert!((0..10_000).all(|_| d.sample(&mut r) >= 0.0), "{text}");
        }
    }

    #[test]
    fn durations_and_distributions_parse() {
        assert_eq!(parse_duration("2ms", "x"), Ok(2e-3));
        assert_eq!(parse_duration("250us", "x"), Ok(2.5e-4));
        assert_eq!(parse_duration("0", "x"), Ok(0.0));
        assert_eq!(parse_duration("1e3ns", "x"), Ok(1e-6));
        assert_eq!(Delay::parse("1ms+2ms", "x"), Ok(Delay::Fixed(3e-3)));
        assert_eq!(
            Delay::parse("1e+3us+exp:1ms", "x"),
            Ok(Delay::Offset(1e-3, Box::new(Delay::Exp { mean: 1e-3 })))
        );
        assert!(Delay::parse("0", "x").unwrap().is_zero());
    }

    #[test]
    fn bad_distributions_are_refused_naming_the_flag() {
        for (text, says) in [
            ("-1ms", "negative delay"),
            ("2", "no unit"),
            ("fast", "not a duration"),
            ("uniform:2ms", "uniform:LO..HI"),
            ("uniform:3ms..1ms", "HI is below LO"),
            ("normal:1ms", "normal:MEAN,SD"),
            ("normal:-1ms,1ms", "negative delay"),
            ("gamma:1ms", "expected a duration"),
            ("1ms+2ms+exp:1ms", "only one BASE+"),
            ("hgrm:/nonexistent.hgrm", "/nonexistent.hgrm"),
        ] {
            let e = Delay::parse(text, "--inject").unwrap_err();
            assert!(e.starts_with("--inject: "), "{e}");
            assert!(e.contains(says), "{text}: {e}");
            assert!(!e.contains('\n'), "{e}");
        }
    }
}
