//! Validation of the positive homogenization: against the thesis's printed
//! numbers and, decisively, against the hybrid plant itself.

use super::{EventGains, LocalModel, LocalTrajectory};
use crate::scenario::{Case, Scenario};
use crate::sim::{EventSimulator, SimOptions, Tolerances};
use crate::study::{PlankBlockSetup, run_episode};
use crate::system::{Setup, System};
use crate::thesis::{Agreement, compare_jump_gains};
use nalgebra::SVector;

fn setup() -> PlankBlockSetup {
    PlankBlockSetup::new(&Scenario::builtin("thesis").unwrap()).unwrap()
}

pub(super) const TIGHT: Tolerances = Tolerances {
    rtol: 1e-12,
    atol: 1e-12,
};

#[test]
fn sequence_gains_agree_with_e5_e6_except_the_documented_entries() {
    let s = setup();
    let seq = &s.jump_gains.sequences;
    assert_eq!(seq[0].sequence.notation(2), "11<-01<-00");
    assert_eq!(seq[1].sequence.notation(2), "11<-10<-00");
    let rows = compare_jump_gains(&seq[0].gain, &seq[1].gain);
    assert_eq!(rows.len(), 128);
    let mismatches: Vec<_> = rows
        .iter()
        .filter(|r| r.agreement == Agreement::Mismatch)
        .collect();
    assert!(mismatches.is_empty(), "{mismatches:#?}");
    assert_eq!(
        rows.iter()
            .filter(|r| r.agreement == Agreement::Typo)
            .count(),
        1
    );
    // ERRATA: (5,2) comes out near 0 instead of -0.2688, (5,3) near 0.394 instead of 0.3579.
    assert!(seq[0].gain[(4, 1)].abs() < 1e-3 && (seq[0].gain[(4, 2)] - 0.394).abs() < 1e-3);
    // The two gains differ only in their third column (continuity on z_theta = 0).
    let d = seq[0].gain - seq[1].gain;
    for c in (0..8).filter(|&c| c != 2) {
        assert!(d.column(c).amax() < 1e-12, "column {} differs", c + 1);
    }
}

#[test]
fn shaping_condition_reduces_to_the_sign_of_z_theta() {
    // (5.26): -0.2 z_theta <= 0 selects 11<-01<-00.
    let s = setup();
    let a = s.jump_gains.shaping().unwrap();
    let mut expected = SVector::<f64, 8>::zeros();
    expected[2] = -0.2;
    assert!((a - expected).amax() < 1e-12, "{a}");
    let mut z = SVector::<f64, 8>::zeros();
    z[2] = 0.1;
    assert_eq!(s.jump_gains.select(&z).sequence, 0);
    z[2] = -0.1;
    assert_eq!(s.jump_gains.select(&z).sequence, 1);
    z[2] = 0.0;
    let tie = s.jump_gains.select(&z);
    assert!(
        tie.tie && tie.sequence == 0,
        "a point on the cone boundary picks the lowest guard and says so"
    );
}

#[test]
fn the_jump_is_positively_homogeneous_but_not_linear() {
    let s = setup();
    let g = &s.jump_gains;
    let z1 = SVector::<f64, 8>::from([0.0, 0.0, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0]);
    let z2 = SVector::<f64, 8>::from([0.0, 0.0, -0.3, 0.0, 0.0, 0.0, 0.0, 0.0]);
    for z in [
        z1,
        z2,
        SVector::<f64, 8>::from([0.1, -0.2, 0.3, 0.1, 0.05, -0.1, 0.2, 0.3]),
    ] {
        for scale in [1e-3, 0.5, 7.0] {
            let (a, sa) = g.jump(&(z * scale));
            let (b, sb) = g.jump(&z);
            assert_eq!(sa.sequence, sb.sequence);
            assert!((a - b * scale).amax() < 1e-12 * (1.0 + b.amax() * scale));
        }
    }
    // (E.8)-(E.12): the sum of the jumps is not the jump of the sum (velocity level).
    let (p1, s1) = g.jump(&z1);
    let (p2, s2) = g.jump(&z2);
    let (p3, s3) = g.jump(&(z1 + z2));
    assert_eq!((s1.sequence, s2.sequence, s3.sequence), (0, 1, 0));
    let gap = p1 + p2 - p3;
    assert!(gap.fixed_rows::<4>(4).amax() > 0.1, "{gap}");
    // Positions of (E.9), (E.12) to the printed digits; (E.12)'s first entry is 3.4e-4 (ERRATA).
    for (got, want) in [
        (p1[0], 8.5e-4),
        (p1[3], 0.0057),
        (p2[0], -5.1e-4),
        (p2[3], -0.0034),
        (p3[0], 3.4e-4),
        (p3[3], 0.0023),
    ] {
        assert!((got - want).abs() < 5e-5, "{got} vs {want}");
    }
    // Plank velocities inherit only the tiny (8,3) difference; block velocities the (5,3) one.
    for (got, want) in [(p1[7], 1.0816), (p2[7], 1.3213), (p3[7], 0.4326)] {
        assert!((got - want).abs() < 1e-3, "{got} vs {want}");
    }
}

#[test]
fn a_non_transversal_guard_is_a_clear_error() {
    // An impact with no approach velocity violates Assumption 3.1.
    let mut sc = Scenario::builtin("thesis").unwrap();
    sc.reference.impact.ydot = -1e-12;
    let err = match PlankBlockSetup::new(&sc) {
        Err(e) => e.to_string(),
        Ok(_) => panic!("expected a transversality error"),
    };
    assert!(
        err.contains("not transversal")
            && err.contains("Assumption 3.1")
            && err.contains("t = 1.0"),
        "{err}"
    );
}

/// `|(x_eps(t) - alphabar(t))/eps - z(t)|` at `times` for the plant under
/// the open-loop feedforward or the closed-loop RS law, from
/// `x(t0) = alpha(t0) + eps direction`.
///
/// The plant is simulated as a mathematical hybrid system: the plank is
/// treated as long enough (no domain check), as in the thesis's own
/// simulations, because for case2 `|z(3)|` is about 4000 and the block
/// would slide past the plank's end for every eps >= 1e-4.
pub(super) fn first_order_residuals<
    Y,
    const NQ: usize,
    const NX: usize,
    const NC: usize,
    const NU: usize,
>(
    s: &Setup<Y, NQ, NX, NC, NU>,
    traj: &LocalTrajectory<NX>,
    direction: &[f64; NX],
    closed: bool,
    eps: f64,
    times: &[f64],
) -> Vec<f64>
where
    Y: System<NQ, NX, NC, NU>,
{
    let options = SimOptions {
        tol: TIGHT,
        simultaneity: 1e-12,
        check_domain: false,
        ..SimOptions::default()
    };
    let mut sim = EventSimulator::new(s.model.clone(), options);
    let mut law = s.law(closed);
    let ep = run_episode(
        &mut sim,
        &s.reference,
        &mut law,
        &s.initial_state(eps, direction),
        times,
    );
    assert!(ep.stopped.is_none(), "{:?}", ep.stopped);
    assert_eq!(ep.samples.len(), times.len());
    ep.samples
        .iter()
        .map(|smp| {
            assert!(
                !smp.unspecified,
                "sample at {} inside the unspecified modes",
                smp.t
            );
            (smp.e_r / eps - traj.z(smp.t)).norm()
        })
        .collect()
}

/// Numerical floor of the absolute residual `|x_eps - alphabar - eps z|`
/// with tolerances 1e-12 (reference, plant and local model integrations).
const FLOOR: f64 = 1e-9;

pub(super) fn assert_first_order(label: &str, eps: &[f64], errs: &[Vec<f64>], times: &[f64]) {
    for (j, &t) in times.iter().enumerate() {
        let e: Vec<f64> = errs.iter().map(|v| v[j]).collect();
        let absolute: Vec<f64> = e.iter().zip(eps).map(|(e, eps)| e * eps).collect();
        if absolute.iter().all(|&r| r < FLOOR) {
            // Exactly linear here (free flight of the block): the residual is integration noise.
            continue;
        }
        // Asymptotically linear: one decade of eps removes a decade of error...
        let last = e[2] / e[1];
        assert!(
            last <= 0.12,
            "{label} t = {t}: err {e:?} (ratio {last:.3} between the two smallest eps)"
        );
        // ...and the error never grows as eps shrinks.
        assert!(e[1] / e[0] <= 0.25, "{label} t = {t}: err {e:?}");
    }
}

#[test]
fn the_local_model_predicts_the_open_loop_plant_to_first_order() {
    let s = setup();
    let times = [0.8, 1.2, 1.8, 3.0];
    let eps = [1e-2, 1e-3, 1e-4];
    for case in [Case::Case1, Case::Case2, Case::Case3] {
        let lm = LocalModel {
            model: &s.model,
            reference: &s.reference,
            gains: std::slice::from_ref(&s.jump_gains),
            feedback: None,
        };
        let traj = lm
            .simulate(&SVector::from(case.direction()), TIGHT)
            .unwrap();
        let errs: Vec<Vec<f64>> = eps
            .iter()
            .map(|&e| first_order_residuals(&s, &traj, &case.direction(), false, e, &times))
            .collect();
        assert_first_order(&format!("{case}"), &eps, &errs, &times);
    }
}

#[test]
fn the_wrong_cone_does_not_predict_case1() {
    // Figure 5.11: with the other sequence's gain the prediction fails after tau.
    let s = setup();
    let mut wrong: EventGains<8> = s.jump_gains.clone();
    let (a, b) = (wrong.sequences[0].gain, wrong.sequences[1].gain);
    wrong.sequences[0].gain = b;
    wrong.sequences[1].gain = a;
    let lm = LocalModel {
        model: &s.model,
        reference: &s.reference,
        gains: std::slice::from_ref(&wrong),
        feedback: None,
    };
    let traj = lm
        .simulate(&SVector::from(Case::Case1.direction()), TIGHT)
        .unwrap();
    let times = [1.2, 1.8, 3.0];
    let errs: Vec<Vec<f64>> = [1e-2, 1e-3, 1e-4]
        .iter()
        .map(|&e| first_order_residuals(&s, &traj, &Case::Case1.direction(), false, e, &times))
        .collect();
    for j in 0..times.len() {
        // The error stays O(1) instead of shrinking with eps.
        assert!(
            errs[2][j] > 0.5 * errs[0][j] && errs[2][j] > 0.1,
            "t = {}: {:?}",
            times[j],
            errs.iter().map(|v| v[j]).collect::<Vec<_>>()
        );
    }
    assert_eq!(s.jump_gains.select(&traj.jumps[0].0).sequence, 0);
    assert_eq!(traj.jumps[0].2.sequence, 0);
}
