//! `refspread design-gains`: time-varying LQR gains along the reference on
//! the local model of Chapter 4, through the conewise jump (Section 6.2).

use std::path::PathBuf;

use clap::Args;
use refspread::design::{Weights, certify_setup, design_table};
use refspread::scenario::SystemScenario;
use refspread::system::{Setup, SetupVisitor, System, prepare};
use serde_json::{Value, json};

use crate::certify::{certificate_json, print_certificate};
use crate::common::ScenarioArg;
use crate::error::CliError;
use crate::output::{num, print_json};

/// `refspread design-gains`.
#[derive(Debug, Clone, Args)]
#[command(
    about = "Design time-varying LQR gains K(t) through the conewise jump on the local model, and certify them",
    long_about = "Finite-horizon LQR along the extended reference on the local model (4.31) of the \
positive homogenization: on each measurable segment the Riccati differential equation \
-Pdot = A^T P + P A - P B R^-1 B^T P + Q (classical RK4, 0.1 ms steps) backward from \
P(tf) = Q_f, with the mode's A(t) = D1 f, B(t) = D2 f (4.32) along the segment's reference, \
in the coordinates and with the inputs of the scenario's feedback (in contact: the reduced \
coordinates x_l, phi and their rates, and the inputs (F_1, F_2), tau_rot = 0 as (F.22)). \
The gain is K(t) = R^-1 B^T P(t), v = -K z (B.4).\n\n\
At the nominal event the jump bound P(tau-) = sum_s G_s^T P(tau+) G_s over the c! sequences \
(4.49): every term is positive semidefinite, so P(tau-) dominates G_s^T P(tau+) G_s for \
each cone. The unspecified modes keep (3.18)/(3.19) (no gain).\n\n\
Defaults (scaled by the reference, Bryson's rule): Q = diag(1/c_q^2 on positions, 1/c_v^2 on \
velocities) with c_q the reference's largest displacement from alpha(t0) and c_v its largest \
speed; R = 1e-4 / c_u^2 I with c_u its largest feedforward entry; Q_f = Q.\n\n\
By default the gains are designed for the scenario's control rate (control.rate_hz; --rate HZ \
for another): a controller that samples at t_k and holds its input sees the local model as \
z_k+1 = A_k z_k + B_k v_k with A_k = Phi(t_k+1, t_k), B_k = int Phi B over the period (the \
variational equation along the reference); the discrete Riccati recursion with the stage cost \
h Q, h R gives K_k at the controller's ticks. Gains designed for continuous control (--continuous) \
can be too stiff for a zero-order hold: at 1 kHz the default continuous design leaves the plank \
within 40 ms. A table is used only at the rate it was designed for: simulate, prepare, run and timing \
refuse it at another (one line, exit 2).\n\n\
Writes the gains table (K(t), P(t) at the ticks or every 2 ms per segment, TOML, docs/gains.md) tied to the \
scenario's model and reference by a design hash, and runs the certificate on it \
(`refspread certify --gains FILE`). Use it with `simulate --gains FILE` or \
`[control] gains = \"FILE\"`.",
    after_help = "Examples:\n  refspread design-gains --out out/gains.toml\n  refspread design-gains --r 1e-5,1e-5,1e-5 --json\n  refspread simulate --case case2 --eps 1 --loop closed --control sampled --gains out/gains.toml\n  refspread design-gains --continuous --out out/gains-ct.toml\n  refspread simulate --case case2 --eps 1 --loop closed --gains out/gains-ct.toml\n\n\
JSON keys: out, q, r, qf, jump_bound, certified, rate_hz (null: continuous) (and certificate)."
)]
pub struct DesignGainsCmd {
    #[command(flatten)]
    scenario: ScenarioArg,
    /// diag Q, NX comma-separated entries >= 0 (default: scaled by the reference).
    #[arg(
        long,
        value_delimiter = ',',
        value_name = "DIAG",
        allow_negative_numbers = true
    )]
    q: Option<Vec<f64>>,
    /// diag R, NU comma-separated entries > 0 (default: 1e-4 / c_u^2).
    #[arg(
        long,
        value_delimiter = ',',
        value_name = "DIAG",
        allow_negative_numbers = true
    )]
    r: Option<Vec<f64>>,
    /// diag Q_f, NX comma-separated entries >= 0 (default: Q).
    #[arg(
        long,
        value_delimiter = ',',
        value_name = "DIAG",
        allow_negative_numbers = true
    )]
    qf: Option<Vec<f64>>,
    /// Design for a controller sampling at HZ with a zero-order hold (the
    /// discrete Riccati recursion on the local model's per-period
    /// transitions); default: the scenario's control.rate_hz (1000 for
    /// `thesis`), the rate `simulate --control sampled`, `prepare` and `run` use.
    #[arg(long, value_name = "HZ", conflicts_with = "continuous")]
    rate: Option<f64>,
    /// Design for continuous control (the Riccati differential equation),
    /// for `simulate --control continuous`.
    #[arg(long)]
    continuous: bool,
    /// The gains table to write.
    #[arg(long, value_name = "FILE", default_value = "gains.toml")]
    out: PathBuf,
    /// Print one JSON object: out, q, r, qf, jump_bound, certified, rate_hz.
    #[arg(long)]
    json: bool,
}

struct Run<'a> {
    cmd: &'a DesignGainsCmd,
    name: &'a str,
}

impl SetupVisitor for Run<'_> {
    type Output = Result<(), CliError>;
    fn visit<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
        self,
        setup: Setup<Y, NQ, NX, NC, NU>,
    ) -> Self::Output
    where
        Y: System<NQ, NX, NC, NU>,
    {
        let d = Weights::<NX, NU>::defaults(&setup.reference);
        let pick =
            |v: &Option<Vec<f64>>, default: &[f64]| v.clone().unwrap_or_else(|| default.to_vec());
        let qf_default = pick(&self.cmd.q, d.qf.as_slice());
        let weights = Weights::<NX, NU>::from_diagonals(
            &pick(&self.cmd.q, d.q.as_slice()),
            &pick(&self.cmd.r, d.r.as_slice()),
            &pick(&self.cmd.qf, &qf_default),
        )
        .map_err(|e| CliError::bad(e.to_string()))?;
        let rate = if self.cmd.continuous {
            None
        } else {
            let rate = self.cmd.rate.unwrap_or(setup.control().rate_hz);
            let r = &setup.reference;
            crate::simulate::check_rate(rate, r.tf - r.t0)?;
            Some(rate)
        };
        let table = design_table(&setup, self.name, &weights, rate)
            .map_err(|e| CliError::bad(format!("design-gains: {e}")))?;
        let c = certify_setup(&setup, Some(&table));
        let out = &self.cmd.out;
        if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
            crate::output::ensure_dir(dir)?;
        }
        std::fs::write(out, table.to_toml(setup.jump_gains.guards))
            .map_err(|e| crate::error::io_error(out, &e))?;
        let list = |v: &[f64]| Value::Array(v.iter().map(|&x| num(x)).collect());
        if self.cmd.json {
            return print_json(&json!({
                "out": out.display().to_string(),
                "q": list(weights.q.as_slice()),
                "r": list(weights.r.as_slice()),
                "qf": list(weights.qf.as_slice()),
                "jump_bound": table.jump_bound,
                "rate_hz": rate.map_or(Value::Null, num),
                "certified": c.certified,
                "certificate": certificate_json(&c),
            }));
        }
        let fmt = |v: &[f64]| {
            v.iter()
                .map(|x| format!("{x:.4e}"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        println!(
            "design-gains: scenario `{}`, finite-horizon LQR on the local model",
            self.name
        );
        println!("Q   = diag({})", fmt(weights.q.as_slice()));
        println!("R   = diag({})", fmt(weights.r.as_slice()));
        println!("Q_f = diag({})", fmt(weights.qf.as_slice()));
        println!("jump bound: {}", table.jump_bound);
        match rate {
            Some(r) => println!(
                "control: sampled at {r} Hz, zero-order hold (discrete Riccati recursion per period)"
            ),
            None => println!("control: continuous (Riccati differential equation)"),
        }
        for s in &table.segments {
            let (a, b) = s.span();
            let peak = s.k.iter().map(|k| k.amax()).fold(0.0, f64::max);
            println!(
                "segment {} on [{a}, {b}] s: {} knots, max |K_ij| = {peak:.1}",
                s.key.mode.label(setup.jump_gains.guards),
                s.times.len()
            );
        }
        println!("wrote {}", out.display());
        println!();
        print_certificate(&c);
        Ok(())
    }
}

impl DesignGainsCmd {
    /// Run the command.
    pub fn run(&self) -> Result<(), CliError> {
        let scenario = SystemScenario::load(&self.scenario.scenario)?;
        prepare(
            &scenario,
            Run {
                cmd: self,
                name: scenario.name(),
            },
        )?
    }
}
