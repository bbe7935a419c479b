//! Designed gains as tables over time: `K(t)` and `P(t)` at knots of each
//! measurable segment, linearly interpolated (held at the ends, so the
//! extended segments use the gain at the nominal event), and their file
//! format (TOML, `docs/gains.md`), tied to a scenario by a design hash.

use super::Weights;
use crate::control::GainSchedule;
use crate::hybrid::Mode;
use crate::reference::SegmentKey;
use nalgebra::{SMatrix, SVector};
use serde::{Deserialize, Serialize};

/// The `format` of a gains file.
pub const FORMAT: &str = "refspread-gains/1";

/// `K(t)` and `P(t)` of one segment at ascending knots.
#[derive(Debug, Clone, PartialEq)]
pub struct GainSegment<const NX: usize, const NU: usize> {
    /// The segment.
    pub key: SegmentKey,
    /// Knot times, ascending.
    pub times: Vec<f64>,
    /// `K` at every knot.
    pub k: Vec<SMatrix<f64, NU, NX>>,
    /// `P` at every knot (on the full state; zero on constrained directions).
    pub p: Vec<SMatrix<f64, NX, NX>>,
}

impl<const NX: usize, const NU: usize> GainSegment<NX, NU> {
    /// A segment's tables (as many knots as times).
    pub fn new(
        key: SegmentKey,
        times: Vec<f64>,
        k: Vec<SMatrix<f64, NU, NX>>,
        p: Vec<SMatrix<f64, NX, NX>>,
    ) -> Self {
        assert!(times.len() >= 2 && times.len() == k.len() && times.len() == p.len());
        Self { key, times, k, p }
    }

    /// The covered interval.
    pub fn span(&self) -> (f64, f64) {
        (self.times[0], self.times[self.times.len() - 1])
    }

    /// The knot interval `j` holding `t` (clamped) and the weight of knot `j + 1`.
    fn locate(&self, t: f64) -> (usize, f64) {
        let n = self.times.len();
        let j = self.times.partition_point(|&x| x <= t).clamp(1, n - 1) - 1;
        let (a, b) = (self.times[j], self.times[j + 1]);
        (j, ((t - a) / (b - a)).clamp(0.0, 1.0))
    }

    /// `K(t)`, linear between knots, held outside the span.
    pub fn k_at(&self, t: f64) -> SMatrix<f64, NU, NX> {
        let (j, w) = self.locate(t);
        self.k[j] * (1.0 - w) + self.k[j + 1] * w
    }

    /// `P(t)`, linear between knots, held outside the span.
    pub fn p_at(&self, t: f64) -> SMatrix<f64, NX, NX> {
        let (j, w) = self.locate(t);
        self.p[j] * (1.0 - w) + self.p[j + 1] * w
    }

    /// `Pdot(t)`: the slope of the knot interval holding `t`.
    pub fn p_rate(&self, t: f64) -> SMatrix<f64, NX, NX> {
        let (j, _) = self.locate(t);
        (self.p[j + 1] - self.p[j]) / (self.times[j + 1] - self.times[j])
    }
}

/// A designed gain schedule: the segments' tables, the weights they were
/// designed with and the scenario they belong to.
#[derive(Debug, Clone, PartialEq)]
pub struct GainTable<const NX: usize, const NU: usize> {
    /// The scenario's name (for messages).
    pub scenario: String,
    /// Its system (`plank-block`, `tripod`).
    pub system: String,
    /// [`design_hash`] of the scenario.
    pub hash: u64,
    /// The LQR weights.
    pub weights: Weights<NX, NU>,
    /// The dominating choice at the jump ([`super::JUMP_BOUND`]).
    pub jump_bound: String,
    /// The control rate the gains were designed for [Hz] (the discrete
    /// Riccati recursion on the controller's ticks, [`super::sampled`]);
    /// `None`: continuous control (the Riccati differential equation).
    pub rate_hz: Option<f64>,
    /// One table per measurable segment with feedback.
    pub segments: Vec<GainSegment<NX, NU>>,
}

impl<const NX: usize, const NU: usize> GainSchedule<NX, NU> for GainTable<NX, NU> {
    fn gain(
        &self,
        key: SegmentKey,
        t: f64,
        _alpha: &SVector<f64, NX>,
    ) -> Option<SMatrix<f64, NU, NX>> {
        self.segment(key).map(|s| s.k_at(t))
    }
}

/// A gains file that cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TableError {
    /// Not a gains table of this format and size.
    #[error("not a gains table ({0})")]
    Format(String),
    /// Designed for another scenario.
    #[error(
        "designed for scenario `{file}` (system {system}, design hash {file_hash:016x}), not for `{this}` (design hash {this_hash:016x}): the model or reference differ; run design-gains for this scenario"
    )]
    Scenario {
        /// The file's scenario.
        file: String,
        /// The file's system.
        system: String,
        /// The file's hash.
        file_hash: u64,
        /// This scenario.
        this: String,
        /// Its hash.
        this_hash: u64,
    },
    /// Designed for another control rate than the one it is used at.
    #[error(
        "designed for {} control, used with {} control; gains are designed for the rate they run at: run design-gains {}",
        describe_rate(*.designed), describe_rate(*.used), design_flag(*.used)
    )]
    Rate {
        /// The file's `rate_hz`.
        designed: Option<f64>,
        /// The control's rate (`None`: continuous).
        used: Option<f64>,
    },
    /// A segment missing or not covering its part of `[t0, tf]`.
    #[error(
        "segment {segment} covers [{from}, {to}] s, but the horizon needs [{need_from}, {need_to}] s"
    )]
    Coverage {
        /// The segment's mode label.
        segment: String,
        /// Covered from (NaN if absent).
        from: f64,
        /// Covered to (NaN if absent).
        to: f64,
        /// Needed from.
        need_from: f64,
        /// Needed to.
        need_to: f64,
    },
}

/// The hash a gains file is tied to: FNV-1a of the scenario's canonical
/// JSON without `name`, `control` and `perturbation`, which the design does
/// not depend on (the same gains serve every case and eps, and a scenario
/// that names the file in `[control] gains`).
pub fn design_hash(canonical_json: &str) -> u64 {
    let mut v: serde_json::Value =
        serde_json::from_str(canonical_json).expect("a scenario's canonical JSON parses");
    if let Some(o) = v.as_object_mut() {
        for key in ["name", "control", "perturbation"] {
            o.remove(key);
        }
    }
    crate::scenario::fnv1a64(v.to_string().as_bytes())
}

/// `continuous` or `sampled at R Hz`.
fn describe_rate(rate: Option<f64>) -> String {
    rate.map_or("continuous".into(), |r| format!("sampled {r} Hz"))
}

/// The design-gains flag for a rate.
fn design_flag(rate: Option<f64>) -> String {
    rate.map_or("--continuous".into(), |r| format!("--rate {r}"))
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTable {
    format: String,
    scenario: String,
    system: String,
    design_hash: String,
    jump_bound: String,
    /// Absent: continuous control.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    rate_hz: Option<f64>,
    q: Vec<f64>,
    r: Vec<f64>,
    qf: Vec<f64>,
    segment: Vec<RawSegment>,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSegment {
    macro_index: u32,
    mode: String,
    t: Vec<f64>,
    /// `K` per knot, row-major `NU x NX`.
    k: Vec<Vec<f64>>,
    /// `P` per knot, row-major `NX x NX`.
    p: Vec<Vec<f64>>,
}

impl<const NX: usize, const NU: usize> GainTable<NX, NU> {
    /// The table of segment `key`.
    pub fn segment(&self, key: SegmentKey) -> Option<&GainSegment<NX, NU>> {
        self.segments.iter().find(|s| s.key == key)
    }

    /// The gains file (TOML; `guards` labels the modes).
    pub fn to_toml(&self, guards: usize) -> String {
        let row_major = |m: &[f64], rows: usize, cols: usize| -> Vec<f64> {
            (0..rows * cols)
                .map(|i| m[(i % cols) * rows + i / cols])
                .collect()
        };
        let raw = RawTable {
            format: FORMAT.into(),
            scenario: self.scenario.clone(),
            system: self.system.clone(),
            design_hash: format!("{:016x}", self.hash),
            jump_bound: self.jump_bound.clone(),
            rate_hz: self.rate_hz,
            q: self.weights.q.iter().copied().collect(),
            r: self.weights.r.iter().copied().collect(),
            qf: self.weights.qf.iter().copied().collect(),
            segment: self
                .segments
                .iter()
                .map(|s| RawSegment {
                    macro_index: s.key.macro_index,
                    mode: s.key.mode.label(guards),
                    t: s.times.clone(),
                    k: s.k
                        .iter()
                        .map(|k| row_major(k.as_slice(), NU, NX))
                        .collect(),
                    p: s.p
                        .iter()
                        .map(|p| row_major(p.as_slice(), NX, NX))
                        .collect(),
                })
                .collect(),
        };
        toml::to_string(&raw).expect("a gains table serializes")
    }

    /// Parse a gains file.
    pub fn from_toml(text: &str) -> Result<Self, TableError> {
        let raw: RawTable =
            toml::from_str(text).map_err(|e| TableError::Format(e.message().to_owned()))?;
        let bad = |m: String| TableError::Format(m);
        if raw.format != FORMAT {
            return Err(bad(format!("format `{}`, expected `{FORMAT}`", raw.format)));
        }
        let hash = u64::from_str_radix(&raw.design_hash, 16).map_err(|_| {
            bad(format!(
                "design_hash `{}` is not 16 hex digits",
                raw.design_hash
            ))
        })?;
        if let Some(r) = raw.rate_hz.filter(|r| !(r.is_finite() && *r > 0.0)) {
            return Err(bad(format!("rate_hz {r}: must be a positive rate")));
        }
        let weights = Weights::from_diagonals(&raw.q, &raw.r, &raw.qf)
            .map_err(|e| bad(format!("weights: {e}")))?;
        let mut segments = Vec::new();
        for s in &raw.segment {
            let mode = Mode::parse(&s.mode).ok_or_else(|| bad(format!("mode `{}`", s.mode)))?;
            let n = s.t.len();
            if n < 2 || s.k.len() != n || s.p.len() != n || !s.t.windows(2).all(|w| w[0] < w[1]) {
                return Err(bad(format!(
                    "segment {}: needs >= 2 ascending times and one k and p per time",
                    s.mode
                )));
            }
            let matrix = |v: &Vec<f64>, rows: usize, cols: usize| {
                (v.len() == rows * cols).then(|| nalgebra::DMatrix::from_row_slice(rows, cols, v))
            };
            let k =
                s.k.iter()
                    .map(|v| {
                        matrix(v, NU, NX)
                            .map(|m| SMatrix::<f64, NU, NX>::from_column_slice(m.as_slice()))
                    })
                    .collect::<Option<Vec<_>>>()
                    .ok_or_else(|| {
                        bad(format!(
                            "segment {}: k rows need {} entries",
                            s.mode,
                            NU * NX
                        ))
                    })?;
            let p =
                s.p.iter()
                    .map(|v| {
                        matrix(v, NX, NX)
                            .map(|m| SMatrix::<f64, NX, NX>::from_column_slice(m.as_slice()))
                    })
                    .collect::<Option<Vec<_>>>()
                    .ok_or_else(|| {
                        bad(format!(
                            "segment {}: p rows need {} entries",
                            s.mode,
                            NX * NX
                        ))
                    })?;
            segments.push(GainSegment::new(
                SegmentKey {
                    macro_index: s.macro_index,
                    mode,
                },
                s.t.clone(),
                k,
                p,
            ));
        }
        Ok(Self {
            scenario: raw.scenario,
            system: raw.system,
            hash,
            weights,
            jump_bound: raw.jump_bound,
            rate_hz: raw.rate_hz,
            segments,
        })
    }

    /// Refuse a table designed for another control rate than `used` (`None`:
    /// continuous control): gains designed for continuous control can be too
    /// stiff for a zero-order hold, and sampled ones are designed for their
    /// hold (docs/gains.md).
    pub fn check_rate(&self, used: Option<f64>) -> Result<(), TableError> {
        let same = match (self.rate_hz, used) {
            (None, None) => true,
            (Some(a), Some(b)) => (a - b).abs() <= 1e-9 * a.abs().max(b.abs()),
            _ => false,
        };
        if same {
            Ok(())
        } else {
            Err(TableError::Rate {
                designed: self.rate_hz,
                used,
            })
        }
    }

    /// Refuse a table of another scenario (`this_hash` = [`design_hash`])
    /// or one whose segments do not cover the horizon: `needed` lists each
    /// measurable segment with its part of `[t0, tf]`.
    pub fn check(
        &self,
        this: &str,
        this_hash: u64,
        needed: &[(SegmentKey, f64, f64)],
        guards: usize,
    ) -> Result<(), TableError> {
        if self.hash != this_hash {
            return Err(TableError::Scenario {
                file: self.scenario.clone(),
                system: self.system.clone(),
                file_hash: self.hash,
                this: this.to_owned(),
                this_hash,
            });
        }
        for &(key, need_from, need_to) in needed {
            let (from, to) = self.segment(key).map_or((f64::NAN, f64::NAN), |s| s.span());
            if !(from <= need_from + 1e-12 && to >= need_to - 1e-12) {
                return Err(TableError::Coverage {
                    segment: key.mode.label(guards),
                    from,
                    to,
                    need_from,
                    need_to,
                });
            }
        }
        Ok(())
    }
}
