//! The timing options of a run (`refspread plant`, `refspread run`): which
//! controller's reference the drive follows, a simulated command delay and
//! loss, actuator limits, and where a realtime plant applies a command.

use crate::Actuation;
use crate::timing::{ApplyAt, DelaySource, Schedule};
use refspread::bundle::LoadedBundle;
use refspread::control::ControllerKind;
use refspread::transport::Pacing;

/// Timing options; the defaults are the pipeline without a timing model
/// (realtime: commands act at their measured arrival).
#[derive(Debug, Clone, Default, PartialEq, clap::Args)]
pub struct TimingArgs {
    /// The controller: `rs` (reference spreading, (3.15)-(3.19)) or `classic` (the
    /// time-switched tracking baseline of the non-extended reference; the plant's drive then
    /// switches the feedforward at the nominal tau).
    #[arg(long, default_value = "rs", value_name = "rs|classic")]
    pub controller: ControllerKind,
    /// A simulated command delay DIST: a duration (`2ms`), `uniform:LO..HI`, `normal:MEAN,SD`
    /// (truncated at 0), `exp:MEAN`, `hgrm:FILE` (an .hgrm file a run wrote), `BASE+DIST`, or
    /// `trace:RUN` (the per-tick delays and losses a realtime run recorded: RUN/timing.csv,
    /// command k gets tick k's, wrapping past its end). Lockstep: the delay of every command (deterministic under --timing-seed); realtime: added
    /// to the measured arrival ("what if my fieldbus added 2 ms").
    #[arg(long, value_name = "DIST", allow_hyphen_values = true)]
    pub inject: Option<String>,
    /// Probability in [0, 1] that a command is lost (never arrives; the command in force is
    /// held).
    #[arg(long, value_name = "P", allow_negative_numbers = true)]
    pub loss: Option<f64>,
    /// Actuator limits |u_j| <= U_j on the total input (feedforward plus feedback), one per
    /// input (F_1, F_2, tau_rot for the plank-block; `inf`: unlimited). Every clipped tick is
    /// flagged SATURATED and counted.
    #[arg(
        long,
        value_name = "U1,U2,...",
        value_delimiter = ',',
        allow_negative_numbers = true
    )]
    pub saturation: Option<Vec<f64>>,
    /// Seed of the --inject and --loss draws (episode e draws from (seed, e)).
    #[arg(long, default_value_t = 0, value_name = "K")]
    pub timing_seed: u64,
    /// Realtime: apply each command at its measured `arrival` (t_k + received - sent, plus
    /// --inject) or, as before the timing model, at `tick-start` over the whole step however
    /// late it came [default: arrival; lockstep: tick-start, the only choice].
    #[arg(long, value_name = "arrival|tick-start")]
    pub apply_at: Option<ApplyAt>,
}

/// The resolved options.
#[derive(Debug, Clone, PartialEq)]
pub struct Timing<const NU: usize> {
    /// Controller and limits.
    pub actuation: Actuation<NU>,
    /// The simulated delay and loss.
    pub schedule: Schedule,
    /// Where a realtime command acts.
    pub apply_at: ApplyAt,
}

impl TimingArgs {
    /// Check the options against `bundle` and `pacing`; errors are one line
    /// naming the flag.
    pub fn resolve<const NX: usize, const NU: usize>(
        &self,
        bundle: &LoadedBundle<NX, NU>,
        pacing: Pacing,
    ) -> Result<Timing<NU>, String> {
        let delay = match &self.inject {
            Some(d) => DelaySource::parse(d, "--inject")?,
            None => DelaySource::default(),
        };
        let loss = self.loss.unwrap_or(0.0);
        if !(0.0..=1.0).contains(&loss) {
            return Err(format!("--loss {loss}: must be a probability in [0, 1]"));
        }
        let limit = match &self.saturation {
            Some(u) => Some(crate::check_limits(bundle, u, "--saturation")?),
            None => None,
        };
        let apply_at = match (pacing, self.apply_at) {
            (Pacing::Lockstep, Some(ApplyAt::Arrival)) => {
                return Err(
                    "--apply-at arrival: lockstep has no measured arrival (it is deterministic); use --inject DIST for a delay, or --pacing realtime"
                        .into(),
                );
            }
            (Pacing::Lockstep, _) => ApplyAt::TickStart,
            (Pacing::Realtime, a) => a.unwrap_or_default(),
        };
        Ok(Timing {
            actuation: Actuation {
                controller: self.controller,
                limit,
            },
            schedule: Schedule {
                delay,
                loss,
                seed: self.timing_seed,
            },
            apply_at,
        })
    }

    /// The same options as command-line arguments (the launcher passes them on).
    pub fn to_args(&self) -> Vec<String> {
        let mut a = vec!["--controller".into(), self.controller.to_string()];
        if let Some(d) = &self.inject {
            a.extend(["--inject".into(), d.clone()]);
        }
        if let Some(p) = self.loss {
            a.extend(["--loss".into(), p.to_string()]);
        }
        if let Some(u) = &self.saturation {
            let u: Vec<String> = u.iter().map(f64::to_string).collect();
            a.extend(["--saturation".into(), u.join(",")]);
        }
        a.extend(["--timing-seed".into(), self.timing_seed.to_string()]);
        if let Some(at) = self.apply_at {
            a.extend(["--apply-at".into(), at.to_string()]);
        }
        a
    }
}
