//! The payload sizes of a scenario's pipeline, taken from its Bundle: the
//! raw ring sends exactly the `StateSample<NX, NU>` / `Command<NX, NU>` the
//! scenario's system sends, so its floor is that system's floor.

use crate::error::CliError;
use refspread::bundle::{BundleError, LoadedBundle};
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

/// Run `f` with the payload types of the system whose Bundle is at `path`
/// (its header's state and input lengths). The systems with a Bundle today,
/// the plank-block and its floor variant, are (8, 3); a system with other
/// sizes gets its arm here (or this match moves into the registry of
/// systems).
pub fn with_payload_of<F: WithPayload>(path: &Path, f: F) -> Result<F::Output, CliError> {
    let (nx, nu) = match LoadedBundle::<8, 3>::open(path) {
        Ok(_) => (8, 3),
        Err(BundleError::Dimensions { nx, nu, .. }) => (nx, nu),
        Err(e) => return Err(CliError::bad(e.to_string())),
    };
    match (nx, nu) {
        (8, 3) => f.run::<8, 3>(),
        _ => Err(CliError::bad(format!(
            "{}: no system with state length {nx} and input length {nu} is known to `latency`",
            path.display()
        ))),
    }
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

    /// The thesis's Bundle with its header's state and input lengths replaced.
    fn bundle_with(nx: u32, nu: u32, name: &str) -> std::path::PathBuf {
        let setup = PlankBlockSetup::new(&Scenario::load("thesis").unwrap()).unwrap();
        let mut b = setup.bundle();
        (b.nx, b.nu) = (nx, nu);
        let dir = std::env::temp_dir().join(format!("latency-payload-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(name);
        b.write(&path).unwrap();
        path
    }

    #[test]
    fn the_payload_sizes_are_the_bundle_headers() {
        let thesis = bundle_with(8, 3, "thesis.rkyv");
        let p = payload_of(&thesis).unwrap();
        assert_eq!((p.state_len, p.input_len), (8, 3));
        // Every f64 of the state and the input is carried, in both messages.
        assert!(p.sample_bytes >= 8 * 8 + 3 * 8, "{p:?}");
        assert!(p.command_bytes >= 8 * 8 + 3 * 8, "{p:?}");
        // A header naming sizes no system has is refused with those sizes,
        // not read as the plank-block's.
        let other = bundle_with(14, 6, "other.rkyv");
        let e = payload_of(&other).unwrap_err().to_string();
        assert!(e.contains("state length 14 and input length 6"), "{e}");
        std::fs::remove_dir_all(thesis.parent().unwrap()).unwrap();
    }
}
