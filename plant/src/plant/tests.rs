//! The timing model inside the plant: where a delayed command lands, that
//! the input switches exactly there, and the actuator limits.

use super::*;
use crate::fixtures::plank_block;
use refspread::scenario::Case;
use refspread::sim::DenseStep;
use refspread::wire::phase;

fn command<const NX: usize, const NU: usize>(tick: u64, fb: [f64; NU]) -> Command<NX, NU> {
    Command {
        feedback: fb,
        ..Command::zero(phase::MEASURABLE, tick, 0)
    }
}

#[test]
fn a_delay_lands_in_the_step_that_contains_t_k_plus_d_and_whole_periods_on_a_tick() {
    let (setup, bundle) = plank_block();
    let x0 = setup.initial_state(1.0, &Case::Case3.direction());
    let mut plant = Plant::new(setup.model.clone(), SimOptions::default(), bundle, x0);
    let h = bundle.period();
    let t = |k| bundle.tick_time(k);
    assert_eq!(plant.due(7, 0.0), Due { tick: 7, t: t(7) });
    assert_eq!(
        plant.due(7, h),
        Due { tick: 8, t: t(8) },
        "one period: the next tick's start"
    );
    assert_eq!(plant.due(7, 3.0 * h), Due { tick: 10, t: t(10) });
    let d = 0.37e-3;
    assert_eq!(
        plant.due(7, d),
        Due {
            tick: 7,
            t: t(7) + d
        },
        "inside the step, exactly t_k + d"
    );
    assert_eq!(
        plant.due(7, 2.5 * h),
        Due {
            tick: 9,
            t: t(7) + 2.5 * h
        }
    );
    for _ in 0..12 {
        plant.step(None, 0, 0).unwrap();
    }
    assert_eq!(
        plant.due(7, d),
        Due { tick: 12, t: t(12) },
        "never in the past"
    );
}

/// Every accepted integrator step: where its interpolant starts and stops.
#[derive(Default)]
struct Steps<const NX: usize>(Vec<(DenseStep<NX>, f64)>);

impl<const NX: usize> Observer<NX> for Steps<NX> {
    fn on_step(&mut self, dense: &DenseStep<NX>, t_stop: f64, _mode: refspread::hybrid::Mode) {
        self.0.push((*dense, t_stop));
    }
}

#[test]
fn a_delay_inside_a_step_switches_the_input_at_exactly_t_k_plus_d_on_the_dense_trace() {
    let (setup, bundle) = plank_block();
    let x0 = setup.initial_state(1.0, &Case::Case3.direction());
    let mut plant = Plant::new(setup.model.clone(), SimOptions::default(), bundle, x0);
    let (k, d) = (400u64, 0.37e-3);
    let mut fb = [0.0; 3];
    for j in 0..k {
        fb[0] = j as f64 * 0.01;
        plant.deliver(&command(j, fb), 0.0).unwrap();
        plant.step_on_bus(0, 0).unwrap();
    }
    let old = plant.drive.feedback;
    let new = [25.0, -30.0, 4.0];
    let due = plant.deliver(&command(k, new), d).unwrap();
    let t_switch = bundle.tick_time(k) + d;
    assert_eq!(due.t.to_bits(), t_switch.to_bits());
    let mut steps = Steps::default();
    let s = plant.step_on_bus_observed(0, 0, &mut steps).unwrap();
    // The integrator stops at t_k + d and restarts there.
    let i = steps
        .0
        .iter()
        .position(|(_, stop)| stop.to_bits() == t_switch.to_bits())
        .expect("a step ends at exactly t_k + d");
    let (before, _) = &steps.0[i];
    let (after, _) = &steps.0[i + 1];
    assert_eq!(
        after.t0.to_bits(),
        t_switch.to_bits(),
        "the next step starts there"
    );
    // The state is continuous; its rate jumps by exactly the input's change:
    // f(x, ff + new) - f(x, ff + old) at x(t_k + d).
    let x = after.eval(t_switch);
    assert!((before.eval(t_switch) - x).norm() < 1e-12);
    let ff = plant.drive.feedforward(t_switch);
    let model = &plant.sim.model;
    let mode = plant.state.mode;
    let expected = model.vector_field(mode, &x, &(ff + SVector::from(new)))
        - model.vector_field(mode, &x, &(ff + old));
    let jump = after.eval_rate(t_switch) - before.eval_rate(t_switch);
    assert!(
        expected.norm() > 1.0,
        "the test's input change moves the plant"
    );
    assert!(
        (jump - expected).norm() <= 1e-6 * expected.norm(),
        "{jump} vs {expected}"
    );
    // Nothing else splits the step: every other stop is t_{k+1} or an event.
    let t_end = bundle.tick_time(k + 1);
    assert_eq!(steps.0.last().map(|s| s.1), Some(t_end));
    assert_eq!(s.command_tick, k);
    assert_eq!(s.feedback_applied, new);
    assert_eq!(
        s.u_applied[0].to_bits(),
        (plant.drive.feedforward(bundle.tick_time(k))[0] + old[0]).to_bits(),
        "u_applied is the input at the tick's start"
    );
}

#[test]
fn stale_and_lost_commands_hold_the_command_in_force() {
    let (setup, bundle) = plank_block();
    let x0 = setup.initial_state(1.0, &Case::Case3.direction());
    let mut plant =
        Plant::new(setup.model.clone(), SimOptions::default(), bundle, x0).keep_timing_log();
    let h = bundle.period();
    // Command 0 on time, command 1 very late (after command 2), command 3 lost.
    plant.deliver(&command(0, [1.0, 0.0, 0.0]), 0.0).unwrap();
    let s1 = plant.step_on_bus(0, 0).unwrap();
    assert_eq!(s1.command_tick, 0);
    plant
        .deliver(&command(1, [2.0, 0.0, 0.0]), 2.5 * h)
        .unwrap();
    let s2 = plant.step_on_bus(0, 0).unwrap();
    assert_eq!(
        s2.command_tick, 0,
        "command 1 is still on its way: 0 is held"
    );
    plant
        .deliver(&command(2, [3.0, 0.0, 0.0]), 0.2 * h)
        .unwrap();
    let s3 = plant.step_on_bus(0, 0).unwrap();
    assert_eq!(s3.command_tick, 2);
    let s4 = plant.step_on_bus(0, 0).unwrap(); // command 1 comes due now: stale
    assert_eq!(s4.command_tick, 2);
    assert_eq!(plant.stale(), 1);
    assert_eq!(plant.held, 2, "ticks 1 and 3 brought nothing new");
    let log = plant.timing_log().unwrap();
    let st: Vec<Status> = log.iter().map(|r| r.status).collect();
    assert_eq!(
        st,
        [
            Status::Applied,
            Status::Stale,
            Status::Applied,
            Status::Lost
        ]
    );
}

#[test]
fn saturation_is_never_exceeded_and_every_clipped_tick_is_flagged() {
    let (setup, bundle) = plank_block();
    let x0 = setup.initial_state(1.0, &Case::Case3.direction());
    // The nominal feedforward's own peaks, and limits 5 % above them: only
    // the feedback is clipped.
    let peak = (0..=bundle.ticks() as u64).fold(SVector::<f64, 3>::zeros(), |p, k| {
        p.zip_map(
            &bundle.mu(bundle.nominal_segment(bundle.tick_time(k)), k),
            |a, b| a.max(b.abs()),
        )
    });
    let limit = peak * 1.05 + SVector::from_element(1e-3);
    let actuation = Actuation {
        limit: Some(limit),
        ..Actuation::default()
    };
    let mut plant = Plant::with(
        setup.model.clone(),
        SimOptions::default(),
        bundle,
        x0,
        actuation,
    );
    let (mut flagged, mut stopped) = (0, 0);
    while !plant.finished() {
        let k = plant.tick();
        // Feedback sweeping through +-1.5 u_max: inputs inside, just beyond
        // and far beyond the limits.
        let fb: [f64; 3] =
            std::array::from_fn(|j| 1.5 * limit[j] * (k as f64 * 0.01 + j as f64).sin());
        plant.deliver(&command(k, fb), 0.0).unwrap();
        let s = match plant.step_on_bus(0, 0) {
            Ok(s) => s,
            Err(_) => {
                // The last tick (the block slid off): counted, no sample to flag.
                stopped = 1;
                break;
            }
        };
        assert!(
            s.u_applied.iter().zip(&limit).all(|(u, m)| u.abs() <= *m),
            "tick {k}: {:?} beyond {limit}",
            s.u_applied
        );
        flagged += u64::from(s.flags & flags::SATURATED != 0);
    }
    assert!(flagged > 100, "the limits were active ({flagged} ticks)");
    assert!(plant.saturated - flagged <= stopped);
}

#[test]
fn the_classic_drive_switches_the_feedforward_at_the_nominal_tau_whatever_the_mode() {
    let (setup, bundle) = crate::fixtures::plank_block_off_grid();
    let tau = bundle.events()[0].tau;
    let k = ((tau - bundle.tick_time(0)) * bundle.rate_hz()).floor() as u64;
    assert!(
        bundle.tick_time(k) < tau && tau < bundle.tick_time(k + 1),
        "tau inside tick {k}"
    );
    // case3, eps = 1: the first impact comes at 1.05 s, after tau = 1 s.
    let x0 = setup.initial_state(1.0, &Case::Case3.direction());
    let run = |controller| {
        let actuation = Actuation {
            controller,
            ..Actuation::default()
        };
        let mut plant = Plant::with(
            setup.model.clone(),
            SimOptions::default(),
            bundle,
            x0,
            actuation,
        );
        let mut steps = Steps::default();
        while plant.tick() <= k {
            plant.step_on_bus_observed(0, 0, &mut steps).unwrap();
        }
        assert_eq!(
            plant.state().mode,
            refspread::hybrid::Mode::FREE,
            "no impact yet"
        );
        (plant, steps)
    };
    let (plant, steps) = run(ControllerKind::Classic);
    let i = steps
        .0
        .iter()
        .position(|(_, stop)| *stop == tau)
        .expect("the integrator stops at tau");
    let (before, _) = &steps.0[i];
    let (after, _) = &steps.0[i + 1];
    let x = after.eval(tau);
    let (ante, post) = (
        bundle.nominal_segment(tau - 1e-9),
        bundle.nominal_segment(tau),
    );
    assert_ne!(ante, post);
    let model = &plant.sim.model;
    let free = refspread::hybrid::Mode::FREE;
    let f = |seg| model.vector_field(free, &x, &bundle.feedforward(seg, tau));
    let expected = f(post) - f(ante);
    let jump = after.eval_rate(tau) - before.eval_rate(tau);
    assert!(expected.norm() > 1.0, "mu jumps at tau");
    assert!(
        (jump - expected).norm() <= 1e-6 * expected.norm(),
        "{jump} vs {expected}"
    );
    // RS keeps the ante-event feedforward until the plant's own impact.
    let (_, rs_steps) = run(ControllerKind::Rs);
    assert!(rs_steps.0.iter().all(|(_, stop)| *stop != tau));
}
