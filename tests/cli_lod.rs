//! End to end: `crowd lod` on a small procedural character, as a user runs it.

mod common;

use common::{crowd, crowd_json};
use serde_json::Value;

/// `crowd lod --procedural humanoid --json` with the schedule named, parsed.
fn lod_json(schedule: &str) -> Value {
    crowd_json(&[
        "lod",
        "--procedural",
        "humanoid",
        "--detail",
        "800",
        "--samples",
        "2000",
        "--no-cache",
        "--json",
        "--schedule",
        schedule,
    ])
}

#[test]
fn both_schedules_build_a_curve() {
    for schedule in ["greedy", "passes"] {
        let j = lod_json(schedule);
        assert_eq!(j["schedule"], schedule, "{j}");
        let levels = j["levels"].as_array().unwrap();
        assert_eq!(levels.len(), 6);
        let tris: Vec<u64> = levels
            .iter()
            .map(|l| l["triangles"].as_u64().unwrap())
            .collect();
        assert!(
            tris.windows(2).all(|w| w[1] <= w[0]),
            "{schedule}: {tris:?}"
        );
        assert!(tris[5] < tris[0], "{schedule}: {tris:?}");
        for l in levels {
            let (bound, measured) = (
                l["bound"].as_f64().unwrap(),
                l["measured"].as_f64().unwrap(),
            );
            assert!(measured <= bound + 1e-6, "{schedule}: {l}");
        }
    }
}

#[test]
fn an_unknown_schedule_is_an_error() {
    let out = crowd(&["lod", "--procedural", "humanoid", "--schedule", "heap"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("greedy or passes"), "{err}");
}
