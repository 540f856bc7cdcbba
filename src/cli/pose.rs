//! `crowd pose PATH --clip NAME --time T [--dqs] (--json | --out posed.obj)`: the skinned mesh of a
//! clip at one moment, sampled exactly (not from the bake), in the glTF scene's root space: the
//! spec's skinning sum with the joints' global transforms, the skinned mesh node's own transform
//! ignored. Meant for comparing with another glTF implementation.
//!
//! `--json` prints `{"positions": [[x, y, z], ...], "normals": [...], "source_index": [...], "clip",
//! "time", "skinning"}`: one entry per vertex after seam splitting, `source_index` mapping each back
//! to its vertex in the file (before splitting; several primitives counted through in file order).
//! `--out` writes a Wavefront OBJ (positions, normals, UVs when the file has them, triangles).
//! Without `--clip` the first clip is used (the rest pose for a character without clips); `--time`
//! is playback time in seconds (a looping clip wraps, values before the first key are held).

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{bail, Context};
use crowd_core::anim::{skin_mesh, Poser, SkinMethod};
use crowd_core::Character;
use glam::Vec3;
use serde::Serialize;

/// Arguments of `crowd pose`.
#[derive(clap::Args)]
#[command(group(clap::ArgGroup::new("output").required(true).args(["json", "out"])))]
pub struct Args {
    /// Character file (.glb, .gltf, .obj).
    path: PathBuf,
    /// Clip name (default: the first clip, or the rest pose when there is none).
    #[arg(long, value_name = "NAME")]
    clip: Option<String>,
    /// Playback time in seconds.
    #[arg(
        long,
        value_name = "SECONDS",
        default_value_t = 1.0,
        allow_negative_numbers = true
    )]
    time: f32,
    /// Dual-quaternion skinning instead of linear blend skinning.
    #[arg(long)]
    dqs: bool,
    /// Print the posed vertices as JSON.
    #[arg(long)]
    json: bool,
    /// Write the posed mesh as an OBJ file.
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
}

/// What `crowd pose --json` prints.
#[derive(Serialize)]
struct Posed<'a> {
    positions: Vec<[f32; 3]>,
    normals: Vec<[f32; 3]>,
    source_index: &'a [u32],
    clip: &'a str,
    time: f32,
    skinning: &'static str,
}

/// The skinned positions and normals of `character` at playback `time` of clip `clip` (`None`: the
/// rest pose), exact sampling.
pub fn pose(
    character: &Character,
    clip: Option<usize>,
    time: f32,
    method: SkinMethod,
) -> (Vec<Vec3>, Vec<Vec3>) {
    let mut matrices = Vec::new();
    Poser::new(&character.skeleton).skinning(
        clip.and_then(|i| character.clips.get(i)),
        time,
        &mut matrices,
    );
    let (mut p, mut n) = (Vec::new(), Vec::new());
    skin_mesh(&character.mesh, &matrices, method, &mut p, &mut n);
    (p, n)
}

/// Runs `crowd pose`.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    if !args.time.is_finite() {
        bail!("--time {}: not a finite number of seconds", args.time);
    }
    let c = crowd_core::import::load(&args.path).map_err(|e| anyhow::anyhow!("{e}"))?;
    let clip = match &args.clip {
        Some(name) => Some(c.clip_index(name).with_context(|| {
            let names: Vec<&str> = c.clips.iter().map(|k| k.name.as_str()).collect();
            if names.is_empty() {
                format!(
                    "{}: no clip {name:?}: the file has no clips",
                    args.path.display()
                )
            } else {
                format!(
                    "{}: no clip {name:?}; clips: {}",
                    args.path.display(),
                    names.join(", ")
                )
            }
        })?),
        None => (!c.clips.is_empty()).then_some(0),
    };
    let method = if args.dqs {
        SkinMethod::DualQuat
    } else {
        SkinMethod::Linear
    };
    let (p, n) = pose(&c, clip, args.time, method);
    let clip_name = clip.map_or(crowd_core::anim::REST_CLIP_NAME, |i| {
        c.clips[i].name.as_str()
    });
    if args.json {
        let posed = Posed {
            positions: p.iter().map(|v| v.to_array()).collect(),
            normals: n.iter().map(|v| v.to_array()).collect(),
            source_index: &c.mesh.source_index,
            clip: clip_name,
            time: args.time,
            skinning: if args.dqs { "dqs" } else { "lbs" },
        };
        let mut out = std::io::stdout().lock();
        let written = serde_json::to_writer(&mut out, &posed)
            .map_err(std::io::Error::from)
            .and_then(|_| writeln!(out));
        match written {
            // A reader that stops early (`| head`) is not an error of ours.
            Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => {}
            other => other.context("cannot print the posed mesh")?,
        }
    }
    if let Some(out) = &args.out {
        write_obj(out, &c, &p, &n, clip_name, args.time)
            .with_context(|| format!("{}: cannot write the posed mesh", out.display()))?;
    }
    Ok(ExitCode::SUCCESS)
}

fn write_obj(
    path: &std::path::Path,
    c: &Character,
    p: &[Vec3],
    n: &[Vec3],
    clip: &str,
    time: f32,
) -> std::io::Result<()> {
    let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
    writeln!(w, "# crowd pose: {} clip {clip} at {time} s", c.name)?;
    for v in p {
        writeln!(w, "v {} {} {}", v.x, v.y, v.z)?;
    }
    for v in n {
        writeln!(w, "vn {} {} {}", v.x, v.y, v.z)?;
    }
    let uvs = c.mesh.has_uvs;
    if uvs {
        // OBJ's v runs up, glTF's down.
        for t in &c.mesh.uvs {
            writeln!(w, "vt {} {}", t.x, 1.0 - t.y)?;
        }
    }
    for t in &c.mesh.triangles {
        let [a, b, d] = t.map(|i| i + 1);
        if uvs {
            writeln!(w, "f {a}/{a}/{a} {b}/{b}/{b} {d}/{d}/{d}")?;
        } else {
            writeln!(w, "f {a}//{a} {b}//{b} {d}//{d}")?;
        }
    }
    w.flush()
}
