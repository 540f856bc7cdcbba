//! `crowd lod`: build a character's progressive mesh and print its LOD curve (issue 3, item 6).

use anyhow::{bail, Context};
use crowd_core::lod::{self, measure, CostKind, LodMesh, LodOptions, Schedule};
use crowd_core::{Character, SourceMesh};
use glam::Vec3;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

/// The triangle ratios of the curve.
const RATIOS: [f32; 6] = [1.0, 0.5, 0.25, 0.1, 0.05, 0.02];

/// Arguments of `crowd lod`.
#[derive(clap::Args)]
pub struct Args {
    /// Character file (.glb, .gltf, .obj); or use --procedural.
    path: Option<PathBuf>,
    /// A built-in character instead of a file: humanoid, quadruped or child.
    #[arg(long, value_name = "KIND")]
    procedural: Option<String>,
    /// Triangles of the procedural character.
    #[arg(long, value_name = "N", default_value_t = 4000)]
    detail: u32,
    /// Collapse cost: qem (quadric error, default), melax or pose (quadrics over clip poses).
    #[arg(long, default_value = "qem")]
    cost: String,
    /// Collapse schedule: greedy (the cheapest legal collapse at every step, default) or passes
    /// (meshoptimizer's passes, a research option: crowd-core/LOD.md, "Session 10").
    #[arg(long, default_value = "greedy")]
    schedule: String,
    /// Print JSON: {"levels": [{"ratio", "vertices", "triangles", "bound", "measured"}], "build_ms"}.
    #[arg(long)]
    json: bool,
    /// Plot measured error (and the bound) against triangles into this PNG.
    #[arg(long, value_name = "OUT.png")]
    chart: Option<PathBuf>,
    /// Write the level at RATIO of the triangles as an OBJ (positions, normals, UVs).
    #[arg(long, num_args = 2, value_names = ["RATIO", "OUT.obj"])]
    export: Vec<String>,
    /// Random surface samples per side for the measured error.
    #[arg(long, default_value_t = 100_000)]
    samples: usize,
    /// Build even when the LOD cache has this mesh (and do not store it).
    #[arg(long)]
    no_cache: bool,
}

/// One row of the curve.
struct Row {
    ratio: f32,
    vertices: u32,
    triangles: u32,
    bound: f32,
    measured: f32,
    measured_posed: Option<f32>,
}

/// Runs `crowd lod`.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let character = load(&args)?;
    let cost = CostKind::parse(&args.cost).with_context(|| {
        format!(
            "unknown --cost '{}': expected qem, melax or pose",
            args.cost
        )
    })?;
    let schedule = Schedule::parse(&args.schedule).with_context(|| {
        format!(
            "unknown --schedule '{}': expected greedy or passes",
            args.schedule
        )
    })?;
    let mut options = LodOptions {
        cost,
        schedule,
        ..LodOptions::default()
    };
    // The bound is tracked in the clips' poses too (the screen policy trusts it on moving
    // characters); the pose cost also orders by them.
    let poses = lod::character_poses(&character);
    options.poses = poses.clone();
    let mesh = &character.mesh;
    let start = Instant::now();
    let (lod, report, cached) = if args.no_cache {
        let (l, r) = lod::build_with_report(mesh, &options, &character.name)?;
        (l, Some(r), false)
    } else {
        let (l, r, outcome) = lod::cache::build_cached(mesh, &options, &character.name, None)?;
        if let lod::cache::CacheOutcome::Warned(w) = &outcome {
            eprintln!("warning: {w}");
        }
        let hit = matches!(outcome, lod::cache::CacheOutcome::Hit(_));
        (l, r, hit)
    };
    let build_ms = start.elapsed().as_secs_f64() * 1e3;
    let full = measure::Surface {
        positions: &mesh.positions,
        triangles: &mesh.triangles,
    };
    let diag = measure::diagonal(full).max(f32::MIN_POSITIVE);
    let rows: Vec<Row> = RATIOS
        .iter()
        .map(|&ratio| row(mesh, &lod, &poses, ratio, diag, args.samples))
        .collect();
    let coarsest = lod.level_at_least(0);
    let stop = report
        .as_ref()
        .map(|r| r.stop.to_string())
        .unwrap_or_else(|| "(loaded from the cache)".into());

    if args.json {
        let levels: Vec<serde_json::Value> = rows
            .iter()
            .map(|r| {
                serde_json::json!({
                    "ratio": r.ratio,
                    "vertices": r.vertices,
                    "triangles": r.triangles,
                    "bound": r.bound,
                    "measured": r.measured,
                    "measured_posed": r.measured_posed,
                })
            })
            .collect();
        let out = serde_json::json!({
            "character": character.name,
            "cost": cost.name(),
            "schedule": schedule.name(),
            "vertices": mesh.vertex_count(),
            "triangles": mesh.triangle_count(),
            "levels": levels,
            "build_ms": build_ms,
            "cached": cached,
            "coarsest": {"vertices": coarsest, "triangles": lod.tri_count[coarsest as usize], "stop": stop},
        });
        println!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        println!(
            "{}: {} vertices, {} triangles, cost {}, schedule {}, built in {build_ms:.1} ms{}",
            character.name,
            mesh.vertex_count(),
            mesh.triangle_count(),
            cost.name(),
            schedule.name(),
            if cached { " (cache)" } else { "" }
        );
        if let Some(r) = &report {
            println!(
                "  order {:.1} ms, bound {:.1} ms; {} dropped triangles, {} unused vertices, {} collapses past the weight limit, {} seam breaks",
                r.order_ms, r.bound_ms, r.dropped_triangles, r.unused_vertices, r.weight_limit_broken, r.seam_breaks
            );
        }
        println!("  errors relative to the bounding-box diagonal ({diag:.4} model units)");
        println!(
            "  {:>6} {:>9} {:>9} {:>10} {:>10} {:>10}",
            "ratio", "vertices", "triangles", "bound", "measured", "posed"
        );
        for r in &rows {
            println!(
                "  {:>6} {:>9} {:>9} {:>10.5} {:>10.5} {:>10}",
                r.ratio,
                r.vertices,
                r.triangles,
                r.bound,
                r.measured,
                r.measured_posed
                    .map(|m| format!("{m:.5}"))
                    .unwrap_or_else(|| "-".into())
            );
        }
        println!(
            "  coarsest level: {coarsest} vertices, {} triangles; stopped by: {stop}",
            lod.tri_count[coarsest as usize]
        );
    }
    if let Some(path) = &args.chart {
        chart(path, &character.name, &lod, &rows, diag)?;
    }
    if !args.export.is_empty() {
        let ratio: f32 = args.export[0]
            .parse()
            .ok()
            .filter(|r: &f32| r.is_finite() && *r >= 0.0)
            .with_context(|| format!("--export RATIO '{}' is not a ratio", args.export[0]))?;
        export(Path::new(&args.export[1]), mesh, &lod, ratio)?;
    }
    Ok(ExitCode::SUCCESS)
}

fn load(args: &Args) -> anyhow::Result<Character> {
    match (&args.path, &args.procedural) {
        (Some(p), None) => {
            let c = crowd_core::import::load(p)?;
            for w in &c.warnings {
                eprintln!("warning: {}: {w}", p.display());
            }
            Ok(c)
        }
        (None, Some(kind)) => {
            let kind: crowd_core::procedural::ProceduralKind = kind.parse()?;
            Ok(crowd_core::procedural::generate(kind, args.detail)?)
        }
        (Some(_), Some(_)) => bail!("give a PATH or --procedural, not both"),
        (None, None) => bail!("give a character file (PATH) or --procedural KIND"),
    }
}

/// The largest offered level with at most `ratio` of the triangles (the full mesh for ratio 1).
pub fn level_for_ratio(lod: &LodMesh, ratio: f32) -> u32 {
    let total = lod.triangles.len() as f32;
    let levels = lod.offered_levels();
    levels
        .iter()
        .rev()
        .copied()
        .find(|&n| lod.tri_count[n as usize] as f32 <= ratio * total)
        .unwrap_or(levels[0])
}

/// Positions of the LOD-ordered vertices.
fn ordered(mesh: &SourceMesh, lod: &LodMesh, positions: &[Vec3]) -> Vec<Vec3> {
    let _ = mesh;
    lod.vertex_order
        .iter()
        .map(|&i| positions[i as usize])
        .collect()
}

fn row(
    mesh: &SourceMesh,
    lod: &LodMesh,
    poses: &[Vec<Vec3>],
    ratio: f32,
    diag: f32,
    samples: usize,
) -> Row {
    let n = level_for_ratio(lod, ratio);
    let mut tris = Vec::new();
    lod.extract(n, &mut tris);
    let hausdorff = |positions: &[Vec3]| {
        let reordered = ordered(mesh, lod, positions);
        measure::hausdorff(
            measure::Surface {
                positions,
                triangles: &mesh.triangles,
            },
            measure::Surface {
                positions: &reordered,
                triangles: &tris,
            },
            samples,
        )
    };
    let measured = hausdorff(&mesh.positions) / diag;
    let measured_posed = (!poses.is_empty()).then(|| {
        poses
            .iter()
            .map(|p| hausdorff(p) / diag)
            .fold(0.0f32, f32::max)
    });
    Row {
        ratio,
        vertices: n,
        triangles: lod.tri_count[n as usize],
        bound: lod.error[n as usize] / diag,
        measured,
        measured_posed,
    }
}

/// Writes level `ratio` as an OBJ: the level's vertices (LOD order) and its triangles.
fn export(path: &Path, mesh: &SourceMesh, lod: &LodMesh, ratio: f32) -> anyhow::Result<()> {
    let n = level_for_ratio(lod, ratio);
    let mut tris = Vec::new();
    lod.extract(n, &mut tris);
    let mut out = std::io::BufWriter::new(
        std::fs::File::create(path)
            .with_context(|| format!("{}: cannot create", path.display()))?,
    );
    writeln!(
        out,
        "# crowd lod: {n} of {} vertices, {} of {} triangles",
        lod.vertex_count(),
        tris.len(),
        lod.triangles.len()
    )?;
    for &src in &lod.vertex_order[..n as usize] {
        let s = src as usize;
        let (p, nrm, uv) = (mesh.positions[s], mesh.normals[s], mesh.uvs[s]);
        writeln!(out, "v {} {} {}", p.x, p.y, p.z)?;
        writeln!(out, "vn {} {} {}", nrm.x, nrm.y, nrm.z)?;
        writeln!(out, "vt {} {}", uv.x, 1.0 - uv.y)?;
    }
    for t in &tris {
        let [a, b, c] = t.map(|i| i + 1);
        writeln!(out, "f {a}/{a}/{a} {b}/{b}/{b} {c}/{c}/{c}")?;
    }
    out.flush()
        .with_context(|| format!("{}: cannot write", path.display()))?;
    Ok(())
}

/// Measured error (points, line) and bound (line) against triangles, log-log.
fn chart(path: &Path, name: &str, lod: &LodMesh, rows: &[Row], diag: f32) -> anyhow::Result<()> {
    use plotters::prelude::*;
    // The bound at every offered level, as a curve.
    let bound: Vec<(f64, f64)> = lod
        .offered_levels()
        .iter()
        .filter(|&&n| lod.tri_count[n as usize] > 0 && lod.error[n as usize] > 0.0)
        .map(|&n| {
            (
                lod.tri_count[n as usize] as f64,
                (lod.error[n as usize] / diag) as f64,
            )
        })
        .collect();
    let measured: Vec<(f64, f64)> = rows
        .iter()
        .filter(|r| r.ratio < 1.0 && r.measured > 0.0 && r.triangles > 0)
        .map(|r| (r.triangles as f64, r.measured as f64))
        .collect();
    let xs = bound.iter().chain(&measured).map(|p| p.0);
    let ys = bound.iter().chain(&measured).map(|p| p.1);
    let (x0, x1) = (xs.clone().fold(f64::MAX, f64::min), xs.fold(1.0, f64::max));
    let (y0, y1) = (ys.clone().fold(f64::MAX, f64::min), ys.fold(1e-6, f64::max));
    let (x0, y0) = (x0.min(x1 * 0.5).max(1.0), y0.min(y1 * 0.5).max(1e-7));
    let (w, h) = (800u32, 560u32);
    let mut pixels = vec![0u8; (w * h * 3) as usize];
    let mut draw = |labels: bool| -> Result<(), Box<dyn std::error::Error>> {
        let root = BitMapBackend::with_buffer(&mut pixels, (w, h)).into_drawing_area();
        root.fill(&WHITE)?;
        let mut builder = ChartBuilder::on(&root);
        builder.margin(20);
        if labels {
            builder
                .caption(
                    format!("{name}: error / bbox diagonal vs triangles"),
                    ("sans-serif", 22),
                )
                .x_label_area_size(40)
                .y_label_area_size(70);
        }
        let mut c =
            builder.build_cartesian_2d((x0..x1 * 1.2).log_scale(), (y0..y1 * 1.5).log_scale())?;
        let mut mesh = c.configure_mesh();
        if !labels {
            mesh.disable_x_axis().disable_y_axis();
        }
        mesh.x_desc("triangles")
            .y_desc("error / diagonal")
            .x_label_formatter(&|x| format!("{x:.0}"))
            .y_label_formatter(&|y| format!("{y:.0e}"))
            .draw()?;
        let s = c.draw_series(LineSeries::new(bound.iter().copied(), &BLUE))?;
        if labels {
            s.label("stored bound")
                .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], BLUE));
        }
        c.draw_series(LineSeries::new(measured.iter().copied(), &RED))?;
        let s = c.draw_series(measured.iter().map(|&p| Circle::new(p, 4, RED.filled())))?;
        if labels {
            s.label("measured (Hausdorff)")
                .legend(|(x, y)| Circle::new((x + 10, y), 4, RED.filled()));
            c.configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()?;
        }
        root.present()?;
        Ok(())
    };
    if let Err(e) = draw(true) {
        // Text needs a system font; without one, draw the curves alone.
        eprintln!("warning: chart labels failed ({e}); drawing without text");
        draw(false)
            .map_err(|e| anyhow::anyhow!("{}: cannot draw the chart: {e}", path.display()))?;
    }
    // plotters' bitmap backend here has no image encoder: the RGB buffer goes through `image`.
    image::RgbImage::from_raw(w, h, pixels)
        .context("chart buffer has the wrong size")?
        .save(path)
        .with_context(|| format!("{}: cannot write the chart", path.display()))?;
    Ok(())
}
