//! Reading a Bundle: memory-mapped (or owned) bytes, validated once with
//! rkyv's bytecheck plus semantic checks, then read zero-copy through typed
//! accessors.
//!
//! A mapped Bundle's pages are shared page cache, but each process's RSS
//! counts the ones it has touched, and the per-tick tables grow with rate
//! and horizon (49 MB at 10 kHz over 3 s). So nothing here keeps them
//! resident: the checksum is computed through `read(2)`, the finiteness
//! checks give their pages back as they go, and the processes call
//! [`LoadedBundle::release_pages`] every so many ticks, so each one holds
//! only the window of the tables it has read since.

use super::build::tick_count;
use super::{ArchivedBundle, BUNDLE_SCHEMA, Bundle, BundleError, LocalTable, SegmentRecord};
use crate::homogenization::{EventGains, IndividualGain, SequenceGain, TickTransition};
use crate::hybrid::{Mode, ModeSequence};
use crate::reference::{NominalEvent, SegmentKey};
use nalgebra::{SMatrix, SVector};
use rkyv::rend::f64_le;
use std::path::Path;

enum Backing {
    Map(memmap2::Mmap),
    Owned(rkyv::util::AlignedVec),
}

impl Backing {
    fn bytes(&self) -> &[u8] {
        match self {
            Backing::Map(m) => m,
            Backing::Owned(v) => v,
        }
    }

    /// Drop the whole pages inside `range` (bytes of this backing) from the
    /// process's page tables; owned bytes are kept.
    fn release(&self, range: &[u8]) {
        let Backing::Map(map) = self else { return };
        let page = page_size();
        let offset = range.as_ptr() as usize - map.as_ptr() as usize;
        let start = offset.next_multiple_of(page);
        let end = (offset + range.len()) / page * page;
        if end > start {
            // SAFETY: the mapping is read-only and shared, of a sealed
            // memfd (see `open`): a released page reads back the same
            // validated bytes at its next access, so no reference into the
            // map observes a change. Failure only leaves the pages resident.
            let _ = unsafe {
                map.unchecked_advise_range(memmap2::UncheckedAdvice::DontNeed, start, end - start)
            };
        }
    }

    /// `v` is finite wherever `checked(index)`; checked 1 MiB at a time,
    /// each part released once checked, so that validating never holds a
    /// whole table.
    fn all_finite(&self, v: &[f64_le], checked: impl Fn(usize) -> bool) -> bool {
        const PART: usize = 1 << 17;
        v.chunks(PART).enumerate().all(|(p, part)| {
            let ok = part
                .iter()
                .enumerate()
                .all(|(i, x)| x.to_native().is_finite() || !checked(p * PART + i));
            // SAFETY of the cast: f64_le is 8 plain bytes.
            self.release(unsafe {
                std::slice::from_raw_parts(part.as_ptr().cast::<u8>(), std::mem::size_of_val(part))
            });
            ok
        })
    }
}

fn page_size() -> usize {
    // SAFETY: sysconf has no preconditions.
    let p = unsafe { libc::sysconf(libc::_SC_PAGESIZE) };
    usize::try_from(p).unwrap_or(4096).max(1)
}

/// The local model's transitions over one tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalTick<const NX: usize, const NU: usize> {
    /// The 1-based nominal event inside the tick, if any.
    pub event: Option<usize>,
    /// Flow before the event (or over the whole tick).
    pub a: TickTransition<NX, NU>,
    /// Flow after the event (identity without one).
    pub b: TickTransition<NX, NU>,
}

/// A Bundle file whose checksum matched, not yet validated for a system:
/// its header ([`BundleFile::header`]) names the system and its sizes, so
/// that a process can choose the system before it reads the tables
/// ([`BundleFile::load`]).
pub struct BundleFile {
    backing: Backing,
    path: String,
    hash: u64,
}

/// What a Bundle's header says about the system it was built for.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BundleHeader {
    /// The registered system's name (`Bundle::model`).
    pub model: String,
    /// State dimension.
    pub nx: u32,
    /// Input dimension.
    pub nu: u32,
    /// Number of guards.
    pub nc: u32,
    /// Hash of the scenario it was built from.
    pub scenario_hash: u64,
}

impl BundleFile {
    /// Memory-map a Bundle file through a sealed copy, and check its checksum.
    ///
    /// A mapping of the file itself would see every later write to it, and
    /// a truncation would turn reads of the validated bytes into SIGBUS:
    /// undefined behaviour through a safe API whenever someone `cp`s over a
    /// Bundle in use. So the file is copied once into a memfd that is then
    /// sealed against writing, shrinking and growing (`F_SEAL_WRITE |
    /// F_SEAL_SHRINK | F_SEAL_GROW | F_SEAL_SEAL`), and that is mapped: what
    /// was validated can no longer change. A file that already carries those
    /// seals (a memfd handed over by a parent, e.g. `/proc/<pid>/fd/<n>`) is
    /// mapped as it is. Cost: one copy (read at memory speed, a few ms for a
    /// 1 kHz Bundle) and the Bundle's size in memory per process, instead of
    /// one page-cache copy shared by all (BENCHMARKS.md, "Bundle opening").
    pub fn open(path: &Path) -> Result<Self, BundleError> {
        let name = path.display().to_string();
        let io = |source| BundleError::Io {
            path: name.clone(),
            source,
        };
        let file = std::fs::File::open(path).map_err(io)?;
        if file.metadata().is_ok_and(|m| !m.is_file()) {
            return Err(BundleError::Corrupt {
                path: name,
                reason: "not a regular file; --bundle takes the file `refspread prepare` wrote"
                    .into(),
            });
        }
        let sealed = super::sealed::sealed(file, &name).map_err(io)?;
        let len = sealed.metadata().map_err(io)?.len() as usize;
        let hash = super::file::check_file_trailer(&sealed, len).map_err(|reason| {
            BundleError::Corrupt {
                path: name.clone(),
                reason,
            }
        })?;
        // SAFETY: the mapping is read-only and shared, of a file sealed
        // against writing, shrinking and growing: its bytes, validated
        // in `header` and `load`, cannot change while mapped.
        let map = unsafe { memmap2::Mmap::map(&sealed) }.map_err(io)?;
        Ok(Self {
            backing: Backing::Map(map),
            path: name,
            hash,
        })
    }

    /// The system it was built for (rkyv-validated; nothing else is read).
    pub fn header(&self) -> Result<BundleHeader, BundleError> {
        let b = access(&self.backing, &self.path)?;
        Ok(BundleHeader {
            model: b.model.as_str().to_owned(),
            nx: b.nx.to_native(),
            nu: b.nu.to_native(),
            nc: b.nc.to_native(),
            scenario_hash: b.scenario_hash.to_native(),
        })
    }

    /// Where it came from.
    pub fn path(&self) -> &str {
        &self.path
    }

    /// Validate it as the Bundle of a system with `NX` states and `NU` inputs.
    pub fn load<const NX: usize, const NU: usize>(
        self,
    ) -> Result<LoadedBundle<NX, NU>, BundleError> {
        LoadedBundle::validate(self.backing, self.path, self.hash)
    }
}

/// The archive of `backing` (without its checksum trailer), rkyv-validated.
fn access<'a>(backing: &'a Backing, path: &str) -> Result<&'a ArchivedBundle, BundleError> {
    let all = backing.bytes();
    let bytes = &all[..all.len() - super::file::TRAILER_LEN];
    rkyv::access::<ArchivedBundle, rkyv::rancor::Error>(bytes).map_err(|e| BundleError::Corrupt {
        path: path.to_owned(),
        reason: e.to_string(),
    })
}

/// A validated Bundle for a system with `NX` states and `NU` inputs.
pub struct LoadedBundle<const NX: usize, const NU: usize> {
    backing: Backing,
    path: String,
    hash: u64,
    keys: Vec<SegmentKey>,
    /// Row length of each segment's tick table.
    rows: Vec<usize>,
    events: Vec<NominalEvent>,
    jumps: Vec<EventGains<NX>>,
    ticks: u32,
    t0: f64,
    h: f64,
    ff_dt: f64,
    ff_knots: u32,
}

fn read<const N: usize>(v: &[f64_le], at: usize) -> SVector<f64, N> {
    SVector::from_fn(|i, _| v[at + i].to_native())
}

fn read_matrix<const R: usize, const C: usize>(v: &[f64_le], at: usize) -> SMatrix<f64, R, C> {
    SMatrix::from_fn(|r, c| v[at + r * C + c].to_native())
}

impl<const NX: usize, const NU: usize> LoadedBundle<NX, NU> {
    /// Memory-map and validate a Bundle file ([`BundleFile::open`], then
    /// [`BundleFile::load`]).
    pub fn open(path: &Path) -> Result<Self, BundleError> {
        BundleFile::open(path)?.load()
    }

    /// Validate an in-memory Bundle (the in-process runner's path).
    pub fn from_bundle(bundle: &Bundle) -> Result<Self, BundleError> {
        Self::from_owned(bundle.to_bytes(), "<memory>".into())
    }

    /// Validate raw bytes (copied into aligned memory).
    pub fn from_bytes(bytes: &[u8], origin: &str) -> Result<Self, BundleError> {
        let mut v = rkyv::util::AlignedVec::<16>::with_capacity(bytes.len());
        v.extend_from_slice(bytes);
        Self::from_owned(v, origin.into())
    }

    fn from_owned(bytes: rkyv::util::AlignedVec, path: String) -> Result<Self, BundleError> {
        let (_, hash) =
            super::file::check_trailer(&bytes).map_err(|reason| BundleError::Corrupt {
                path: path.clone(),
                reason,
            })?;
        Self::validate(Backing::Owned(bytes), path, hash)
    }

    /// Validate bytes whose checksum trailer matched `hash`.
    fn validate(backing: Backing, path: String, hash: u64) -> Result<Self, BundleError> {
        let b = access(&backing, &path)?;
        let bad = |what: String| BundleError::Inconsistent {
            path: path.clone(),
            what,
        };
        if b.schema.to_native() != BUNDLE_SCHEMA {
            return Err(BundleError::Schema {
                path,
                got: b.schema.to_native(),
                expected: BUNDLE_SCHEMA,
            });
        }
        let (nx, nu, nc) = (b.nx.to_native(), b.nu.to_native(), b.nc.to_native());
        if nx as usize != NX || nu as usize != NU || nc > 32 {
            return Err(BundleError::Dimensions { path, nx, nu, nc });
        }
        let (t0, tf, rate) = (b.t0.to_native(), b.tf.to_native(), b.rate_hz.to_native());
        if !(t0.is_finite() && tf.is_finite() && t0 < tf && rate.is_finite() && rate > 0.0) {
            return Err(bad(format!("horizon [{t0}, {tf}] at {rate} Hz")));
        }
        let ticks = b.ticks.to_native();
        if ticks != tick_count(t0, tf, rate) || ticks == 0 {
            return Err(bad(format!("{ticks} ticks for [{t0}, {tf}] at {rate} Hz")));
        }
        let ff_dt = b.ff_dt.to_native();
        let h = 1.0 / rate;
        if !(ff_dt > 0.0 && ff_dt <= h * (1.0 + 1e-12)) {
            return Err(bad(format!("feedforward spacing {ff_dt}")));
        }
        let ff_knots = (ticks as f64 * h / ff_dt).round() as u32;
        let n = ticks as usize + 1;
        let all_finite = |v: &[f64_le]| backing.all_finite(v, |_| true);
        let mut keys = Vec::new();
        let mut rows = Vec::new();
        for s in b.segments.iter() {
            let key = SegmentKey {
                macro_index: s.macro_index.to_native(),
                mode: Mode(s.mode.to_native()),
            };
            let row = SegmentRecord::tick_row(NX, NU, s.has_gain);
            let knots = ff_knots as usize + 1;
            if s.ticks.len() != n * row || s.ff.len() != knots * SegmentRecord::knot_row(NU) {
                return Err(bad(format!(
                    "table sizes of segment ({}, {:b})",
                    key.macro_index, key.mode.0
                )));
            }
            // Segments without feedback (the unspecified modes) are only
            // defined on a window around tau; their alpha is NaN elsewhere.
            let alpha_checked = s.has_gain;
            if !backing.all_finite(&s.ticks, |i| alpha_checked || i % row >= NX)
                || !all_finite(&s.ff)
            {
                return Err(bad(format!(
                    "non-finite table entries in segment ({}, {:b})",
                    key.macro_index, key.mode.0
                )));
            }
            keys.push(key);
            rows.push(row);
        }
        let events: Vec<NominalEvent> = b
            .events
            .iter()
            .map(|e| NominalEvent {
                tau: e.tau.to_native(),
                before: Mode(e.before.to_native()),
                after: Mode(e.after.to_native()),
            })
            .collect();
        if b.jumps.len() != events.len() {
            return Err(bad("jump table count".into()));
        }
        // Every segment the plant can be in must exist: the initial mode and,
        // for each nominal event, every mode of its lattice.
        let first = events.first().map_or(Mode::FREE, |e| e.before);
        let mut needed = vec![SegmentKey {
            macro_index: 0,
            mode: first,
        }];
        for (i, e) in events.iter().enumerate() {
            let sane = e.tau.is_finite()
                && e.tau > t0
                && e.tau <= tf
                && e.before.is_subset_of(e.after)
                && e.before != e.after
                && (nc == 32 || e.after.0 >> nc == 0);
            if !sane {
                return Err(bad(format!("nominal event {}", i + 1)));
            }
            for m in (0..(1u64 << nc))
                .map(|m| Mode(m as u32))
                .filter(|m| e.before.is_subset_of(*m) && m.is_subset_of(e.after) && *m != e.before)
            {
                needed.push(SegmentKey {
                    macro_index: (i + 1) as u32,
                    mode: m,
                });
            }
        }
        if let Some(k) = needed.iter().find(|k| !keys.contains(k)) {
            return Err(bad(format!(
                "missing reference segment ({}, {:b})",
                k.macro_index, k.mode.0
            )));
        }
        let local = &b.local;
        let mut previous = None;
        for split in local.splits.iter() {
            let (tick, event) = (split.tick.to_native(), split.event.to_native());
            let ok = tick < ticks
                && previous.is_none_or(|p| p < tick)
                && (1..=events.len()).contains(&(event as usize))
                && split.phi.len() == NX * NX
                && split.gamma.len() == NX * NU
                && all_finite(&split.phi)
                && all_finite(&split.gamma);
            if !ok {
                return Err(bad(format!("local-model split at tick {tick}")));
            }
            previous = Some(tick);
        }
        let ok = local.ticks.len() == ticks as usize * LocalTable::tick_row(NX, NU)
            && all_finite(&local.ticks);
        if !ok {
            return Err(bad("local-model transition table".into()));
        }
        let mut jumps = Vec::new();
        for (j, e) in b.jumps.iter().zip(&events) {
            let mut individual = Vec::new();
            for g in j.individual.iter() {
                if g.gain.len() != NX * NX
                    || g.a.len() != NX
                    || !all_finite(&g.gain)
                    || !all_finite(&g.a)
                {
                    return Err(bad("individual jump gain".into()));
                }
                individual.push(IndividualGain {
                    from: Mode(g.from.to_native()),
                    guard: g.guard.to_native() as usize,
                    to: Mode(g.to.to_native()),
                    gain: read_matrix(&g.gain, 0),
                    gamma_dot: g.gamma_dot.to_native(),
                    a: read(&g.a, 0),
                });
            }
            let mut sequences = Vec::new();
            for s in j.sequences.iter() {
                if s.gain.len() != NX * NX || !all_finite(&s.gain) {
                    return Err(bad("sequence jump gain".into()));
                }
                sequences.push(SequenceGain {
                    sequence: ModeSequence(s.modes.iter().map(|m| Mode(m.to_native())).collect()),
                    gain: read_matrix(&s.gain, 0),
                });
            }
            let gains = EventGains {
                tau: e.tau,
                before: e.before,
                after: e.after,
                guards: nc as usize,
                individual,
                sequences,
            };
            if !gains.is_complete() {
                return Err(bad("incomplete jump gains".into()));
            }
            jumps.push(gains);
        }
        // The page cache's large folios are mapped whole on a fault, so the
        // checks above leave some megabytes mapped: give them back too.
        backing.release(backing.bytes());
        Ok(Self {
            backing,
            path,
            hash,
            keys,
            rows,
            events,
            jumps,
            ticks,
            t0,
            h,
            ff_dt,
            ff_knots,
        })
    }

    fn archived(&self) -> &ArchivedBundle {
        let bytes = self.backing.bytes();
        // The archive without its checksum trailer (checked in `validate`).
        let archive = &bytes[..bytes.len() - super::file::TRAILER_LEN];
        // SAFETY: the same bytes passed rkyv's validation in `validate`, and
        // the backing is immutable for the lifetime of `self`.
        unsafe { rkyv::access_unchecked::<ArchivedBundle>(archive) }
    }

    /// Refuse a Bundle built for another scenario.
    pub fn check_scenario(&self, expected: u64) -> Result<(), BundleError> {
        let got = self.archived().scenario_hash.to_native();
        if got != expected {
            return Err(BundleError::Scenario {
                path: self.path.clone(),
                got,
                expected,
            });
        }
        Ok(())
    }

    /// Where it came from.
    pub fn path(&self) -> &str {
        &self.path
    }
    /// XXH3-64 of the archive (the file without its trailer).
    pub fn content_hash(&self) -> u64 {
        self.hash
    }
    /// The scenario's hash.
    pub fn scenario_hash(&self) -> u64 {
        self.archived().scenario_hash.to_native()
    }
    /// The resolved scenario as JSON.
    pub fn scenario_json(&self) -> &str {
        self.archived().scenario_json.as_str()
    }
    /// Number of ticks `N` (samples `0..=N`).
    pub fn ticks(&self) -> u32 {
        self.ticks
    }
    /// Control period [s].
    pub fn period(&self) -> f64 {
        self.h
    }
    /// Control rate [Hz].
    pub fn rate_hz(&self) -> f64 {
        1.0 / self.h
    }
    /// `t_k`.
    pub fn tick_time(&self, k: u64) -> f64 {
        self.t0 + k as f64 * self.h
    }
    /// The nominal events.
    pub fn events(&self) -> &[NominalEvent] {
        &self.events
    }
    /// Jump gains of nominal event `i` (1-based).
    pub fn jump_gains(&self, i: usize) -> &EventGains<NX> {
        &self.jumps[i - 1]
    }
    /// The index of segment `key`.
    pub fn segment(&self, key: SegmentKey) -> Option<usize> {
        self.keys.iter().position(|k| *k == key)
    }
    /// The key of segment `seg`.
    pub fn segment_key(&self, seg: usize) -> SegmentKey {
        self.keys[seg]
    }
    /// The segment of the non-extended reference at `t`: the reference's
    /// own mode sequence, switched at the nominal times `tau` (every event
    /// with `tau <= t` has happened).
    pub fn nominal_segment(&self, t: f64) -> usize {
        let done = self.events.iter().take_while(|e| t >= e.tau).count();
        let mode = match done {
            0 => self.events.first().map_or(Mode::FREE, |e| e.before),
            n => self.events[n - 1].after,
        };
        self.segment(SegmentKey {
            macro_index: done as u32,
            mode,
        })
        .expect("validated: every nominal segment exists")
    }
    /// `alpha(t0)`: the initial state of the first reference segment.
    pub fn initial_reference_state(&self) -> SVector<f64, NX> {
        let key = SegmentKey {
            macro_index: 0,
            mode: self.events.first().map_or(Mode::FREE, |e| e.before),
        };
        let seg = self
            .segment(key)
            .expect("validated: the first segment exists");
        self.alpha(seg, 0)
    }
    /// Where row `k` of segment `seg`'s tick table starts.
    fn row(&self, seg: usize, k: u64) -> (&[f64_le], usize) {
        (
            &self.archived().segments[seg].ticks,
            k as usize * self.rows[seg],
        )
    }
    /// `alphabar(t_k)` of segment `seg`.
    pub fn alpha(&self, seg: usize, k: u64) -> SVector<f64, NX> {
        let (t, at) = self.row(seg, k);
        read(t, at)
    }
    /// `mubar(t_k)` of segment `seg`.
    pub fn mu(&self, seg: usize, k: u64) -> SVector<f64, NU> {
        let (t, at) = self.row(seg, k);
        read(t, at + NX)
    }
    /// `K(t_k)` of segment `seg`, if it has feedback.
    pub fn gain(&self, seg: usize, k: u64) -> Option<SMatrix<f64, NU, NX>> {
        let (t, at) = self.row(seg, k);
        (self.rows[seg] == SegmentRecord::tick_row(NX, NU, true))
            .then(|| read_matrix(t, at + NX + NU))
    }
    /// `mubar(t)` of segment `seg` at any `t`, by cubic Hermite interpolation
    /// of the dense table (exact for the cubic free-motion feedforward).
    pub fn feedforward(&self, seg: usize, t: f64) -> SVector<f64, NU> {
        let s = &self.archived().segments[seg];
        let x = ((t - self.t0) / self.ff_dt).clamp(0.0, self.ff_knots as f64);
        let j = (x.floor() as u32).min(self.ff_knots - 1) as usize;
        let u = x - j as f64;
        let (u2, u3) = (u * u, u * u * u);
        let (h00, h10, h01, h11) = (
            2.0 * u3 - 3.0 * u2 + 1.0,
            u3 - 2.0 * u2 + u,
            -2.0 * u3 + 3.0 * u2,
            u3 - u2,
        );
        let knot = SegmentRecord::knot_row(NU);
        let at = |i: usize| read::<NU>(&s.ff, i * knot);
        let rate = |i: usize| read::<NU>(&s.ff, i * knot + NU);
        at(j) * h00
            + rate(j) * (h10 * self.ff_dt)
            + at(j + 1) * h01
            + rate(j + 1) * (h11 * self.ff_dt)
    }
    /// The local model's transitions over tick `k` (`[t_k, t_{k+1}]`).
    pub fn local_tick(&self, k: u64) -> LocalTick<NX, NU> {
        let local = &self.archived().local;
        let k = k as usize;
        let at = k * LocalTable::tick_row(NX, NU);
        let a = TickTransition {
            phi: read_matrix(&local.ticks, at),
            gamma: read_matrix(&local.ticks, at + NX * NX),
        };
        match local
            .splits
            .iter()
            .find(|s| s.tick.to_native() as usize == k)
        {
            Some(s) => LocalTick {
                event: Some(s.event.to_native() as usize),
                a,
                b: TickTransition {
                    phi: read_matrix(&s.phi, 0),
                    gamma: read_matrix(&s.gamma, 0),
                },
            },
            None => LocalTick {
                event: None,
                a,
                b: TickTransition::identity(),
            },
        }
    }

    /// Give back every page of a memory-mapped Bundle that this process has
    /// touched (they stay in the page cache; the next access maps them
    /// again, a minor fault). A no-op for a Bundle in memory.
    pub fn release_pages(&self) {
        self.backing.release(self.backing.bytes());
    }

    /// [`release_pages`](Self::release_pages) at every [`RELEASE_EVERY`]-th
    /// tick `k`: the process shells call it once per tick, so a process
    /// holds the window of the tables it read since, not the tables,
    /// whatever the rate and horizon.
    pub fn release_pages_at(&self, k: u64) {
        if k.is_multiple_of(RELEASE_EVERY) {
            self.release_pages();
        }
    }
}

/// Ticks between two releases in [`LoadedBundle::release_pages_at`]. The
/// rows read in 1024 ticks are small (0.7 MB of local-model table at any
/// rate), but a fault maps the page cache's whole folio (up to 2 MB on ext4
/// here), so a process holds about one or two folios per table it walks:
/// 4-6 MB measured in `/proc/<pid>/smaps` at 10 kHz, against 49 MB for the
/// whole file.
pub const RELEASE_EVERY: u64 = 1024;
