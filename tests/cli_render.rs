//! End to end: `crowd render --json` reports the occlusion settings its counts were made with,
//! and the choice of box changes the counts, never the image; it reports the frame's CPU time
//! beside its wall-clock stage times.

use std::process::Command;

use serde_json::Value;

/// Runs `crowd render` on a small default crowd with `extra` arguments, writing `png`; the JSON.
fn render(png: &std::path::Path, extra: &[&str]) -> Value {
    let out = Command::new(env!("CARGO_BIN_EXE_crowd"))
        .args([
            "render",
            "--json",
            "--instances",
            "2000",
            "--warm-up-frames",
            "2",
        ])
        .args(["--out", png.to_str().unwrap()])
        .args(extra)
        .output()
        .expect("run crowd");
    assert!(
        out.status.success(),
        "crowd render failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("one JSON object")
}

#[test]
fn render_reports_its_occlusion_settings_and_the_boxes_change_only_the_counts() {
    let dir = std::env::temp_dir().join(format!("crowd-cli-render-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (a, b) = (dir.join("interval.png"), dir.join("clip.png"));
    let interval = render(&a, &[]);
    let clip = render(&b, &["--occlusion-boxes", "clip", "--occlusion-span", "8"]);
    assert_eq!(interval["occlusion_boxes"], "interval");
    assert!(interval["occlusion_span"].is_null(), "no limit by default");
    assert_eq!(clip["occlusion_boxes"], "clip");
    assert_eq!(clip["occlusion_span"], 8);
    let hidden = |j: &Value| j["occlusion"]["occluded"].as_u64().unwrap();
    assert!(hidden(&interval) > hidden(&clip), "{interval} {clip}");
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn render_reports_the_frames_cpu_time_beside_its_wall_time() {
    let dir = std::env::temp_dir().join(format!("crowd-cli-cpu-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for extra in [&[][..], &["--occlusion", "off"][..]] {
        let j = render(&dir.join("cpu.png"), extra);
        let cpu = &j["cpu_ms"]["without_raster"];
        if cfg!(unix) {
            let ms = cpu
                .as_f64()
                .unwrap_or_else(|| panic!("{extra:?}: cpu_ms is {cpu}"));
            assert!(ms > 0.0, "{extra:?}: {ms}");
        } else {
            assert!(cpu.is_null(), "{extra:?}: no process clock, yet {cpu}");
        }
        assert!(j["ms"]["total"].as_f64().unwrap() > 0.0);
    }
    let _ = std::fs::remove_dir_all(&dir);
}
