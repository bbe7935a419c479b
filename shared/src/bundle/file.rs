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

/// The checksum trailer's magic: a Bundle file is the rkyv archive followed
/// by these 8 bytes and the archive's [`content_hash`] (u64, little endian),
/// so a truncated or corrupted file is refused before anything reads it
/// (rkyv's own validation accepts most flipped bytes inside numbers).
pub const TRAILER_MAGIC: [u8; 8] = *b"RSBNDCK1";
/// Bytes of the trailer.
pub const TRAILER_LEN: usize = 16;

/// Split `bytes` into the archive and check its trailer; returns the archive
/// and its hash, or why the bytes are refused.
pub fn check_trailer(bytes: &[u8]) -> Result<(&[u8], u64), String> {
    let Some(split) = bytes.len().checked_sub(TRAILER_LEN) else {
        return Err(format!(
            "{} bytes: too short for a Bundle (truncated?)",
            bytes.len()
        ));
    };
    let (archive, trailer) = bytes.split_at(split);
    if trailer[..8] != TRAILER_MAGIC {
        return Err(
            "no checksum trailer at the end: the file is truncated, or was written by an older build"
                .into(),
        );
    }
    let stored = u64::from_le_bytes(trailer[8..].try_into().expect("8 bytes"));
    let computed = content_hash(archive);
    if stored != computed {
        return Err(format!(
            "checksum mismatch (stored {stored:016x}, computed {computed:016x}): the file is corrupted"
        ));
    }
    Ok((archive, computed))
}

impl Bundle {
    /// Archive to bytes, followed by the checksum trailer ([`TRAILER_MAGIC`]).
    pub fn to_bytes(&self) -> rkyv::util::AlignedVec {
        let mut v =
            rkyv::to_bytes::<rkyv::rancor::Error>(self).expect("a Bundle always serializes");
        let hash = content_hash(&v);
        v.extend_from_slice(&TRAILER_MAGIC);
        v.extend_from_slice(&hash.to_le_bytes());
        v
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
