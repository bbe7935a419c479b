//! The timing a plant experienced, tick by tick: what its timing log holds
//! ([`TickTiming`]), the `timing.csv` a realtime run writes, and reading it
//! back for `refspread replay` and for a study's `trace:FILE` delays
//! ([`Recorded`]).
//!
//! `timing.csv` has one row per tick `k` of every episode:
//! `episode,tick,delay_ns,status,due_tick,due_t,late,missed,fallback,saturated`:
//! the arrival delay of command `k` after `t_k` (measured in realtime, plus
//! what `--inject` added; empty when it never came), what became of it
//! (`applied`, `stale`: a newer command was in force first, `lost`, or
//! `pending`: due after the episode ended), where it came into force
//! (`due_tick`, `due_t` [s], printed so that they read back bit for bit),
//! and the tick's flags (`late`, `missed`: what the plant's pacing saw;
//! `fallback`: tick k ran on the feedforward alone; `saturated`: the
//! actuator limits clipped the input during tick k).

use super::bus::Due;
use super::schedule::Fate;
use std::path::Path;

/// What became of a command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Status {
    /// It never reached the actuator (lost, or not sent).
    #[default]
    Lost,
    /// On its way; due after the episode's end.
    Pending,
    /// It came into force.
    Applied,
    /// It came due after a newer command was in force, and was dropped.
    Stale,
}

impl Status {
    /// The `timing.csv` word.
    pub fn as_str(self) -> &'static str {
        match self {
            Status::Lost => "lost",
            Status::Pending => "pending",
            Status::Applied => "applied",
            Status::Stale => "stale",
        }
    }

    fn parse(s: &str) -> Option<Status> {
        [
            Status::Lost,
            Status::Pending,
            Status::Applied,
            Status::Stale,
        ]
        .into_iter()
        .find(|v| v.as_str() == s)
    }
}

/// The timing of tick `k` and of command `k`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TickTiming {
    /// Command k's arrival delay after `t_k` [s] (NaN: it never came).
    pub delay: f64,
    /// Where command k came due.
    pub due: Option<Due>,
    /// What became of command k.
    pub status: Status,
    /// The pacing flags of tick k (`LATE`, `MISSED`).
    pub late: bool,
    /// See `late`.
    pub missed: bool,
    /// Tick k ran on the feedforward alone.
    pub fallback: bool,
    /// The limits clipped the input during tick k.
    pub saturated: bool,
}

impl TickTiming {
    /// Nothing known yet.
    pub const EMPTY: TickTiming = TickTiming {
        delay: f64::NAN,
        due: None,
        status: Status::Lost,
        late: false,
        missed: false,
        fallback: false,
        saturated: false,
    };
}

/// The header of `timing.csv`.
pub const TIMING_HEADER: &str =
    "episode,tick,delay_ns,status,due_tick,due_t,late,missed,fallback,saturated";

/// One `timing.csv` row.
pub fn timing_row(episode: u32, tick: u64, r: &TickTiming) -> String {
    let delay = if r.delay.is_finite() {
        format!("{}", (r.delay * 1e9).round() as i64)
    } else {
        String::new()
    };
    let (due_tick, due_t) = r.due.map_or((String::new(), String::new()), |d| {
        (d.tick.to_string(), format!("{:e}", d.t))
    });
    let b = |v: bool| if v { "1" } else { "0" };
    format!(
        "{episode},{tick},{delay},{},{due_tick},{due_t},{},{},{},{}",
        r.status.as_str(),
        b(r.late),
        b(r.missed),
        b(r.fallback),
        b(r.saturated)
    )
}

/// A `timing.csv` read back: every episode's ticks.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Recorded {
    /// Episodes in file order (index 0 = episode 1), ticks in order.
    pub episodes: Vec<Vec<TickTiming>>,
    /// Where it came from.
    pub path: String,
}

impl Recorded {
    /// Read a `timing.csv`.
    pub fn read(path: &Path) -> Result<Recorded, String> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
        Recorded::parse(&text, &path.display().to_string())
    }

    /// Parse the text of a `timing.csv` (`origin` names it in errors).
    pub fn parse(text: &str, origin: &str) -> Result<Recorded, String> {
        let mut lines = text.lines().enumerate();
        match lines.next() {
            Some((_, h)) if h.trim() == TIMING_HEADER => {}
            _ => {
                return Err(format!(
                    "{origin}: line 1: expected the header {TIMING_HEADER} (a timing.csv that a realtime `refspread run` wrote)"
                ));
            }
        }
        let mut r = Recorded {
            episodes: vec![],
            path: origin.to_owned(),
        };
        for (i, line) in lines {
            let bad = |why: &str| format!("{origin}: line {}: {why}", i + 1);
            if line.trim().is_empty() {
                continue;
            }
            let f: Vec<&str> = line.split(',').collect();
            if f.len() != 10 {
                return Err(bad("expected 10 fields"));
            }
            let episode: usize = f[0].parse().map_err(|_| bad("episode is not a number"))?;
            let tick: usize = f[1].parse().map_err(|_| bad("tick is not a number"))?;
            if episode == 0 {
                return Err(bad("episodes count from 1"));
            }
            let delay = match f[2] {
                "" => f64::NAN,
                d => {
                    let ns: i64 = d
                        .parse()
                        .map_err(|_| bad("delay_ns is not a whole number"))?;
                    if ns < 0 {
                        return Err(bad("delay_ns is negative"));
                    }
                    ns as f64 * 1e-9
                }
            };
            let status = Status::parse(f[3])
                .ok_or_else(|| bad("status is applied, stale, lost or pending"))?;
            let due = match (f[4], f[5]) {
                ("", "") => None,
                (k, t) => Some(Due {
                    tick: k.parse().map_err(|_| bad("due_tick is not a tick"))?,
                    t: t.parse().map_err(|_| bad("due_t is not a time"))?,
                }),
            };
            let flag = |j: usize| match f[j] {
                "0" => Ok(false),
                "1" => Ok(true),
                _ => Err(bad("late, missed, fallback and saturated are 0 or 1")),
            };
            while r.episodes.len() < episode {
                r.episodes.push(vec![]);
            }
            let ep = &mut r.episodes[episode - 1];
            if tick != ep.len() {
                return Err(bad(&format!(
                    "tick {tick} out of order (expected {})",
                    ep.len()
                )));
            }
            ep.push(TickTiming {
                delay,
                due,
                status,
                late: flag(6)?,
                missed: flag(7)?,
                fallback: flag(8)?,
                saturated: flag(9)?,
            });
        }
        if r.episodes.first().is_none_or(|e| e.is_empty()) {
            return Err(format!("{origin}: no ticks recorded"));
        }
        Ok(r)
    }

    /// Command `k`'s fate as recorded in episode 1 (cycled when `k` is
    /// past its end): delivered after the recorded delay, or lost.
    pub fn fate(&self, k: u64) -> Fate {
        let ep = &self.episodes[0];
        let r = &ep[(k % ep.len() as u64) as usize];
        if r.delay.is_finite() && r.status != Status::Lost {
            Fate::Delivered(r.delay)
        } else {
            Fate::Lost
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_read_back_bit_for_bit() {
        let rows = [
            TickTiming {
                delay: 2.5e-5,
                due: Some(Due {
                    tick: 3,
                    t: 0.1 + 0.2,
                }),
                status: Status::Applied,
                late: true,
                ..TickTiming::EMPTY
            },
            TickTiming {
                saturated: true,
                fallback: true,
                missed: true,
                ..TickTiming::EMPTY
            },
        ];
        let mut text = format!("{TIMING_HEADER}\n");
        for (k, r) in rows.iter().enumerate() {
            text.push_str(&timing_row(1, k as u64, r));
            text.push('\n');
        }
        let back = Recorded::parse(&text, "t.csv").unwrap();
        assert_eq!(back.episodes.len(), 1);
        let b = &back.episodes[0];
        assert_eq!(b[0].due.unwrap().t.to_bits(), (0.1f64 + 0.2).to_bits());
        assert_eq!(b[0].delay, 25e-6);
        assert_eq!(b[0].status, Status::Applied);
        assert!(b[0].late && !b[0].missed);
        assert!(b[1].delay.is_nan() && b[1].due.is_none());
        assert!(b[1].saturated && b[1].fallback && b[1].missed);
        assert_eq!(back.fate(0), Fate::Delivered(25e-6));
        assert_eq!(back.fate(1), Fate::Lost);
        assert_eq!(back.fate(2), Fate::Delivered(25e-6), "cycled");
    }

    #[test]
    fn malformed_timing_files_are_refused_naming_the_line() {
        let h = TIMING_HEADER;
        for (text, says) in [
            ("tick,delay\n".to_owned(), "line 1: expected the header"),
            (
                format!("{h}\n1,0,5,applied,0,0e0,0,0,0\n"),
                "line 2: expected 10 fields",
            ),
            (
                format!("{h}\n1,1,5,applied,0,0e0,0,0,0,0\n"),
                "tick 1 out of order",
            ),
            (format!("{h}\n1,0,-5,applied,0,0e0,0,0,0,0\n"), "negative"),
            (format!("{h}\n1,0,5,gone,0,0e0,0,0,0,0\n"), "status"),
            (format!("{h}\n"), "no ticks"),
        ] {
            let e = Recorded::parse(&text, "t.csv").unwrap_err();
            assert!(e.starts_with("t.csv: "), "{e}");
            assert!(e.contains(says), "{text:?}: {e}");
        }
    }
}
