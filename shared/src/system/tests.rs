use super::*;
use crate::hybrid::Mode;

#[test]
fn every_system_is_found_by_its_name_with_its_sizes() {
    for id in SystemId::ALL {
        assert_eq!(SystemId::from_name(id.name()), Some(id));
    }
    assert_eq!(SystemId::from_name("ground"), None);
    assert_eq!(
        SystemId::PlankBlock.sizes(),
        Sizes {
            nq: 4,
            nx: 8,
            nc: 2,
            nu: 3
        }
    );
    assert_eq!(
        SystemId::Tripod.sizes(),
        Sizes {
            nq: 7,
            nx: 14,
            nc: 3,
            nu: 6
        }
    );
}

/// What a launcher does once at start-up: from a scenario to code generic
/// in the system. Here: the system's name, its completed mode and the
/// number of sequence gains.
struct Describe;
impl SetupVisitor for Describe {
    type Output = (&'static str, Mode, usize, usize);
    fn visit<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
        self,
        setup: Setup<Y, NQ, NX, NC, NU>,
    ) -> Self::Output
    where
        Y: System<NQ, NX, NC, NU>,
    {
        (
            Y::ID.name(),
            setup.reference.events[0].after,
            setup.jump_gains.sequences.len(),
            Y::perturbation(&setup.scenario).0.len(),
        )
    }
}

#[test]
fn prepare_dispatches_on_the_scenarios_system() {
    let pb = SystemScenario::load("thesis").unwrap();
    assert_eq!(
        prepare(&pb, Describe).unwrap(),
        ("plank-block", Mode(0b11), 2, 8)
    );
    let tripod = SystemScenario::load("tripod").unwrap();
    assert_eq!(
        prepare(&tripod, Describe).unwrap(),
        ("tripod", Mode(0b111), 6, 14)
    );
    // The floor variant is a plank-block scenario without gains: refused.
    let ground = SystemScenario::load("ground").unwrap();
    assert!(matches!(
        prepare(&ground, Describe),
        Err(SetupError::WrongModel(_))
    ));
}
