//! Where the shared real characters live: `$CROWD_ASSETS`, else `../shared/fixtures` beside the
//! workspace. Tests that need them skip loudly when they are missing, and fail under CI.

use std::path::PathBuf;

/// The fixtures folder, when it exists.
pub fn fixtures_dir() -> Option<PathBuf> {
    if let Some(dir) = std::env::var_os("CROWD_ASSETS") {
        let dir = PathBuf::from(dir);
        return dir.is_dir().then_some(dir);
    }
    let workspace = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let candidates = [
        workspace.join("../shared/fixtures"),
        PathBuf::from("../shared/fixtures"),
    ];
    candidates.into_iter().find(|d| d.is_dir())
}

/// The path of fixture `name` (e.g. `"CesiumMan.glb"` or `"bad/..."`) for a test. When the folder or
/// the file is missing it prints why and returns `None` so the test can pass, except when `CI` is set,
/// where it panics: CI must never skip the real-asset tests.
pub fn fixture_for_test(name: &str) -> Option<PathBuf> {
    let found = fixtures_dir().map(|d| d.join(name)).filter(|p| p.exists());
    if found.is_none() {
        let msg = format!(
            "fixture {name} not found (set CROWD_ASSETS or place the shared fixtures at ../shared/fixtures)"
        );
        if std::env::var_os("CI").is_some() {
            panic!("{msg}; CI is set, so this is a failure");
        }
        eprintln!("SKIPPED: {msg}");
    }
    found
}
