//! The design and the certificate for a scenario's [`Setup`].

use super::{Candidate, Certificate, DesignError, GainTable, JUMP_BOUND, TableError, Weights};
use crate::reference::SegmentKey;
use crate::system::{Setup, System};

/// The scenario's [`super::design_hash`].
pub fn setup_hash<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
    setup: &Setup<Y, NQ, NX, NC, NU>,
) -> u64
where
    Y: System<NQ, NX, NC, NU>,
{
    super::design_hash(&Y::canonical_json(&setup.scenario))
}

/// The measurable segments with feedback and their parts of `[t0, tf]`.
pub fn needed_segments<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
    setup: &Setup<Y, NQ, NX, NC, NU>,
) -> [(SegmentKey, f64, f64); 2]
where
    Y: System<NQ, NX, NC, NU>,
{
    let (r, j) = (&setup.reference, &setup.jump_gains);
    [
        (
            SegmentKey {
                macro_index: 0,
                mode: j.before,
            },
            r.t0,
            j.tau,
        ),
        (
            SegmentKey {
                macro_index: 1,
                mode: j.after,
            },
            j.tau,
            r.tf,
        ),
    ]
}

/// Design the gains of `setup` with `weights` ([`super::design`]) for
/// continuous control (`rate_hz = None`) or a controller sampling at `rate_hz`.
pub fn design_table<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
    setup: &Setup<Y, NQ, NX, NC, NU>,
    name: &str,
    weights: &Weights<NX, NU>,
    rate_hz: Option<f64>,
) -> Result<GainTable<NX, NU>, DesignError>
where
    Y: System<NQ, NX, NC, NU>,
{
    let segments = super::design(
        &setup.model,
        &setup.reference,
        &setup.jump_gains,
        &setup.gains,
        weights,
        rate_hz,
    )?;
    Ok(GainTable {
        scenario: name.to_owned(),
        system: Y::ID.name().to_owned(),
        hash: setup_hash(setup),
        weights: weights.clone(),
        jump_bound: JUMP_BOUND.to_owned(),
        rate_hz,
        segments,
    })
}

/// Refuse `table` unless it belongs to `setup`'s scenario and covers `[t0, tf]`.
pub fn check_table<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
    setup: &Setup<Y, NQ, NX, NC, NU>,
    name: &str,
    table: &GainTable<NX, NU>,
) -> Result<(), TableError>
where
    Y: System<NQ, NX, NC, NU>,
{
    table.check(
        name,
        setup_hash(setup),
        &needed_segments(setup),
        setup.jump_gains.guards,
    )
}

/// Certify a designed `table` (with its `P`) or, without one, the scenario's
/// hand gains (with the frozen-time Lyapunov `P` of the default `Q`).
pub fn certify_setup<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
    setup: &Setup<Y, NQ, NX, NC, NU>,
    table: Option<&GainTable<NX, NU>>,
) -> Certificate
where
    Y: System<NQ, NX, NC, NU>,
{
    let q = Weights::defaults(&setup.reference).q_matrix();
    let (m, r, j) = (&setup.model, &setup.reference, &setup.jump_gains);
    match table {
        Some(t) => super::certify(m, r, j, t, Candidate::Table(t)),
        None => super::certify(m, r, j, &setup.gains, Candidate::Frozen(&q)),
    }
}
