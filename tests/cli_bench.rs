//! End to end: `crowd bench` times frames of a small default crowd and reports each figure's
//! spread, the frames under the limit and the cores it had; bad arguments are refused.

use serde_json::Value;
use std::process::{Command, Output};

fn bench(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_crowd"))
        .arg("bench")
        .args(args)
        .output()
        .expect("run crowd")
}

#[test]
fn bench_reports_spreads_of_every_figure() {
    for occlusion in ["on", "off"] {
        let out = bench(&[
            "--instances",
            "1500",
            "--frames",
            "5",
            "--warm-up-frames",
            "1",
            "--occlusion",
            occlusion,
            "--under-ms",
            "1000000",
            "--json",
        ]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let j: Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
        assert_eq!(j["frames"], 5);
        assert_eq!(j["instances"], 1500);
        // Every frame is under a limit of 1000 s.
        assert_eq!(j["frames_under"], 5, "{j}");
        assert!(j["cores_used"].as_f64().unwrap() > 0.0);
        for figure in ["without_raster", "cull", "skin", "raster", "total"] {
            let s = &j["ms"][figure];
            let v = |k: &str| s[k].as_f64().unwrap_or_else(|| panic!("{figure}.{k}: {s}"));
            assert!(
                0.0 <= v("min") && v("min") <= v("median") && v("median") <= v("p90"),
                "{figure}: {s}"
            );
            assert!(v("p90") <= v("max"), "{figure}: {s}");
        }
        // The raster and the frame without it are each part of the total, frame by frame, so
        // neither's spread reaches past the total's.
        let at = |figure: &str, k: &str| j["ms"][figure][k].as_f64().unwrap();
        for part in ["raster", "without_raster"] {
            for k in ["min", "median", "max"] {
                assert!(at(part, k) <= at("total", k), "{part}.{k}: {j}");
            }
        }
        if cfg!(unix) {
            assert!(
                j["ms"]["cpu_without_raster"]["min"].as_f64().unwrap() > 0.0,
                "{j}"
            );
        }
    }
}

#[test]
fn bench_refuses_bad_arguments() {
    for (args, says) in [
        (&["--frames", "0"][..], "frames"),
        (&["--under-ms=-1"][..], "under-ms"),
        (&["--start", "nan"][..], "start"),
        (&["--instances", "0"][..], "instances"),
    ] {
        let out = bench(args);
        assert!(!out.status.success(), "{args:?} was accepted");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(says), "{args:?}: {err}");
    }
}
