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
    /// The delays and losses a recorded run experienced, by tick (episode 1
    /// of the file; cycled when the episode is longer).
    Trace(Arc<Recorded>),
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
        }
    }
}

/// One episode's stream of fates.
#[derive(Debug, Clone)]
pub struct EpisodeSchedule<'s> {
    schedule: &'s Schedule,
    rng: SplitMix64,
}

impl EpisodeSchedule<'_> {
    /// The fate of command `k` (ask in tick order: the draws are sequential).
    pub fn fate(&mut self, k: u64) -> Fate {
        let s = self.schedule;
        if s.loss > 0.0 && self.rng.uniform() < s.loss {
            return Fate::Lost;
        }
        match &s.delay {
            DelaySource::Dist(d) if d.is_zero() => Fate::Delivered(0.0),
            DelaySource::Dist(d) => Fate::Delivered(d.sample(&mut self.rng)),
            DelaySource::Trace(r) => r.fate(k),
        }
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
        assert!(Schedule::default().is_zero());
        assert_eq!(Schedule::default().episode(1).fate(0), Fate::Delivered(0.0));
    }
}
