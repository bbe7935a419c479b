//! Writing, naming and hashing Bundle files.

use super::{BUNDLE_SCHEMA, Bundle, BundleError};
use std::path::Path;

/// `bundle-<scenario hash>-s<schema>.rkyv`: the file name carries the
/// scenario's and the schema's identity.
pub fn bundle_file_name(scenario_hash: u64) -> String {
    format!("bundle-{scenario_hash:016x}-s{BUNDLE_SCHEMA}.rkyv")
}

/// FNV-1a 64 of the archived bytes, the Bundle's identity in the handshake.
pub fn content_hash(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| {
        (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

impl Bundle {
    /// Archive to bytes.
    pub fn to_bytes(&self) -> rkyv::util::AlignedVec {
        rkyv::to_bytes::<rkyv::rancor::Error>(self).expect("a Bundle always serializes")
    }

    /// Write atomically (temporary file, then rename), so readers never see a partial file.
    pub fn write(&self, path: &Path) -> Result<(), BundleError> {
        let io = |source| BundleError::Io {
            path: path.display().to_string(),
            source,
        };
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(io)?;
        }
        let tmp = path.with_extension(format!("tmp{}", std::process::id()));
        std::fs::write(&tmp, self.to_bytes()).map_err(io)?;
        std::fs::rename(&tmp, path).map_err(io)
    }
}
