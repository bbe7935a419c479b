//! `refspread certify`: the stability certificate of the closed-loop
//! positive homogenization (Section 6.2) for the scenario's hand gains or a
//! designed gains table.

use clap::Args;
use refspread::design::{Certificate, certify_setup};
use refspread::scenario::SystemScenario;
use refspread::system::{Setup, SetupVisitor, System, prepare};
use serde_json::{Value, json};

use crate::common::ScenarioArg;
use crate::error::CliError;
use crate::gains_file::{GainsArg, load};
use crate::output::{num, print_json, table};

/// `refspread certify`.
#[derive(Debug, Clone, Args)]
#[command(
    about = "Certificate V = z^T P z for the closed-loop local model: flow margin per segment, jump margin per cone",
    long_about = "Checks that a gain schedule stabilizes the closed-loop positive homogenization \
(4.31) with V(t, z) = z^T P(t) z (Section 6.2):\n\n\
* flow: M = Pdot + A_cl^T P + P A_cl with A_cl = A - B K negative definite along each \
measurable segment (00 on [t0, tau], 11 on [tau, tf]), on a 1 ms grid refined where the \
margin nears 0; margin = lambda_max(M) / lambda_max(P) [1/s], so that Vdot <= margin V;\n\
* per step, instead of the flow, for a table designed for sampled control (design-gains \
--rate, rate_hz in the file): on each control period [t_k, t_k+1] of the table, with the \
zero-order-hold transition of the local model A_cl = Phi - Gamma K_k (variational equation), \
A_cl^T P_k+1 A_cl - P_k negative definite; margin = its lambda_max / lambda_max(P_k), so that \
V_k+1 <= (1 + margin) V_k;\n\
* jump: G_s^T P(tau+) G_s - P(tau-) negative semidefinite for each of the c! sequences s (every \
cone of the conewise jump (4.49)); margin = its lambda_max / lambda_max(P(tau-)).\n\n\
In contact both are posed on the reduced coordinates (x_l, phi and their rates for the \
plank-block): the constrained directions are zeroed by the jump map and then held by the \
constraint. A margin is negative where the condition holds, positive where it fails; \
`certified` is true when every one holds, and `worst` names the worst place.\n\n\
P: with --gains FILE the table's own P(t) (the Riccati cost-to-go of design-gains); without, \
the scenario's hand gains ([control] free/contact) with the frozen-time closed-loop Lyapunov \
equation A_cl(t)^T P + P A_cl(t) = -Q (the default Q of design-gains). A P that is not \
positive definite (an unstable frozen closed loop) fails.\n\n\
What it proves: V decreases along the local model, which is first order in eps; the plant \
itself is checked by simulation (`simulate --gains FILE`). docs/gains.md.",
    after_help = "Examples:\n  refspread certify                       # the thesis's hand gains K = 40\n  refspread certify --gains gains.toml --json\n\n\
JSON keys: certified, flow [{segment, margin, worst_t}], jump [{sequence, margin}], worst, gains, lyapunov, rate_hz (null: continuous)."
)]
pub struct CertifyCmd {
    #[command(flatten)]
    scenario: ScenarioArg,
    #[command(flatten)]
    gains: GainsArg,
    /// Print one JSON object: certified, flow, jump, worst.
    #[arg(long)]
    json: bool,
}

/// The certificate as JSON (the stable keys).
pub fn certificate_json(c: &Certificate) -> Value {
    json!({
        "certified": c.certified,
        "flow": c.flow.iter().map(|f| json!({
            "segment": f.segment,
            "margin": num(f.margin),
            "worst_t": num(f.worst_t),
            "definite": f.definite,
        })).collect::<Vec<_>>(),
        "jump": c.jump.iter().map(|j| json!({"sequence": j.sequence, "margin": num(j.margin)})).collect::<Vec<_>>(),
        "worst": c.worst,
        "rate_hz": c.rate_hz.map_or(Value::Null, num),
    })
}

/// Print the certificate as text.
pub fn print_certificate(c: &Certificate) {
    let rows: Vec<Vec<String>> = c
        .flow
        .iter()
        .map(|f| {
            vec![
                format!(
                    "{} {}",
                    if c.rate_hz.is_some() { "step" } else { "flow" },
                    f.segment
                ),
                format!(
                    "{:+.4e} {}",
                    f.margin,
                    if c.rate_hz.is_some() {
                        "per step"
                    } else {
                        "/s"
                    }
                ),
                format!(
                    "t = {:.4} s{}",
                    f.worst_t,
                    if f.definite { "" } else { ", P not definite" }
                ),
            ]
        })
        .chain(c.jump.iter().map(|j| {
            vec![
                format!("jump {}", j.sequence),
                format!("{:+.4e}", j.margin),
                String::new(),
            ]
        }))
        .collect();
    print!("{}", table(&["condition", "margin", "worst at"], &rows));
    println!("certified: {} (worst: {})", c.certified, c.worst);
}

struct Run<'a> {
    cmd: &'a CertifyCmd,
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
        let table = match &self.cmd.gains.gains {
            Some(path) => Some(load(&setup, path)?),
            None => None,
        };
        let c = certify_setup(&setup, table.as_ref());
        let (gains, lyapunov) = match &self.cmd.gains.gains {
            Some(p) => (p.display().to_string(), "riccati"),
            None => ("hand".to_owned(), "frozen"),
        };
        if self.cmd.json {
            let mut v = certificate_json(&c);
            v["gains"] = Value::String(gains);
            v["lyapunov"] = Value::String(lyapunov.into());
            return print_json(&v);
        }
        println!(
            "certify: scenario `{}`, gains {gains}, P from the {}",
            self.name,
            if lyapunov == "riccati" {
                "table (Riccati cost-to-go)"
            } else {
                "frozen-time closed-loop Lyapunov equation"
            }
        );
        print_certificate(&c);
        Ok(())
    }
}

impl CertifyCmd {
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
