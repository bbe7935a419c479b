//! Latency histograms of every hop of the loop, from the `CLOCK_MONOTONIC`
//! stamps carried by the messages (hdrhistogram, nanoseconds).

use hdrhistogram::Histogram;
use refspread::wire::{Command, StateSample};

/// The measured hops.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Hop {
    /// Sample published by the plant -> received by the controller.
    PlantToController,
    /// Controller: sample received -> command published.
    ControllerCompute,
    /// Command published -> received by the plant.
    ControllerToPlant,
    /// Sample published -> its command received by the plant.
    RoundTrip,
    /// Sample published -> received by the analyzer.
    AnalyzerLag,
}

impl Hop {
    /// All hops, in report order.
    pub const ALL: [Hop; 5] = [
        Hop::PlantToController,
        Hop::ControllerCompute,
        Hop::ControllerToPlant,
        Hop::RoundTrip,
        Hop::AnalyzerLag,
    ];

    /// The key used in reports and file names.
    pub fn key(self) -> &'static str {
        match self {
            Hop::PlantToController => "plant_to_controller",
            Hop::ControllerCompute => "controller_compute",
            Hop::ControllerToPlant => "controller_to_plant",
            Hop::RoundTrip => "round_trip",
            Hop::AnalyzerLag => "analyzer_lag",
        }
    }
}

/// Percentiles in microseconds.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct Percentiles {
    /// Samples recorded.
    pub count: u64,
    /// Median.
    pub p50: f64,
    /// 90th percentile.
    pub p90: f64,
    /// 99th percentile.
    pub p99: f64,
    /// 99.9th percentile.
    pub p999: f64,
    /// Maximum.
    pub max: f64,
}

#[derive(Debug, Clone, Copy, Default)]
struct Pending {
    tick: u64,
    sample_sent: u64,
    command_received: u64,
    command_sent: u64,
    command_at_plant: u64,
    done: bool,
}

const RING: usize = 64;

/// Histograms of every [`Hop`].
pub struct Latency {
    hist: [Histogram<u64>; 5],
    period_ns: Option<u64>,
    ring: [Pending; RING],
    last_round_trip: u64,
}

impl Latency {
    /// Empty histograms (1 ns to 100 s, 3 significant digits).
    pub fn new(period_ns: Option<u64>) -> Self {
        let h = || {
            Histogram::<u64>::new_with_bounds(1, 100_000_000_000, 3)
                .expect("valid histogram bounds")
        };
        Self {
            hist: [h(), h(), h(), h(), h()],
            period_ns,
            ring: [Pending::default(); RING],
            last_round_trip: 0,
        }
    }

    /// The histogram of `hop` (values in ns).
    pub fn histogram(&self, hop: Hop) -> &Histogram<u64> {
        &self.hist[Hop::ALL.iter().position(|h| *h == hop).expect("known hop")]
    }

    fn record(&mut self, hop: Hop, ns: u64) {
        let i = Hop::ALL.iter().position(|h| *h == hop).expect("known hop");
        let v = ns.max(1);
        match (hop, self.period_ns) {
            // Coordinated omission: a stalled loop would otherwise hide the samples it failed to send.
            (Hop::RoundTrip, Some(p)) => self.hist[i].record_correct(v, p),
            _ => self.hist[i].record(v),
        }
        .ok();
    }

    fn slot(&mut self, tick: u64) -> &mut Pending {
        let s = &mut self.ring[(tick % RING as u64) as usize];
        if s.tick != tick {
            *s = Pending {
                tick,
                ..Pending::default()
            };
        }
        s
    }

    fn complete(&mut self, tick: u64) {
        let s = *self.slot(tick);
        if s.done
            || s.sample_sent == 0
            || s.command_received == 0
            || s.command_sent == 0
            || s.command_at_plant == 0
        {
            return;
        }
        self.slot(tick).done = true;
        self.record(
            Hop::PlantToController,
            s.command_received.saturating_sub(s.sample_sent),
        );
        self.record(
            Hop::ControllerCompute,
            s.command_sent.saturating_sub(s.command_received),
        );
        self.record(
            Hop::ControllerToPlant,
            s.command_at_plant.saturating_sub(s.command_sent),
        );
        let rt = s.command_at_plant.saturating_sub(s.sample_sent);
        self.last_round_trip = rt;
        self.record(Hop::RoundTrip, rt);
    }

    /// Forget the per-tick stamps but keep the histograms: the next episode
    /// restarts its ticks at 0, and a stamp of the previous episode must not
    /// be matched with them.
    pub fn new_episode(&mut self) {
        self.ring = [Pending::default(); RING];
    }

    /// The most recent round trip [ns].
    pub fn last_round_trip_ns(&self) -> u64 {
        self.last_round_trip
    }

    /// Stamps of a sample (its own, and the plant's receipt of the previous command).
    pub fn on_sample<const NX: usize, const NU: usize>(
        &mut self,
        s: &StateSample<NX, NU>,
        received_ns: u64,
    ) {
        if s.sent_ns != 0 && received_ns != 0 {
            self.record(Hop::AnalyzerLag, received_ns.saturating_sub(s.sent_ns));
            self.slot(s.tick).sample_sent = s.sent_ns;
        }
        if s.command_tick != u64::MAX && s.command_received_ns != 0 {
            self.slot(s.command_tick).command_at_plant = s.command_received_ns;
            self.complete(s.command_tick);
        }
    }

    /// Stamps of a command.
    pub fn on_command<const NX: usize, const NU: usize>(
        &mut self,
        c: &Command<NX, NU>,
        _received_ns: u64,
    ) {
        if c.sample_received_ns != 0 && c.sent_ns != 0 {
            let s = self.slot(c.tick);
            s.command_received = c.sample_received_ns;
            s.command_sent = c.sent_ns;
            self.complete(c.tick);
        }
    }

    /// Percentiles of `hop` in microseconds.
    pub fn percentiles(&self, hop: Hop) -> Percentiles {
        let h = self.histogram(hop);
        let us = |q: f64| h.value_at_quantile(q) as f64 / 1000.0;
        Percentiles {
            count: h.len(),
            p50: us(0.5),
            p90: us(0.9),
            p99: us(0.99),
            p999: us(0.999),
            max: h.max() as f64 / 1000.0,
        }
    }
}
