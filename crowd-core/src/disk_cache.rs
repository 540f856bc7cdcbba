//! What the on-disk caches (`lod::cache`, `anim::cache`) share: the folder, the outcome, the
//! checksum, and the read-or-build-then-store step (a file that is unusable is rebuilt with a
//! warning; a store goes through a temporary file and a rename, so a reader never sees half a file).

use crate::error::Result;
use std::path::{Path, PathBuf};

/// The cache folder: `$CROWD_CACHE`, else `$XDG_CACHE_HOME/crowd`, else `~/.cache/crowd`.
pub fn cache_dir() -> Option<PathBuf> {
    if let Some(d) = std::env::var_os("CROWD_CACHE") {
        return Some(PathBuf::from(d));
    }
    if let Some(d) = std::env::var_os("XDG_CACHE_HOME") {
        return Some(PathBuf::from(d).join("crowd"));
    }
    std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache").join("crowd"))
}

/// What a cache did.
#[derive(Clone, Debug, PartialEq)]
pub enum CacheOutcome {
    /// Loaded from the cache.
    Hit(PathBuf),
    /// Built and stored.
    Built(PathBuf),
    /// Built; the cache could not be used (the warning says why: an unreadable or corrupt file, a
    /// folder that cannot be written).
    Warned(String),
    /// Built; no cache folder.
    NoCache,
}

/// FNV-1a, 64 bits, from a chosen basis: the caches' keys and checksums (stable across Rust
/// releases, unlike the standard library's hasher).
pub(crate) struct Fnv(pub(crate) u64);

impl Fnv {
    /// The standard FNV-1a offset basis.
    pub(crate) const BASIS: u64 = 0xcbf2_9ce4_8422_2325;

    pub(crate) fn bytes(&mut self, b: &[u8]) {
        for &x in b {
            self.0 ^= x as u64;
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }

    pub(crate) fn u32s(&mut self, v: impl IntoIterator<Item = u32>) {
        for x in v {
            self.bytes(&x.to_le_bytes());
        }
    }

    /// FNV-1a of `b` from the standard basis.
    pub(crate) fn of(b: &[u8]) -> u64 {
        let mut h = Fnv(Fnv::BASIS);
        h.bytes(b);
        h.0
    }
}

/// Loads `path` through `decode`, or (when it is missing or `decode` refuses it) calls `build`
/// and stores `encode` of the result there. `what` names the cache in warnings ("LOD", "bake"),
/// `context` the object. Returns the value, what `build` gave besides it (`None` on a hit), and the
/// outcome.
pub(crate) fn load_or_build<T, X>(
    path: &Path,
    what: &str,
    context: &str,
    decode: impl FnOnce(&[u8]) -> std::result::Result<T, String>,
    build: impl FnOnce() -> Result<(T, X)>,
    encode: impl FnOnce(&T) -> Vec<u8>,
) -> Result<(T, Option<X>, CacheOutcome)> {
    let mut warning = None;
    if path.exists() {
        match std::fs::read(path)
            .map_err(|e| e.to_string())
            .and_then(|b| decode(&b))
        {
            Ok(v) => return Ok((v, None, CacheOutcome::Hit(path.to_path_buf()))),
            Err(e) => {
                warning = Some(format!(
                    "{context}: {what} cache file {} is unusable ({e}); rebuilt",
                    path.display()
                ))
            }
        }
    }
    let (value, extra) = build()?;
    let saved = path
        .parent()
        .map_or(Ok(()), std::fs::create_dir_all)
        .and_then(|_| {
            let tmp = path.with_extension(format!("tmp{}", std::process::id()));
            std::fs::write(&tmp, encode(&value))?;
            std::fs::rename(&tmp, path)
        });
    let outcome = match (saved, warning) {
        (Ok(()), None) => CacheOutcome::Built(path.to_path_buf()),
        (Ok(()), Some(w)) => CacheOutcome::Warned(w),
        (Err(e), w) => CacheOutcome::Warned(format!(
            "{}{context}: cannot write {what} cache {}: {e}",
            w.map(|w| w + "; ").unwrap_or_default(),
            path.display()
        )),
    };
    Ok((value, Some(extra), outcome))
}
