//! `refspread reference`: the nominal simultaneous impact of the reference
//! (Table 5.3, Appendix D) and the no-superfluous-contact angle psi (2.19), (E.1)-(E.3).

use clap::Args;
use refspread::model::{PlankBlock, superfluous_contact_angle};
use refspread::scenario::{Scenario, SystemScenario, TripodScenario};
use refspread::study::TripodSetup;
use refspread::thesis::{PSI_GRADIENT_PRINTED, PSI_PRINTED};
use serde_json::json;

use crate::common::{ScenarioArg, prepare};
use crate::error::CliError;
use crate::output::{num, print_json, vec_json, vec_text};

/// `refspread reference`.
#[derive(Debug, Clone, Args)]
#[command(
    about = "The reference's nominal simultaneous impact at tau and psi of (2.19)/(E.1)",
    long_about = "Designs the reference of Appendix D from the boundary values of Table 5.3 \
(free-motion quintics (D.5)-(D.8), the simultaneous inelastic impact 11<-00 (5.15)-(5.17), \
contact-phase quintics (D.11)-(D.16)) and prints what happens at the nominal impact time tau: \
the states alpha(tau-) and alpha(tau+) in the order of (5.19) \
(x_l, y_l, theta_l, phi, xdot_l, ydot_l, thetadot_l, phidot), the feedforward mu(tau-) and \
mu(tau+) = (F_1, F_2, tau_rot) (5.6), and the angle psi of (2.19)/(E.1) between the contact \
normals in the mass-matrix metric, with its gradient (E.3). psi >= pi/2 means no superfluous \
contacts. It is computed with the model's own mass matrix (5.3) (about 1.941 rad); the thesis \
prints 1.9843, which is reproduced by counting the plank's hinge inertia twice (ERRATA).\n\n\
With --scenario tripod (TRIPOD.md): the tripod's reference (body quintics in local coordinates, \
the simultaneous impact 111<-000 of the three feet, reduced-coordinate quintics in contact \
without tilting torque) and what happens at tau: alpha(tau-/+) in the state order (x_l, y_l, \
z_l, alpha, beta, gamma, phi) and their rates, mu(tau-/+) = (F_x, F_y, F_z, tau_x, tau_y, \
tau_z) in world axes, the three feet's impulses [N s] and the smallest contact force along the \
contact reference [N] (a reference whose contact force turns negative is refused, naming the \
time).",
    after_help = "Examples:\n  refspread reference\n  refspread reference --json\n  refspread reference --scenario my.toml --json\n  refspread reference --scenario tripod --json"
)]
pub struct ReferenceCmd {
    #[command(flatten)]
    scenario: ScenarioArg,
    /// Print one JSON object: tau, pre, post, mu_pre, mu_post, psi, psi_gradient, phi_tau,
    /// phidot_tau (the tripod: impulses and min_contact_force instead of psi).
    #[arg(long)]
    json: bool,
}

impl ReferenceCmd {
    /// Run the command.
    pub fn run(&self) -> Result<(), CliError> {
        match SystemScenario::load(&self.scenario.scenario)? {
            SystemScenario::PlankBlock(s) => self.plank_block(&s),
            SystemScenario::Tripod(s) => self.tripod(&s),
        }
    }

    /// The tripod's nominal impact (TRIPOD.md "Numbers to report").
    fn tripod(&self, scenario: &TripodScenario) -> Result<(), CliError> {
        let setup = TripodSetup::new(scenario)?;
        let imp = setup.impact;
        if self.json {
            return print_json(&json!({
                "scenario": scenario.name,
                "system": "tripod",
                "tau": num(imp.tau),
                "pre": vec_json(&imp.pre),
                "post": vec_json(&imp.post),
                "mu_pre": vec_json(&imp.mu_pre),
                "mu_post": vec_json(&imp.mu_post),
                "impulses": vec_json(&imp.impulses),
                "min_contact_force": num(imp.min_contact_force),
                "min_contact_force_time": num(imp.min_contact_force_time),
                "min_contact_force_foot": imp.min_contact_force_foot,
                "phi_tau": num(imp.pre[6]),
                "phidot_tau": num(imp.pre[13]),
            }));
        }
        println!("Reference of scenario `{}` (TRIPOD.md)", scenario.name);
        println!("state order: (x_l, y_l, z_l, alpha, beta, gamma, phi) and their rates");
        println!();
        println!("tau                 = {:.6} s", imp.tau);
        println!("alpha(tau-)         = {}", vec_text(&imp.pre, 4));
        println!("alpha(tau+)         = {}", vec_text(&imp.post, 4));
        println!("mu(tau-)  (F, tau)  = {}", vec_text(&imp.mu_pre, 4));
        println!("mu(tau+)  (F, tau)  = {}", vec_text(&imp.mu_post, 4));
        println!(
            "plank at tau-       : phi = {:.4} rad, phidot = {:.4} rad/s",
            imp.pre[6], imp.pre[13]
        );
        println!();
        println!(
            "impulses 111<-000   = {} N s (feet 1, 2, 3; all positive)",
            vec_text(&imp.impulses, 4)
        );
        println!(
            "min contact force   = {:.4} N (foot {} at t = {:.4} s, along the contact reference)",
            imp.min_contact_force, imp.min_contact_force_foot, imp.min_contact_force_time
        );
        Ok(())
    }

    /// The plank-block's nominal impact and psi.
    fn plank_block(&self, scenario: &Scenario) -> Result<(), CliError> {
        let setup = prepare(scenario)?;
        let imp = setup.impact;
        // ERRATA: the thesis's psi uses m_P L_P^2/2 + J_P as the hinge inertia.
        let mut doubled: PlankBlock = setup.model.system;
        doubled.plank_inertia += doubled.plank_mass * doubled.plank_length.powi(2) / 4.0;
        let q = imp.pre.fixed_rows::<4>(0).into_owned();
        let thesis_psi = superfluous_contact_angle::<PlankBlock, 4, 2, 3>(&doubled, &q, 0, 1);
        if self.json {
            return print_json(&json!({
                "scenario": scenario.name,
                "tau": num(imp.tau),
                "pre": vec_json(&imp.pre),
                "post": vec_json(&imp.post),
                "mu_pre": vec_json(&imp.mu_pre),
                "mu_post": vec_json(&imp.mu_post),
                "psi": num(imp.psi),
                "psi_gradient": vec_json(&imp.psi_gradient),
                "phi_tau": num(imp.pre[3]),
                "phidot_tau": num(imp.pre[7]),
                "psi_hinge_inertia_doubled": num(thesis_psi.psi),
            }));
        }
        println!(
            "Reference of scenario `{}` (Table 5.3, Appendix D)",
            scenario.name
        );
        println!(
            "state order (5.19): (x_l, y_l, theta_l, phi, xdot_l, ydot_l, thetadot_l, phidot)"
        );
        println!();
        println!("tau                 = {:.6} s", imp.tau);
        println!("alpha(tau-)         = {}", vec_text(&imp.pre, 4));
        println!("alpha(tau+)         = {}", vec_text(&imp.post, 4));
        println!("mu(tau-)  (F1,F2,T) = {}", vec_text(&imp.mu_pre, 4));
        println!("mu(tau+)  (F1,F2,T) = {}", vec_text(&imp.mu_post, 4));
        println!(
            "plank at tau-       : phi = {:.4} rad, phidot = {:.4} rad/s",
            imp.pre[3], imp.pre[7]
        );
        println!();
        println!(
            "psi (2.19)/(E.1)    = {:.4} rad  ({}: psi {} pi/2 = {:.4})",
            imp.psi,
            if imp.psi >= std::f64::consts::FRAC_PI_2 {
                "no superfluous contacts"
            } else {
                "SUPERFLUOUS CONTACTS"
            },
            if imp.psi >= std::f64::consts::FRAC_PI_2 {
                ">="
            } else {
                "<"
            },
            std::f64::consts::FRAC_PI_2
        );
        println!("d psi / dx (E.3)    = {}", vec_text(&imp.psi_gradient, 4));
        println!();
        println!(
            "The thesis prints psi = {PSI_PRINTED} and d psi/dx = ({}). With the plank's hinge",
            PSI_GRADIENT_PRINTED
                .iter()
                .map(|x| format!("{x}"))
                .collect::<Vec<_>>()
                .join(", ")
        );
        println!(
            "inertia counted twice (m_P L_P^2/2 + J_P instead of the m_P L_P^2/4 + J_P of (5.3))"
        );
        println!(
            "this model gives psi = {:.4}, d psi/dx = {}: that is how the",
            thesis_psi.psi,
            vec_text(&thesis_psi.gradient, 4)
        );
        println!(
            "printed number arises (ERRATA). The value above uses the model's own mass matrix."
        );
        Ok(())
    }
}
