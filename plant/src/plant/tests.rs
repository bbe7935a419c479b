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

/// A plank-block plant at `x0` with `actuation` and the default simulator.
fn plant_with<'b>(
    setup: &refspread::study::PlankBlockSetup,
    bundle: &'b refspread::bundle::LoadedBundle<8, 3>,
    x0: SVector<f64, 8>,
    actuation: Actuation<3>,
) -> Plant<'b, refspread::model::PlankBlock, 4, 8, 2, 3> {
    Plant::with(
        setup.model.clone(),
        SimOptions::default(),
        bundle,
        x0,
        actuation,
    )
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
    let mut plant = plant_with(setup, bundle, x0, actuation);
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
        let mut plant = plant_with(setup, bundle, x0, actuation);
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

/// One plant fed command k at `t_k + d` with a given feedback, told of each
/// next command ahead ([`Plant::forecast`]) or not: its samples and its
/// integrator's work.
fn delayed_run(
    forecast: bool,
    d: f64,
    limit: Option<SVector<f64, 3>>,
) -> (Vec<StateSample<8, 3>>, refspread::sim::dopri::Stats) {
    let (setup, bundle) = plank_block();
    let x0 = setup.initial_state(1.0, &Case::Case3.direction());
    let actuation = Actuation {
        limit,
        ..Actuation::default()
    };
    let mut plant = plant_with(setup, bundle, x0, actuation);
    let mut samples = vec![plant.initial_sample()];
    while !plant.finished() {
        let k = plant.tick();
        let fb: [f64; 3] = std::array::from_fn(|j| 0.5 * (k as f64 * 0.013 + j as f64).sin());
        // Every fifth command is lost.
        let lost = |k: u64| k % 5 == 2;
        if !lost(k) {
            plant.deliver(&command(k, fb), d).unwrap();
        }
        if forecast {
            plant.forecast(k + 1, (!lost(k + 1)).then_some(d));
        }
        match plant.step_on_bus(0, 0) {
            Ok(s) => samples.push(s),
            Err(_) => break,
        }
    }
    (samples, plant.integrator_stats())
}

#[test]
fn a_forecast_delay_integrates_through_the_tick_ends_with_the_same_samples_and_one_step_per_tick() {
    let (_, bundle) = plank_block();
    // Inside the step after the sample's, and inside the one after that.
    for d in [0.37 * bundle.period(), 1.37 * bundle.period()] {
        forecast_against_stopping(d);
    }
}

fn forecast_against_stopping(d: f64) {
    let (_, bundle) = plank_block();
    // Limits just above the feedforward's own peaks, which the feedback
    // crosses now and then: saturated ticks on both sides.
    let peak = crate::feedforward_peak(bundle);
    let limit = Some(SVector::from_fn(|j, _| peak[j].0 + 0.2));
    let (stop, stop_work) = delayed_run(false, d, limit);
    let (pass, pass_work) = delayed_run(true, d, limit);
    assert_eq!(stop.len(), pass.len(), "both runs end at the same tick");
    assert!(
        stop.len() as f64 > 1.2 * bundle.events()[0].tau * bundle.rate_hz(),
        "the runs go past the impacts ({} ticks)",
        stop.len()
    );
    let mut events = 0;
    let mut saturated = 0;
    for (a, b) in stop.iter().zip(&pass) {
        let k = a.tick;
        assert_eq!(b.tick, k);
        assert_eq!(
            b.t.to_bits(),
            a.t.to_bits(),
            "tick {k}: the sample is at t_k"
        );
        assert_eq!(b.mode, a.mode, "tick {k}");
        assert_eq!(b.flags, a.flags, "tick {k}");
        assert_eq!(b.command_tick, a.command_tick, "tick {k}");
        assert_eq!(b.feedback_applied, a.feedback_applied, "tick {k}");
        assert_eq!(b.u_applied, a.u_applied, "tick {k}: the input at t_k");
        assert_eq!(
            (b.macro_index, b.micro_index, b.n_events),
            (a.macro_index, a.micro_index, a.n_events),
            "tick {k}"
        );
        for (ea, eb) in a.events.iter().zip(&b.events).take(a.n_events as usize) {
            assert_eq!((eb.guards, eb.mode_after), (ea.guards, ea.mode_after));
            // Located on two integrations to the tolerance (1.9e-9 s apart here).
            assert!((eb.t - ea.t).abs() < 1e-7, "tick {k}: {} vs {}", eb.t, ea.t);
        }
        events += a.n_events;
        saturated += u32::from(a.flags & flags::SATURATED != 0);
        // Two integrations to the tolerance: the trajectory, not the bits.
        let (xa, xb) = (SVector::<f64, 8>::from(a.x), SVector::<f64, 8>::from(b.x));
        assert!(
            (xa - xb).norm() <= 1e-7 * xa.norm().max(1.0),
            "tick {k}: |dx| = {:e}",
            (xa - xb).norm()
        );
    }
    assert!(
        events >= 2,
        "the run goes through the impacts ({events} events)"
    );
    assert!(saturated > 10, "the limits were active ({saturated} ticks)");
    // Stopping at every tick's end splits each step with a command coming
    // due in two; passing it does not.
    let ticks = (stop.len() - 1) as u64;
    assert!(
        stop_work.accepted >= ticks + ticks / 2,
        "{stop_work:?} over {ticks} ticks"
    );
    assert!(
        pass_work.accepted <= ticks + ticks / 10,
        "{pass_work:?} over {ticks} ticks"
    );
}
