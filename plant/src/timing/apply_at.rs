//! Where a realtime plant puts a command: at its measured arrival, or (the
//! behaviour before the timing model, kept for comparison) at the start of
//! the step.

/// `--apply-at`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ApplyAt {
    /// At `t_k + (received - sent)`: one simulated second is one wall
    /// second, so the simulated plant feels the latency the run measured
    /// (plus whatever `--inject` adds).
    #[default]
    Arrival,
    /// At `t_k`, over the whole step, however late it came (only an
    /// `--inject`ed delay moves it).
    TickStart,
}

impl ApplyAt {
    /// `"arrival"` / `"tick-start"`.
    pub fn as_str(self) -> &'static str {
        match self {
            ApplyAt::Arrival => "arrival",
            ApplyAt::TickStart => "tick-start",
        }
    }

    /// The delay [s] after `t_k` at which a command acts: the measured
    /// arrival `received_ns - sent_ns` (realtime, [`ApplyAt::Arrival`])
    /// plus the simulated `injected` one.
    pub fn delay(self, sent_ns: u64, received_ns: u64, injected: f64) -> f64 {
        match self {
            ApplyAt::Arrival => received_ns.saturating_sub(sent_ns) as f64 / 1e9 + injected,
            ApplyAt::TickStart => injected,
        }
    }
}

impl std::fmt::Display for ApplyAt {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::str::FromStr for ApplyAt {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "arrival" => Ok(ApplyAt::Arrival),
            "tick-start" => Ok(ApplyAt::TickStart),
            _ => Err(format!("{s:?}: --apply-at is arrival or tick-start")),
        }
    }
}
