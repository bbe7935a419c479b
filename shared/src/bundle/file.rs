//! Writing, naming and hashing Bundle files.

use super::{BUNDLE_SCHEMA, Bundle, BundleError};
use std::io::Read;
use std::path::Path;
use xxhash_rust::xxh3::Xxh3;

/// `bundle-<scenario hash>-s<schema>.rkyv`: the file name carries the
/// scenario's and the schema's identity.
pub fn bundle_file_name(scenario_hash: u64) -> String {
    format!("bundle-{scenario_hash:016x}-s{BUNDLE_SCHEMA}.rkyv")
}

/// XXH3-64 of the archived bytes, the Bundle's identity in the handshake.
pub fn content_hash(bytes: &[u8]) -> u64 {
    xxhash_rust::xxh3::xxh3_64(bytes)
}

/// The checksum trailer's magic: a Bundle file is the rkyv archive followed
/// by these 8 bytes and the archive's [`content_hash`] (u64, little endian),
/// so a truncated or corrupted file is refused before anything reads it
/// (rkyv's own validation accepts most flipped bytes inside numbers).
pub const TRAILER_MAGIC: [u8; 8] = *b"RSBNDCK2";
/// Bytes of the trailer.
pub const TRAILER_LEN: usize = 16;

/// The archive's length in a file of `len` bytes, or why it cannot hold one.
fn archive_len(len: usize) -> Result<usize, String> {
    len.checked_sub(TRAILER_LEN)
        .ok_or_else(|| format!("{len} bytes: too short for a Bundle (truncated?)"))
}

/// Compare the trailer with the hash computed over the archive.
fn check(trailer: &[u8], computed: u64) -> Result<u64, String> {
    if trailer[..8] != TRAILER_MAGIC {
        return Err(
            "no checksum trailer at the end: the file is truncated, or was written by an older build"
                .into(),
        );
    }
    let stored = u64::from_le_bytes(trailer[8..].try_into().expect("8 bytes"));
    if stored != computed {
        return Err(format!(
            "checksum mismatch (stored {stored:016x}, computed {computed:016x}): the file is corrupted"
        ));
    }
    Ok(computed)
}

/// Split `bytes` into the archive and check its trailer; returns the archive
/// and its hash, or why the bytes are refused.
pub fn check_trailer(bytes: &[u8]) -> Result<(&[u8], u64), String> {
    let (archive, trailer) = bytes.split_at(archive_len(bytes.len())?);
    Ok((archive, check(trailer, content_hash(archive))?))
}

/// [`check_trailer`] of a file of `len` bytes, read through a 1 MiB buffer
/// instead of the process's mapping: verifying a Bundle must not make every
/// page of it resident in every process (see `LoadedBundle::release_pages`).
pub(crate) fn check_file_trailer(mut file: &std::fs::File, len: usize) -> Result<u64, String> {
    let archive = archive_len(len)?;
    let io = |e: std::io::Error| format!("cannot read it: {e}");
    let mut hasher = Xxh3::new();
    let mut buf = vec![0u8; 1 << 20];
    let mut left = archive;
    while left > 0 {
        let chunk = &mut buf[..left.min(1 << 20)];
        file.read_exact(chunk).map_err(io)?;
        hasher.update(chunk);
        left -= chunk.len();
    }
    let mut trailer = [0u8; TRAILER_LEN];
    file.read_exact(&mut trailer).map_err(io)?;
    check(&trailer, hasher.digest())
}

impl Bundle {
    /// Archive to bytes, followed by the checksum trailer ([`TRAILER_MAGIC`]).
    pub fn to_bytes(&self) -> rkyv::util::AlignedVec {
        let room = rkyv::util::AlignedVec::with_capacity(self.size_hint() + TRAILER_LEN);
        let mut v = rkyv::api::high::to_bytes_in::<_, rkyv::rancor::Error>(self, room)
            .expect("a Bundle always serializes");
        let hash = content_hash(&v);
        v.extend_from_slice(&TRAILER_MAGIC);
        v.extend_from_slice(&hash.to_le_bytes());
        v
    }

    /// At least the archive's size, so that it is written without
    /// reallocating and copying it: the per-tick tables' numbers, plus room
    /// for everything else (jump gains, headers, the scenario: kilobytes).
    pub(super) fn size_hint(&self) -> usize {
        let tables: usize = self
            .segments
            .iter()
            .map(|s| s.ticks.len() + s.ff.len())
            .sum::<usize>()
            + self.local.ticks.len();
        8 * tables + self.scenario_json.len() + (64 << 10)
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
