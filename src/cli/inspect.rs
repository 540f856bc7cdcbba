//! `crowd inspect`: what a character file (or a procedural character) holds, as text or one JSON
//! object.
//!
//! The JSON is [`Summary`]: `vertices` (after seam splitting), `source_vertices`, `triangles`,
//! `joints`, `max_influences`, `clips` (one [`ClipSummary`] each: `name`, `duration_s`, `keys`, named
//! and timed as DESIGN.md "Interfaces" says), `bounds` `{min, max}` of the rest mesh in model space,
//! `warnings`, and `materials`, `seam_groups`, `flat_shaded`, `has_uvs`. Per-clip figures that need
//! more than the clip (baking, bounds) belong in [`ClipSummary`]: add a field and fill it in
//! [`ClipSummary::of`].

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::bail;
use crowd_core::material::{Material, WrapMode};
use crowd_core::procedural::ProceduralKind;
use crowd_core::Character;
use serde::Serialize;

/// Arguments of `crowd inspect`.
#[derive(clap::Args)]
pub struct Args {
    /// Character file (.glb, .gltf, .obj); or use --procedural.
    path: Option<PathBuf>,
    /// A built-in character instead of a file: humanoid, quadruped or child.
    #[arg(long, value_name = "KIND")]
    procedural: Option<String>,
    /// Triangles of the procedural character.
    #[arg(long, value_name = "N", default_value_t = 5000)]
    detail: u32,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
}

/// What `crowd inspect --json` prints.
#[derive(Clone, Debug, Serialize)]
pub struct Summary {
    /// Character name (file stem or procedural kind).
    pub name: String,
    /// Where it came from: the path, or `procedural KIND --detail N`.
    pub source: String,
    /// Vertices after seam splitting (one position, normal, UV, material and skin each).
    pub vertices: usize,
    /// Vertices of the file before splitting.
    pub source_vertices: usize,
    /// Triangles.
    pub triangles: usize,
    /// Joints of the skeleton (1 for a static mesh).
    pub joints: usize,
    /// The most joints that move any one vertex.
    pub max_influences: usize,
    /// Distinct surface points: groups of vertices with the same position and skin.
    pub seam_groups: usize,
    /// Whether the mesh is shaded with each triangle's own normal.
    pub flat_shaded: bool,
    /// Whether the file gave texture coordinates.
    pub has_uvs: bool,
    /// Rest-pose bounds in model space.
    pub bounds: Bounds,
    /// Materials.
    pub materials: Vec<MaterialSummary>,
    /// Animation clips.
    pub clips: Vec<ClipSummary>,
    /// Problems import fixed, each with its count.
    pub warnings: Vec<String>,
}

/// Axis-aligned bounds.
#[derive(Clone, Debug, Serialize)]
pub struct Bounds {
    /// Smallest x, y, z.
    pub min: [f32; 3],
    /// Largest x, y, z.
    pub max: [f32; 3],
}

/// One clip in the summary.
#[derive(Clone, Debug, Serialize)]
pub struct ClipSummary {
    /// Name from the file, or `animation_N`.
    pub name: String,
    /// The largest key time of any channel, seconds.
    pub duration_s: f32,
    /// The largest number of keys of any channel.
    pub keys: usize,
    /// Animated channels.
    pub channels: usize,
    /// Whether playback repeats.
    pub looping: bool,
    /// Frames per second of the palette bake (`crowd_core::anim::bake`, default options).
    pub bake_rate_hz: f32,
    /// Measured largest vertex distance between bake-blended and exact LBS, model units.
    pub bake_max_error: f32,
    /// Radius of the animated bounding sphere (holds the skinned mesh all through the clip).
    pub bounds_radius: f32,
}

impl ClipSummary {
    /// The summary of `character.clips[index]`.
    pub fn of(character: &Character, index: usize) -> ClipSummary {
        let clip = &character.clips[index];
        let baked = crowd_core::anim::bake_clip(
            character,
            index,
            &crowd_core::anim::BakeOptions::default(),
        );
        ClipSummary {
            name: clip.name.clone(),
            duration_s: clip.duration,
            keys: clip.keys(),
            channels: clip.channels.len(),
            looping: clip.looping,
            bake_rate_hz: baked.rate_hz,
            bake_max_error: baked.max_error,
            bounds_radius: baked.bounds.radius,
        }
    }
}

/// One material in the summary.
#[derive(Clone, Debug, Serialize)]
pub struct MaterialSummary {
    /// Name.
    pub name: String,
    /// Linear RGBA base colour factor.
    pub base_color: [f32; 4],
    /// The base-colour texture, if any.
    pub texture: Option<TextureSummary>,
    /// Whether back faces are drawn.
    pub double_sided: bool,
}

/// A texture's size and wrap modes.
#[derive(Clone, Debug, Serialize)]
pub struct TextureSummary {
    /// Width in texels.
    pub width: u32,
    /// Height in texels.
    pub height: u32,
    /// Wrap along U: `repeat`, `clamp` or `mirror`.
    pub wrap_u: &'static str,
    /// Wrap along V.
    pub wrap_v: &'static str,
}

impl Summary {
    /// Summarizes a character; `source` says where it came from.
    pub fn of(c: &Character, source: String) -> Summary {
        let m = &c.mesh;
        let (lo, hi) = m.bounds();
        Summary {
            name: c.name.clone(),
            source,
            vertices: m.vertex_count(),
            source_vertices: c.source_vertices,
            triangles: m.triangle_count(),
            joints: c.skeleton.joint_count(),
            max_influences: m
                .weights
                .iter()
                .map(|w| w.iter().filter(|x| **x > 0.0).count())
                .max()
                .unwrap_or(0),
            seam_groups: m.seams.group_count(),
            flat_shaded: m.flat_shaded,
            has_uvs: m.has_uvs,
            bounds: Bounds {
                min: lo.to_array(),
                max: hi.to_array(),
            },
            materials: c.materials.iter().map(MaterialSummary::of).collect(),
            clips: (0..c.clips.len()).map(|i| ClipSummary::of(c, i)).collect(),
            warnings: c.warnings.clone(),
        }
    }

    /// The human-readable form.
    pub fn text(&self) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        let _ = writeln!(s, "{} ({})", self.name, self.source);
        let _ = writeln!(
            s,
            "  mesh: {} triangles, {} vertices ({} in the file, {} surface points){}{}",
            self.triangles,
            self.vertices,
            self.source_vertices,
            self.seam_groups,
            if self.flat_shaded {
                ", flat-shaded"
            } else {
                ""
            },
            if self.has_uvs { ", UVs" } else { ", no UVs" },
        );
        let _ = writeln!(
            s,
            "  skeleton: {} joints, up to {} influences per vertex",
            self.joints, self.max_influences
        );
        let (lo, hi) = (self.bounds.min, self.bounds.max);
        let _ = writeln!(
            s,
            "  bounds: [{:.4}, {:.4}, {:.4}] .. [{:.4}, {:.4}, {:.4}] (size {:.4} x {:.4} x {:.4})",
            lo[0],
            lo[1],
            lo[2],
            hi[0],
            hi[1],
            hi[2],
            hi[0] - lo[0],
            hi[1] - lo[1],
            hi[2] - lo[2]
        );
        let _ = writeln!(s, "  materials: {}", self.materials.len());
        for m in &self.materials {
            let c = m.base_color;
            let tex = match &m.texture {
                Some(t) => format!(
                    ", texture {}x{} ({}/{})",
                    t.width, t.height, t.wrap_u, t.wrap_v
                ),
                None => String::new(),
            };
            let _ = writeln!(
                s,
                "    {}: colour [{:.3}, {:.3}, {:.3}, {:.3}]{tex}{}",
                m.name,
                c[0],
                c[1],
                c[2],
                c[3],
                if m.double_sided { ", double-sided" } else { "" }
            );
        }
        let _ = writeln!(s, "  clips: {}", self.clips.len());
        for k in &self.clips {
            let _ = writeln!(
                s,
                "    {}: {:.3} s, {} keys, {} channels{}, baked at {:.1} Hz (error {:.3e}), bounds radius {:.4}",
                k.name,
                k.duration_s,
                k.keys,
                k.channels,
                if k.looping { ", looping" } else { "" },
                k.bake_rate_hz,
                k.bake_max_error,
                k.bounds_radius
            );
        }
        let _ = writeln!(s, "  warnings: {}", self.warnings.len());
        for w in &self.warnings {
            let _ = writeln!(s, "    {w}");
        }
        s
    }
}

impl MaterialSummary {
    fn of(m: &Material) -> MaterialSummary {
        let wrap = |w: WrapMode| match w {
            WrapMode::Repeat => "repeat",
            WrapMode::ClampToEdge => "clamp",
            WrapMode::MirroredRepeat => "mirror",
        };
        MaterialSummary {
            name: m.name.clone(),
            base_color: m.base_color,
            texture: m.texture.as_ref().map(|t| TextureSummary {
                width: t.width,
                height: t.height,
                wrap_u: wrap(t.wrap_u),
                wrap_v: wrap(t.wrap_v),
            }),
            double_sided: m.double_sided,
        }
    }
}

/// Runs `crowd inspect`.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let (character, source) = match (&args.path, &args.procedural) {
        // CoreError's message already holds its cause; a plain message keeps main's `{:#}` from
        // printing the cause twice.
        (Some(p), None) => (
            crowd_core::import::load(p).map_err(|e| anyhow::anyhow!("{e}"))?,
            p.display().to_string(),
        ),
        (None, Some(kind)) => (
            procedural(kind, args.detail)?,
            format!("procedural {kind} --detail {}", args.detail),
        ),
        (Some(_), Some(_)) => bail!("give a PATH or --procedural, not both"),
        (None, None) => bail!("give a character file (PATH) or --procedural KIND"),
    };
    let summary = Summary::of(&character, source);
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        print!("{}", summary.text());
    }
    Ok(ExitCode::SUCCESS)
}

/// A built-in character: `humanoid`, `quadruped` or `child` with about `detail` triangles.
fn procedural(kind: &str, detail: u32) -> anyhow::Result<Character> {
    let kind: ProceduralKind = kind.parse().map_err(|e| anyhow::anyhow!("{e}"))?;
    crowd_core::procedural::generate(kind, detail).map_err(|e| anyhow::anyhow!("{e}"))
}
