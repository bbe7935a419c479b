//! The payload sizes of a scenario's pipeline, taken from its Bundle: the
//! raw ring sends exactly the `StateSample<NX, NU>` / `Command<NX, NU>` the
//! scenario's system sends, so its floor is that system's floor.

use crate::error::CliError;
use refspread::bundle::BundleFile;
use refspread::system::{System, SystemVisitor, dispatch};
use refspread::transport::system_of;
use refspread::wire::{Command, StateSample};
use std::path::Path;

/// The sizes of a system's per-tick messages.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Payload {
    /// State length NX (8 for the plank-block, (5.19)).
    pub state_len: usize,
    /// Input length NU (3 for the plank-block, (5.6)).
    pub input_len: usize,
    /// Bytes of one `StateSample<NX, NU>`.
    pub sample_bytes: usize,
    /// Bytes of one `Command<NX, NU>`.
    pub command_bytes: usize,
}

impl Payload {
    /// The payloads of `StateSample<NX, NU>` and `Command<NX, NU>`.
    pub fn of<const NX: usize, const NU: usize>() -> Self {
        Self {
            state_len: NX,
            input_len: NU,
            sample_bytes: std::mem::size_of::<StateSample<NX, NU>>(),
            command_bytes: std::mem::size_of::<Command<NX, NU>>(),
        }
    }
}

/// Code generic in the payload sizes, run by [`with_payload_of`].
pub trait WithPayload {
    /// What it returns.
    type Output;
    /// Run with `StateSample<NX, NU>` / `Command<NX, NU>`.
    fn run<const NX: usize, const NU: usize>(self) -> Result<Self::Output, CliError>;
}

/// Run `f` with the payload types of the system whose Bundle is at `path`:
/// the registered system its header names, with its sizes checked against
/// the registry's ([`system_of`], [`dispatch`]).
pub fn with_payload_of<F: WithPayload>(path: &Path, f: F) -> Result<F::Output, CliError> {
    struct Sized<F>(F);
    impl<F: WithPayload> SystemVisitor for Sized<F> {
        type Output = Result<F::Output, CliError>;
        fn visit<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
            self,
        ) -> Self::Output
        where
            Y: System<NQ, NX, NC, NU>,
        {
            self.0.run::<NX, NU>()
        }
    }
    let file = BundleFile::open(path).map_err(|e| CliError::bad(e.to_string()))?;
    dispatch(system_of(&file)?, Sized(f))
}

/// The payload sizes of the system whose Bundle is at `path`.
pub fn payload_of(path: &Path) -> Result<Payload, CliError> {
    struct Describe;
    impl WithPayload for Describe {
        type Output = Payload;
        fn run<const NX: usize, const NU: usize>(self) -> Result<Payload, CliError> {
            Ok(Payload::of::<NX, NU>())
        }
    }
    with_payload_of(path, Describe)
}

#[cfg(test)]
mod tests {
    use super::*;
    use refspread::scenario::Scenario;
    use refspread::study::PlankBlockSetup;

    /// The thesis's Bundle with its header's system and sizes replaced
    /// (the payload is read from the header alone).
    fn bundle_with(model: &str, (nx, nu, nc): (u32, u32, u32), name: &str) -> std::path::PathBuf {
        let setup = PlankBlockSetup::new(&Scenario::load("thesis").unwrap()).unwrap();
        let mut b = setup.bundle();
        (b.model, b.nx, b.nu, b.nc) = (model.to_owned(), nx, nu, nc);
        let dir = std::env::temp_dir().join(format!("latency-payload-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(name);
        b.write(&path).unwrap();
        path
    }

    #[test]
    fn the_payload_sizes_are_those_of_the_system_the_bundle_header_names() {
        let thesis = bundle_with("plank-block", (8, 3, 2), "thesis.rkyv");
        let p = payload_of(&thesis).unwrap();
        assert_eq!((p.state_len, p.input_len), (8, 3));
        // Every f64 of the state and the input is carried, in both messages.
        assert!(p.sample_bytes >= 8 * 8 + 3 * 8, "{p:?}");
        assert!(p.command_bytes >= 8 * 8 + 3 * 8, "{p:?}");
        // A tripod header gives the tripod's StateSample<14, 6>.
        let tripod = bundle_with("tripod", (14, 6, 3), "tripod.rkyv");
        let p = payload_of(&tripod).unwrap();
        assert_eq!((p.state_len, p.input_len), (14, 6));
        assert!(p.sample_bytes >= 14 * 8 + 6 * 8, "{p:?}");
        // A header whose sizes are not its system's is refused with both,
        // not read as either system's.
        let other = bundle_with("plank-block", (14, 6, 3), "other.rkyv");
        let e = payload_of(&other).unwrap_err().to_string();
        assert!(e.contains("nx=8 nu=3") && e.contains("nx=14 nu=6"), "{e}");
        std::fs::remove_dir_all(thesis.parent().unwrap()).unwrap();
    }
}
