//! The fate of every command of an episode: delivered after a delay drawn
//! from a [`Delay`] distribution, lost with probability `loss`, or taken
//! tick by tick from a recorded run's `timing.csv` ([`Recorded`]). The same
//! seed gives the same schedule in the in-process runner and in the plant
//! process.

use super::dist::Delay;
use super::record::Recorded;
use super::rng::SplitMix64;
use std::sync::Arc;

/// Where delays come from.
#[derive(Debug, Clone, PartialEq)]
pub enum DelaySource {
    /// A distribution, drawn per command from the episode's seeded stream.
    Dist(Delay),
    /// The delays and losses a recorded run experienced, by tick: command
    /// k gets `base` plus the delay recorded for tick k of episode 1 of the
    /// file, or is lost where that tick's command was. Past the record's
    /// end the record wraps (tick k takes row `k mod n`), so that a trace
    /// recorded at one rate or horizon drives any other.
    Trace {
        /// The record.
        recorded: Arc<Recorded>,
        /// Added to every recorded delay [s].
        base: f64,
    },
}

impl DelaySource {
    /// Parse a delay's text form: `trace:RUN` (`RUN`: a `timing.csv` that
    /// a realtime `refspread run` wrote, or the run directory holding it),
    /// `BASE+trace:RUN`, or a distribution ([`Delay::parse`], the forms
    /// listed in [`super::dist`]). `what` names the flag in errors.
    pub fn parse(text: &str, what: &str) -> Result<DelaySource, String> {
        let t = text.trim();
        let (base, rest) = match super::dist::split_offset(t) {
            Some((b, r)) if r.trim_start().starts_with("trace:") => {
                (super::dist::parse_duration(b, what)?, r.trim_start())
            }
            _ => (0.0, t),
        };
        let Some(run) = rest.strip_prefix("trace:") else {
            return Delay::parse(t, what).map(DelaySource::Dist);
        };
        let path = std::path::Path::new(run.trim());
        let file = if path.is_dir() {
            path.join("timing.csv")
        } else {
            path.to_path_buf()
        };
        let recorded = Recorded::read(&file).map_err(|e| format!("{what}: {e}"))?;
        Ok(DelaySource::Trace {
            recorded: Arc::new(recorded),
            base,
        })
    }
}

impl Default for DelaySource {
    fn default() -> Self {
        DelaySource::Dist(Delay::default())
    }
}

/// What happens to command `k`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Fate {
    /// It reaches the actuator this long [s] after `t_k`.
    Delivered(f64),
    /// It never arrives; the command in force is held.
    Lost,
}

impl Fate {
    /// The delay [s] of a delivered command; `None` when it is lost.
    pub fn delay(self) -> Option<f64> {
        match self {
            Fate::Delivered(d) => Some(d),
            Fate::Lost => None,
        }
    }
}

/// Command latency and loss: a timing model's schedule part. The default
/// (no delay, no loss) is today's plant: command k acts from `t_k`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Schedule {
    /// The delay of each command.
    pub delay: DelaySource,
    /// Probability that a command is lost, in `[0, 1]`.
    pub loss: f64,
    /// Seed of the draws.
    pub seed: u64,
}

impl Schedule {
    /// True when every command arrives at once (the default).
    pub fn is_zero(&self) -> bool {
        self.loss == 0.0 && matches!(&self.delay, DelaySource::Dist(d) if d.is_zero())
    }

    /// The draws of `episode` (1-based), command by command.
    pub fn episode(&self, episode: u32) -> EpisodeSchedule<'_> {
        EpisodeSchedule {
            schedule: self,
            rng: SplitMix64::for_stream(self.seed, u64::from(episode)),
            peeked: None,
        }
    }
}

/// One episode's stream of fates.
#[derive(Debug, Clone)]
pub struct EpisodeSchedule<'s> {
    schedule: &'s Schedule,
    rng: SplitMix64,
    /// A fate drawn ahead ([`EpisodeSchedule::peek`]) and the command it was drawn for.
    peeked: Option<(u64, Fate)>,
}

impl EpisodeSchedule<'_> {
    /// The fate of command `k` (ask in tick order: the draws are sequential).
    pub fn fate(&mut self, k: u64) -> Fate {
        match self.peeked.take() {
            None => self.draw(k),
            Some((j, f)) if j == k => f,
            // Drawn for a command that never came: the draw is the next
            // command's, as without the peek; a trace's delay is by tick.
            Some((_, f)) => match (&self.schedule.delay, f) {
                (DelaySource::Trace { recorded, base }, Fate::Delivered(_)) => {
                    traced(recorded, *base, k)
                }
                _ => f,
            },
        }
    }

    /// The fate that [`EpisodeSchedule::fate`] will give command `k`, the
    /// next one asked for, drawn now (the same draws in the same order).
    pub fn peek(&mut self, k: u64) -> Fate {
        match self.peeked {
            Some((j, f)) if j == k => f,
            _ => {
                let f = self.fate(k);
                self.peeked = Some((k, f));
                f
            }
        }
    }

    fn draw(&mut self, k: u64) -> Fate {
        let s = self.schedule;
        if s.loss > 0.0 && self.rng.uniform() < s.loss {
            return Fate::Lost;
        }
        match &s.delay {
            DelaySource::Dist(d) if d.is_zero() => Fate::Delivered(0.0),
            DelaySource::Dist(d) => Fate::Delivered(d.sample(&mut self.rng)),
            DelaySource::Trace { recorded, base } => traced(recorded, *base, k),
        }
    }
}

/// Command `k`'s fate in `recorded`, delayed by `base` more.
fn traced(recorded: &Recorded, base: f64, k: u64) -> Fate {
    match recorded.fate(k) {
        Fate::Delivered(d) => Fate::Delivered(base + d),
        Fate::Lost => Fate::Lost,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_same_seed_gives_the_same_fates_and_another_seed_others() {
        let s = Schedule {
            delay: DelaySource::Dist(Delay::parse("exp:1ms", "x").unwrap()),
            loss: 0.1,
            seed: 9,
        };
        let draw = |s: &Schedule, ep| {
            let mut e = s.episode(ep);
            (0..1000).map(|k| e.fate(k)).collect::<Vec<_>>()
        };
        let a = draw(&s, 1);
        assert_eq!(a, draw(&s, 1));
        assert_ne!(a, draw(&s, 2));
        let lost = a.iter().filter(|f| **f == Fate::Lost).count();
        assert!((60..140).contains(&lost), "{lost} of 1000 lost at p = 0.1");
        // Peeking draws ahead without changing the draws: command k's fate
        // seen before k is asked for is the one it gets; a peek for a command
        // that never comes is the next one's draw, as without it.
        let mut e = s.episode(1);
        let mut came = Vec::new();
        for k in 0..1000 {
            let ahead = e.peek(k);
            assert_eq!(e.peek(k), ahead, "a second peek draws nothing");
            if k % 7 != 3 {
                let f = e.fate(k);
                assert_eq!(f, ahead, "command {k}");
                came.push(f);
            }
        }
        assert_eq!(came, a[..came.len()]);
        assert!(Schedule::default().is_zero());
        assert_eq!(Schedule::default().episode(1).fate(0), Fate::Delivered(0.0));
    }

    #[test]
    fn a_trace_gives_command_k_the_recorded_delay_of_tick_k_wrapping_past_its_end() {
        use super::super::{Status, TIMING_HEADER, TickTiming, timing_row};
        let dir = std::env::temp_dir().join(format!("refspread-trace-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let row = |delay: f64, status| TickTiming {
            delay,
            status,
            ..TickTiming::EMPTY
        };
        let rows = [
            row(2.5e-4, Status::Applied),
            row(f64::NAN, Status::Lost),
            row(1.25e-3, Status::Stale),
        ];
        let mut text = format!("{TIMING_HEADER}\n");
        for (k, r) in rows.iter().enumerate() {
            text += &timing_row(1, k as u64, r);
            text.push('\n');
        }
        std::fs::write(dir.join("timing.csv"), text).unwrap();
        let at = |s: &DelaySource| {
            let sched = Schedule {
                delay: s.clone(),
                ..Schedule::default()
            };
            let mut e = sched.episode(1);
            (0..5).map(|k| e.fate(k)).collect::<Vec<_>>()
        };
        // The run directory or its timing.csv.
        let by_dir = DelaySource::parse(&format!("trace:{}", dir.display()), "x").unwrap();
        let by_file =
            DelaySource::parse(&format!("trace:{}/timing.csv", dir.display()), "x").unwrap();
        let expected = [
            Fate::Delivered(2.5e-4),
            Fate::Lost,
            Fate::Delivered(1.25e-3),
            Fate::Delivered(2.5e-4),
            Fate::Lost,
        ];
        assert_eq!(at(&by_dir), expected);
        assert_eq!(at(&by_file), expected);
        let offset = DelaySource::parse(&format!("1ms+trace:{}", dir.display()), "x").unwrap();
        assert_eq!(
            at(&offset)[..3],
            [
                Fate::Delivered(1e-3 + 2.5e-4),
                Fate::Lost,
                Fate::Delivered(1e-3 + 1.25e-3)
            ]
        );
        let e = DelaySource::parse("trace:/nonexistent-run", "--inject").unwrap_err();
        assert!(
            e.starts_with("--inject: cannot read /nonexistent-run"),
            "{e}"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
