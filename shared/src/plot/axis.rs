//! Axis ranges, tick positions and tick labels.
//!
//! Everything here works in *axis space*: the data value itself on a linear
//! axis, `log10` of it on a log axis. The plotters coordinate we build
//! ([`Axis`]) is linear in axis space, so log axes need no special support
//! from plotters. (plotters' own `.log_scale()` yields no tick at all when the
//! range lies within one decade and formats labels with `Debug`, hence the
//! custom [`Ranged`] implementation.)

use std::ops::Range;

use plotters::coord::ranged1d::{KeyPointHint, NoDefaultFormatting, Ranged, ValueFormatter};

use super::figure::Scale;

/// Linear axis bounds are clamped to +-this, so that spans stay finite.
const LINEAR_LIMIT: f64 = 1e300;
/// Log axis bounds, in decades: about the range of positive `f64`.
const LOG_MIN: f64 = -324.0;
const LOG_MAX: f64 = 309.0;
/// Relative margin added on both sides of an automatic range.
const MARGIN: f64 = 0.05;

/// Map a data value into axis space; `None` if it cannot be shown on this
/// scale (NaN, infinite, or non-positive on a log axis).
pub(crate) fn to_axis(scale: Scale, v: f64) -> Option<f64> {
    match scale {
        Scale::Linear => v.is_finite().then_some(v),
        Scale::Log10 => (v.is_finite() && v > 0.0).then(|| v.log10()),
    }
}

/// Running bounding box of finite axis-space values.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Bounds(Option<(f64, f64)>);

impl Bounds {
    pub(crate) fn add(&mut self, v: f64) {
        if !v.is_finite() {
            return;
        }
        self.0 = Some(match self.0 {
            None => (v, v),
            Some((lo, hi)) => (lo.min(v), hi.max(v)),
        });
    }

    pub(crate) fn get(self) -> Option<(f64, f64)> {
        self.0
    }
}

/// Decide the visible axis-space range `lo < hi` (both finite).
///
/// A user range (in data units) wins; an end that cannot be shown on this
/// scale (e.g. `0` on a log axis) falls back to the automatic bound. The
/// automatic range is the data's bounding box plus 5 % on each side; without
/// data it is `0..1` (linear) or `1..10` (log).
pub(crate) fn resolve(
    scale: Scale,
    user: Option<(f64, f64)>,
    data: Option<(f64, f64)>,
) -> (f64, f64) {
    let auto = match data {
        Some((lo, hi)) => finalize(scale, lo, hi, true),
        None => (0.0, 1.0),
    };
    let Some((a, b)) = user else {
        return auto;
    };
    let (a, b) = if a <= b || a.is_nan() || b.is_nan() {
        (a, b)
    } else {
        (b, a)
    };
    match (to_axis(scale, a), to_axis(scale, b)) {
        (Some(lo), Some(hi)) => finalize(scale, lo, hi, false),
        (Some(lo), None) => finalize(scale, lo, auto.1.max(lo), false),
        (None, Some(hi)) => finalize(scale, auto.0.min(hi), hi, false),
        (None, None) => auto,
    }
}

/// Order, clamp, widen degenerate ranges and optionally add the margin.
fn finalize(scale: Scale, a: f64, b: f64, margin: bool) -> (f64, f64) {
    let (min, max) = match scale {
        Scale::Linear => (-LINEAR_LIMIT, LINEAR_LIMIT),
        Scale::Log10 => (LOG_MIN, LOG_MAX),
    };
    let clamp = |v: f64| if v.is_nan() { 0.0 } else { v.clamp(min, max) };
    let (mut lo, mut hi) = (clamp(a.min(b)), clamp(a.max(b)));
    let mag = lo.abs().max(hi.abs());
    let span = hi - lo;
    let min_span = match scale {
        Scale::Linear => mag * 1e-9,
        Scale::Log10 => 1e-9,
    };
    if span <= min_span {
        // All values (nearly) equal: centre them in a sensible window.
        let c = 0.5 * lo + 0.5 * hi;
        let half = match scale {
            Scale::Linear if mag > 1e-290 => mag * MARGIN,
            Scale::Linear => 1.0,
            Scale::Log10 => 0.5,
        };
        return (clamp(c - half), clamp(c + half));
    }
    if margin {
        let m = span * MARGIN;
        lo = clamp(lo - m);
        hi = clamp(hi + m);
    }
    (lo, hi)
}

/// Tick marks of one axis, in axis space.
#[derive(Debug, Clone, Default, PartialEq)]
pub(crate) struct Ticks {
    /// Labelled ticks (bold grid lines).
    pub major: Vec<(f64, String)>,
    /// Unlabelled ticks (light grid lines).
    pub minor: Vec<f64>,
}

/// Ticks for the axis-space range `lo < hi`, aiming at about `target` labels.
pub(crate) fn ticks(scale: Scale, lo: f64, hi: f64, target: usize) -> Ticks {
    let target = target.clamp(2, 40);
    let t = match scale {
        Scale::Linear => linear_ticks(lo, hi, target),
        Scale::Log10 => log_ticks(lo, hi, target),
    };
    t.unwrap_or_else(|| Ticks {
        major: vec![(lo, plain(scale, lo)), (hi, plain(scale, hi))],
        minor: Vec::new(),
    })
}

/// Shortest `Display` of the data value; used for fallback ticks.
fn plain(scale: Scale, u: f64) -> String {
    let v = match scale {
        Scale::Linear => u,
        Scale::Log10 => 10f64.powf(u),
    };
    format!("{v:.3e}")
}

/// "Nice" ticks at multiples of 1, 2 or 5 times a power of ten.
fn linear_ticks(lo: f64, hi: f64, target: usize) -> Option<Ticks> {
    let span = hi - lo;
    let raw = span / target as f64;
    if !(raw.is_finite() && raw > 0.0) {
        return None;
    }
    let base = 10f64.powf(raw.log10().floor());
    let m = raw / base;
    let (nice, sub) = if m <= 1.0 + 1e-9 {
        (1.0, 5)
    } else if m <= 2.0 + 1e-9 {
        (2.0, 4)
    } else if m <= 5.0 + 1e-9 {
        (5.0, 5)
    } else {
        (10.0, 5)
    };
    let step = nice * base;
    if !(step.is_finite() && step > 0.0) {
        return None;
    }
    let i0 = (lo / step - 1e-9).ceil();
    let i1 = (hi / step + 1e-9).floor();
    if !(i0.is_finite() && i1.is_finite()) || i1 < i0 || i1 - i0 > 1000.0 {
        return None;
    }
    let mag = lo.abs().max(hi.abs());
    let major = (i0 as i64..=i1 as i64)
        .map(|i| {
            let v = snap(i as f64 * step, step);
            (v, fmt_linear(v, step, mag))
        })
        .collect();
    let ms = step / f64::from(sub);
    let j0 = (lo / ms - 1e-9).ceil();
    let j1 = (hi / ms + 1e-9).floor();
    let minor = if j0.is_finite() && j1.is_finite() && j1 >= j0 && j1 - j0 <= 5000.0 {
        (j0 as i64..=j1 as i64)
            .filter(|j| j.rem_euclid(i64::from(sub)) != 0)
            .map(|j| j as f64 * ms)
            .collect()
    } else {
        Vec::new()
    };
    Some(Ticks { major, minor })
}

/// Turn tiny rounding residues (e.g. `-1e-17` for a tick at zero) into 0.
fn snap(v: f64, step: f64) -> f64 {
    if v.abs() < step * 1e-9 { 0.0 } else { v }
}

/// Label for a linear tick at `v` with tick spacing `step`, on an axis whose
/// largest absolute value is `mag`.
fn fmt_linear(v: f64, step: f64, mag: f64) -> String {
    let step_exp = (step.log10() + 1e-9).floor();
    if (1e-4..1e6).contains(&mag) {
        let decimals = (-step_exp).clamp(0.0, 17.0) as usize;
        format!("{v:.decimals$}")
    } else if v == 0.0 {
        "0".to_owned()
    } else {
        let v_exp = (v.abs().log10() + 1e-9).floor();
        let digits = (v_exp - step_exp).clamp(0.0, 15.0) as usize;
        format!("{v:.digits$e}")
    }
}

/// Decade ticks ("10⁻³") with 2..9 as minor ticks when the range spans at
/// least two decades; otherwise 1-2-5 or 1..9 mantissas, or as a last resort
/// linear ticks in data space.
fn log_ticks(lo: f64, hi: f64, target: usize) -> Option<Ticks> {
    let k0 = (lo - 1e-9).ceil() as i64;
    let k1 = (hi + 1e-9).floor() as i64;
    let n_dec = k1 - k0 + 1;
    if n_dec >= 3 {
        return Some(decade_ticks(lo, hi, k0, k1, target));
    }
    const SETS: [&[u8]; 2] = [&[1, 2, 5], &[1, 2, 3, 4, 5, 6, 7, 8, 9]];
    for set in SETS {
        let picked = mantissa_ticks(lo, hi, set);
        if (3..=target + 2).contains(&picked.len()) {
            let major = picked
                .iter()
                .map(|&(m, k)| (mantissa_u(m, k), mantissa_label(m, k)))
                .collect();
            let minor = mantissa_ticks(lo, hi, SETS[1])
                .into_iter()
                .filter(|&(m, _)| !set.contains(&m))
                .map(|(m, k)| mantissa_u(m, k))
                .collect();
            return Some(Ticks { major, minor });
        }
    }
    if n_dec == 2 {
        return Some(decade_ticks(lo, hi, k0, k1, target));
    }
    // Less than a factor of ~1.5: linear ticks in data space.
    let (a, b) = (10f64.powf(lo), 10f64.powf(hi));
    let lin = linear_ticks(a, b, target)?;
    let major: Vec<(f64, String)> = lin
        .major
        .into_iter()
        .filter(|(v, _)| *v > 0.0)
        .map(|(v, s)| (v.log10(), s))
        .collect();
    if major.is_empty() {
        return None;
    }
    let minor = lin
        .minor
        .into_iter()
        .filter(|v| *v > 0.0)
        .map(f64::log10)
        .collect();
    Some(Ticks { major, minor })
}

/// Labels at every `stride`-th decade in `k0..=k1`; light lines at 2..9 when
/// every decade is labelled, else at (a thinned set of) the other decades.
fn decade_ticks(lo: f64, hi: f64, k0: i64, k1: i64, target: usize) -> Ticks {
    let n_dec = (k1 - k0 + 1).max(1) as u64;
    let stride = n_dec.div_ceil(target as u64).max(1) as i64;
    let mut majors: Vec<i64> = (k0..=k1).filter(|k| k.rem_euclid(stride) == 0).collect();
    if majors.len() < 2 {
        majors = (k0..=k1).step_by(stride as usize).collect();
    }
    let major = majors
        .iter()
        .map(|&k| (k as f64, decade_label(k)))
        .collect();
    let minor = if stride == 1 {
        (k0 - 1..=k1)
            .flat_map(|k| (2..=9).map(move |m| k as f64 + f64::from(m).log10()))
            .filter(|&u| lo <= u && u <= hi)
            .collect()
    } else {
        // At most ~5 light lines per label.
        let sub = [1, 2, 5, 10, 20, 50, 100]
            .into_iter()
            .find(|s| stride <= 5 * s)
            .unwrap_or(stride);
        (k0..=k1)
            .filter(|k| k.rem_euclid(sub) == 0 && !majors.contains(k))
            .map(|k| k as f64)
            .collect()
    };
    Ticks { major, minor }
}

/// All `m * 10^k` with `m` in `set` inside `[lo, hi]` (decades).
fn mantissa_ticks(lo: f64, hi: f64, set: &[u8]) -> Vec<(u8, i64)> {
    let k0 = lo.floor() as i64 - 1;
    let k1 = hi.ceil() as i64;
    (k0..=k1)
        .flat_map(|k| set.iter().map(move |&m| (m, k)))
        .filter(|&(m, k)| {
            let u = mantissa_u(m, k);
            lo - 1e-9 <= u && u <= hi + 1e-9
        })
        .collect()
}

fn mantissa_u(m: u8, k: i64) -> f64 {
    k as f64 + f64::from(m).log10()
}

/// "10³", "10⁻²".
fn decade_label(k: i64) -> String {
    format!("10{}", superscript(k))
}

/// `m * 10^k` as plain "0.002" / "20" / "1000" for moderate exponents, else
/// "2×10⁻⁵" (or "10⁻⁵" for `m == 1`).
fn mantissa_label(m: u8, k: i64) -> String {
    if (-4..=4).contains(&k) {
        let v = if k >= 0 {
            f64::from(m) * 10f64.powi(k as i32)
        } else {
            f64::from(m) / 10f64.powi(-k as i32)
        };
        return format!("{v}");
    }
    if m == 1 {
        decade_label(k)
    } else {
        format!("{m}×10{}", superscript(k))
    }
}

fn superscript(k: i64) -> String {
    const DIGITS: [char; 10] = ['⁰', '¹', '²', '³', '⁴', '⁵', '⁶', '⁷', '⁸', '⁹'];
    let mut s = String::new();
    if k < 0 {
        s.push('⁻');
    }
    for c in k.unsigned_abs().to_string().chars() {
        let d = c.to_digit(10).unwrap_or(0) as usize;
        s.push(DIGITS[d]);
    }
    s
}

/// One axis as a plotters coordinate: linear in axis space, with our ticks.
#[derive(Debug, Clone)]
pub(crate) struct Axis {
    pub lo: f64,
    pub hi: f64,
    pub ticks: Ticks,
}

impl Axis {
    pub(crate) fn new(scale: Scale, (lo, hi): (f64, f64), target: usize) -> Self {
        Axis {
            lo,
            hi,
            ticks: ticks(scale, lo, hi, target),
        }
    }

    /// Position of `u` as a fraction of the axis (0 at `lo`, 1 at `hi`),
    /// computed at half scale so that it cannot overflow.
    fn fraction(&self, u: f64) -> f64 {
        let t = (u * 0.5 - self.lo * 0.5) / (self.hi * 0.5 - self.lo * 0.5);
        if t.is_nan() { 0.0 } else { t.clamp(-8.0, 9.0) }
    }

    pub(crate) fn labels(&self) -> impl Iterator<Item = &str> {
        self.ticks.major.iter().map(|(_, s)| s.as_str())
    }
}

impl Ranged for Axis {
    type FormatOption = NoDefaultFormatting;
    type ValueType = f64;

    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        let len = f64::from(limit.1) - f64::from(limit.0);
        let px = f64::from(limit.0) + len * self.fraction(*value);
        px.round() as i32
    }

    fn key_points<H: KeyPointHint>(&self, hint: H) -> Vec<f64> {
        let max = hint.max_num_points();
        let mut pts: Vec<f64> = self.ticks.major.iter().map(|(u, _)| *u).collect();
        if hint.weight().allow_light_points() {
            pts.extend(self.ticks.minor.iter().copied());
        }
        if pts.len() > max {
            if max == 0 {
                return Vec::new();
            }
            let stride = pts.len().div_ceil(max);
            pts = pts.into_iter().step_by(stride).collect();
        }
        pts
    }

    fn range(&self) -> Range<f64> {
        self.lo..self.hi
    }
}

impl ValueFormatter<f64> for Axis {
    fn format(value: &f64) -> String {
        format!("{value}")
    }

    fn format_ext(&self, value: &f64) -> String {
        let tol = (self.hi * 0.5 - self.lo * 0.5) * 1e-9;
        self.ticks
            .major
            .iter()
            .find(|(u, _)| (u - value).abs() <= tol)
            .map_or_else(|| format!("{value}"), |(_, s)| s.clone())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn labels(t: &Ticks) -> Vec<&str> {
        t.major.iter().map(|(_, s)| s.as_str()).collect()
    }

    #[test]
    fn plot_auto_range_has_five_percent_margin() {
        let (lo, hi) = resolve(Scale::Linear, None, Some((0.0, 10.0)));
        assert!((lo + 0.5).abs() < 1e-12 && (hi - 10.5).abs() < 1e-12);
        // Log axis: margin in decades.
        let (lo, hi) = resolve(Scale::Log10, None, Some((0.0, 2.0)));
        assert!((lo + 0.1).abs() < 1e-12 && (hi - 2.1).abs() < 1e-12);
        // User range: no margin, order fixed, invalid log end replaced.
        assert_eq!(resolve(Scale::Linear, Some((3.0, 1.0)), None), (1.0, 3.0));
        let (lo, hi) = resolve(Scale::Log10, Some((0.0, 100.0)), Some((-1.0, 1.0)));
        assert!((lo + 1.1).abs() < 1e-12 && (hi - 2.0).abs() < 1e-12);
        assert_eq!(
            resolve(Scale::Log10, Some((f64::NAN, -1.0)), None),
            (0.0, 1.0)
        );
    }

    #[test]
    fn plot_degenerate_and_extreme_ranges_are_usable() {
        for (scale, data) in [
            (Scale::Linear, (0.0, 0.0)),
            (Scale::Linear, (5.0, 5.0)),
            (Scale::Linear, (1e-300, 1e-300)),
            (Scale::Linear, (-f64::MAX, f64::MAX)),
            (Scale::Linear, (1e308, 1e308)),
            (Scale::Linear, (1.0, 1.0 + 1e-12)),
            (Scale::Log10, (3.0, 3.0)),
            (Scale::Log10, (-323.0, 308.0)),
            (Scale::Log10, (-400.0, 400.0)),
        ] {
            let (lo, hi) = resolve(scale, None, Some(data));
            assert!(
                lo.is_finite() && hi.is_finite() && lo < hi,
                "{data:?} -> {lo}..{hi}"
            );
            let t = ticks(scale, lo, hi, 6);
            assert!(!t.major.is_empty(), "{data:?}");
            assert!(t.major.len() <= 1001);
            let mut seen = std::collections::HashSet::new();
            for (u, s) in &t.major {
                assert!(u.is_finite());
                assert!(!s.is_empty());
                seen.insert(s.clone());
            }
            assert_eq!(
                seen.len(),
                t.major.len(),
                "duplicate labels for {data:?}: {t:?}"
            );
        }
    }

    #[test]
    fn plot_linear_ticks_are_nice() {
        let t = ticks(Scale::Linear, -0.5, 10.5, 6);
        assert_eq!(labels(&t), ["0", "2", "4", "6", "8", "10"]);
        assert_eq!(t.minor.len(), 3 * 5 + 2);
        let t = ticks(Scale::Linear, 0.0, 1.0, 5);
        assert_eq!(labels(&t), ["0.0", "0.2", "0.4", "0.6", "0.8", "1.0"]);
        let t = ticks(Scale::Linear, 0.0, 3e7, 4);
        assert_eq!(labels(&t), ["0", "1e7", "2e7", "3e7"]);
    }

    #[test]
    fn plot_log_ticks() {
        let t = ticks(Scale::Log10, -3.0, 2.0, 8);
        assert_eq!(labels(&t), ["10⁻³", "10⁻²", "10⁻¹", "10⁰", "10¹", "10²"]);
        assert_eq!(t.minor.len(), 5 * 8);
        // Many decades: strided labels.
        let t = ticks(Scale::Log10, -30.0, 30.0, 6);
        assert!(t.major.len() <= 7 && t.major.len() >= 2, "{t:?}");
        // Within one decade: 2..5 gets 1..9 mantissas.
        let t = ticks(Scale::Log10, 2f64.log10(), 5f64.log10(), 6);
        assert_eq!(labels(&t), ["2", "3", "4", "5"]);
        // Across one decade boundary.
        let t = ticks(Scale::Log10, 5f64.log10(), 30f64.log10(), 6);
        assert_eq!(labels(&t), ["5", "10", "20"]);
        // Exactly one decade: mantissas rather than just two labels.
        let t = ticks(Scale::Log10, 1.0, 2.0, 6);
        assert_eq!(labels(&t), ["10", "20", "50", "100"]);
        // Sparse light lines when labels are strided.
        let t = ticks(Scale::Log10, -300.0, 300.0, 6);
        assert!(
            t.minor.len() <= 6 * t.major.len() + 6,
            "{} minors",
            t.minor.len()
        );
        // Narrower than a mantissa step: linear ticks in data space.
        let t = ticks(Scale::Log10, 2f64.log10(), 2.5f64.log10(), 5);
        assert_eq!(labels(&t), ["2.0", "2.1", "2.2", "2.3", "2.4", "2.5"]);
        assert_eq!(mantissa_label(2, -5), "2×10⁻⁵");
        assert_eq!(mantissa_label(1, 7), "10⁷");
        assert_eq!(mantissa_label(2, -3), "0.002");
        assert_eq!(mantissa_label(5, 2), "500");
    }

    #[test]
    fn plot_axis_maps_and_filters_key_points() {
        let a = Axis::new(Scale::Linear, (0.0, 10.0), 5);
        assert_eq!(a.map(&0.0, (100, 200)), 100);
        assert_eq!(a.map(&10.0, (100, 200)), 200);
        assert_eq!(a.map(&5.0, (200, 100)), 150);
        assert_eq!(a.map(&f64::NAN, (0, 100)), 0);
        assert_eq!(a.map(&f64::INFINITY, (0, 100)), 900);
        let bold = a.key_points(plotters::coord::ranged1d::BoldPoints(100));
        assert_eq!(bold.len(), a.ticks.major.len());
        let all = a.key_points(1000usize);
        assert_eq!(all.len(), a.ticks.major.len() + a.ticks.minor.len());
        assert!(a.key_points(0usize).is_empty());
        assert!(a.key_points(3usize).len() <= 3);
        assert_eq!(a.format_ext(&bold[1]), a.ticks.major[1].1);
    }
}
