//! End to end: `crowd inspect` on real files, as a user runs it.

mod common;

use std::path::Path;

use common::{crowd, crowd_json};
use crowd_core::assets::fixture_for_test;
use serde_json::Value;

/// Runs `crowd inspect PATH --json`, expecting success, and parses the one JSON object.
fn inspect_json(path: &Path) -> Value {
    crowd_json(&["inspect", path.to_str().unwrap(), "--json"])
}

fn has_key_fields(j: &Value) {
    for key in [
        "vertices",
        "source_vertices",
        "triangles",
        "joints",
        "max_influences",
        "clips",
        "bounds",
        "warnings",
        "materials",
        "seam_groups",
        "flat_shaded",
    ] {
        assert!(j.get(key).is_some(), "missing {key} in {j}");
    }
    assert_eq!(j["bounds"]["min"].as_array().unwrap().len(), 3);
    assert_eq!(j["bounds"]["max"].as_array().unwrap().len(), 3);
}

#[test]
fn unnormalized_cesium_man_reports_210_renormalized_vertices() {
    let Some(path) = fixture_for_test("bad/CesiumMan.old-unnormalized-weights.glb") else {
        return;
    };
    let j = inspect_json(&path);
    has_key_fields(&j);
    let warnings: Vec<&str> = j["warnings"]
        .as_array()
        .unwrap()
        .iter()
        .map(|w| w.as_str().unwrap())
        .collect();
    assert!(
        warnings
            .iter()
            .any(|w| w.contains("renormalized") && w.contains("210")),
        "{warnings:?}"
    );
    assert_eq!(j["triangles"], 4672);
    assert_eq!(j["source_vertices"], 3273);
    assert_eq!(j["joints"], 19);
    assert_eq!(j["max_influences"], 4);
}

#[test]
fn fox_json_and_text() {
    let Some(path) = fixture_for_test("Fox.glb") else {
        return;
    };
    let j = inspect_json(&path);
    has_key_fields(&j);
    assert_eq!(j["vertices"], 1728);
    assert_eq!(j["source_vertices"], 1728);
    assert_eq!(j["triangles"], 576);
    assert_eq!(j["joints"], 24);
    assert_eq!(j["seam_groups"], 290);
    assert_eq!(j["flat_shaded"], true);
    let clips = j["clips"].as_array().unwrap();
    let names: Vec<&str> = clips.iter().map(|c| c["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["Survey", "Walk", "Run"]);
    let survey = &clips[0];
    assert!((survey["duration_s"].as_f64().unwrap() - 3.417).abs() < 2e-3);
    assert!(survey["keys"].as_u64().unwrap() > 1);
    let height = j["bounds"]["max"][1].as_f64().unwrap() - j["bounds"]["min"][1].as_f64().unwrap();
    assert!((height - 79.0).abs() < 2.0, "{height}");
    // Without --json: the same facts for a person.
    let out = crowd(&["inspect", path.to_str().unwrap()]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("576 triangles") && text.contains("24 joints") && text.contains("Survey"),
        "{text}"
    );
}

#[test]
fn obj_static_character() {
    let Some(path) = fixture_for_test("spot.obj") else {
        return;
    };
    let j = inspect_json(&path);
    has_key_fields(&j);
    assert_eq!(j["triangles"], 5856);
    assert_eq!(j["joints"], 1);
    assert_eq!(j["max_influences"], 1);
    assert_eq!(j["clips"].as_array().unwrap().len(), 0);
    assert_eq!(j["materials"][0]["texture"]["width"], 1024);
}

#[test]
fn bad_paths_fail_with_the_file_named() {
    let out = crowd(&["inspect", "no/such/file.glb", "--json"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("no/such/file.glb"), "{err}");
    assert!(out.stdout.is_empty());
    let out = crowd(&["inspect"]);
    assert!(!out.status.success());
}

#[test]
fn procedural_humanoid() {
    let out = crowd(&[
        "inspect",
        "--procedural",
        "humanoid",
        "--detail",
        "5000",
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let j: Value = serde_json::from_slice(&out.stdout).unwrap();
    has_key_fields(&j);
    let tris = j["triangles"].as_f64().unwrap();
    assert!((tris - 5000.0).abs() <= 0.2 * 5000.0, "{tris} triangles");
    assert!(j["joints"].as_u64().unwrap() >= 20);
    assert!(j["clips"].as_array().unwrap().len() >= 3);
    assert!(j["max_influences"].as_u64().unwrap() <= 4);
    let out = crowd(&["inspect", "--procedural", "dragon"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("dragon"));
}
