//! Wavefront OBJ import with `tobj`: a static character (one identity joint, weight 1, no clips).
//!
//! Polygons are triangulated (as fans, by tobj). Positions stay in the file's own space. OBJ indexes
//! positions, texture coordinates and normals separately; the corners are rebuilt with
//! [`crate::seam::rebuild`] so each vertex has one of each, and the seam table ties together the copies
//! of a file position. Where the file has no normals they are made smooth: the area-weighted sum of the
//! face normals around each distinct position (so duplicated positions in the file share a normal).
//! `source_index` is the file's own vertex numbering (`v` statements in order); exact duplicates of a
//! position take the first one's index, so they become one vertex unless their UVs or normals differ.
//! Vertices that no face uses are dropped and counted.
//! Texture V is flipped (OBJ puts v = 0 at the bottom of the image, glTF and our textures at the top).
//! Materials come from the `.mtl` library when there is one (diffuse colour, dissolve as alpha, diffuse
//! texture found relative to the OBJ); without one, a texture beside the file named after it
//! (`NAME_texture.png`, `NAME.png`, or `.jpg`) is used when the mesh has UVs, and said so in a warning.

use std::collections::HashMap;
use std::io::Cursor;
use std::path::{Path, PathBuf};

use glam::{Vec2, Vec3};

use super::{decode_texture, stem, ImportReport};
use crate::character::Character;
use crate::error::{CoreError, Result};
use crate::material::{Material, WrapMode};
use crate::seam::{rebuild, Corner};
use crate::skeleton::Skeleton;

/// Loads an OBJ file (and its `.mtl`, if any) as a static character. Not validated: [`super::load`]
/// does that.
pub fn load(path: &Path) -> Result<Character> {
    let bytes = std::fs::read(path).map_err(|source| CoreError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
    let mut report = ImportReport::new();

    // tobj drops line and point elements without a word, and numbers each object's positions in its
    // own order of use; a scan of the file gives the counts and the file's own vertex numbering.
    let scan = Scan::of(&bytes);
    let (lines, points) = (scan.lines, scan.points);
    if let Some((line, kind, index)) = scan.bad_index {
        return Err(CoreError::format(
            path,
            format!("line {line}: a face uses {kind} index {index}, which is out of bounds"),
        ));
    }

    let options = tobj::LoadOptions {
        triangulate: true,
        single_index: false,
        ignore_points: true,
        ignore_lines: true,
    };
    let mtl_dir = dir.clone();
    let (models, materials) =
        tobj::load_obj_buf(&mut Cursor::new(&bytes), &options, move |mtl: &Path| {
            // tobj's MTL parser can panic on a short colour line; a bad library is not fatal.
            let file = mtl_dir.join(mtl);
            std::panic::catch_unwind(|| tobj::load_mtl(file))
                .unwrap_or(Err(tobj::LoadError::MaterialParseError))
        })
        .map_err(|e| CoreError::format(path, format!("cannot parse OBJ: {e}")))?;

    let triangles: usize = models.iter().map(|m| m.mesh.indices.len() / 3).sum();
    if triangles == 0 {
        return Err(CoreError::format(
            path,
            format!("no faces to import (the file has {lines} line and {points} point elements)"),
        ));
    }
    report.warn_count(lines + points, |n| {
        format!("skipped {n} line and point elements ({lines} lines, {points} points): only faces are imported")
    });

    let file_materials = match materials {
        Ok(m) => m,
        Err(e) => {
            report.warn(format!(
                "material library could not be read ({e}); the default material is used"
            ));
            Vec::new()
        }
    };

    let has_uvs = models
        .iter()
        .any(|m| !m.mesh.texcoord_indices.is_empty() && !m.mesh.texcoords.is_empty());
    let mut mats = MaterialTable::new(&file_materials, &dir);
    let smooth = SmoothNormals::of(&models);
    let file_index = scan.file_index(&models);
    let mut corners = Vec::with_capacity(triangles * 3);
    let mut base = 0u32;
    let mut generated_normals = 0usize;
    let mut fixed_normals = 0usize;
    for (mi, model) in models.iter().enumerate() {
        let m = &model.mesh;
        let name = if model.name.is_empty() {
            format!("object {mi}")
        } else {
            format!("object {mi} ({})", model.name)
        };
        let positions = read_positions(path, &name, &m.positions)?;
        let normals_given = !m.normals.is_empty() && m.normal_indices.len() == m.indices.len();
        let uvs_given = !m.texcoords.is_empty() && m.texcoord_indices.len() == m.indices.len();
        if !m.normals.is_empty() && !normals_given {
            report.warn(format!(
                "{name}: normals given for only some faces; smooth normals generated instead"
            ));
        }
        let material = mats.index_for(m.material_id, &name, &mut report);
        for (k, &i) in m.indices.iter().enumerate() {
            let Some(&p) = positions.get(i as usize) else {
                return Err(CoreError::format(
                    path,
                    format!(
                        "{name}: face vertex {i} beyond its {} positions",
                        positions.len()
                    ),
                ));
            };
            let normal = if normals_given {
                let n = vec3_at(&m.normals, m.normal_indices[k] as usize)
                    .map(|n| n.normalize_or_zero())
                    .filter(|n| n.is_finite() && *n != Vec3::ZERO);
                match n {
                    Some(n) => n,
                    None => {
                        fixed_normals += 1;
                        smooth.at(p)
                    }
                }
            } else {
                generated_normals += 1;
                smooth.at(p)
            };
            let uv = if uvs_given {
                let t = m.texcoord_indices[k] as usize;
                match (m.texcoords.get(2 * t), m.texcoords.get(2 * t + 1)) {
                    (Some(&u), Some(&v)) if u.is_finite() && v.is_finite() => Vec2::new(u, 1.0 - v),
                    _ => {
                        return Err(CoreError::format(
                            path,
                            format!("{name}: texture coordinate {t} is missing or not a number"),
                        ))
                    }
                }
            } else {
                Vec2::ZERO
            };
            let source = match &file_index {
                Some(f) => f.get(&p.to_array().map(f32::to_bits)).copied().unwrap_or(0),
                None => base + i,
            };
            corners.push(Corner {
                position: p,
                normal,
                uv,
                material,
                joints: [0; 4],
                weights: [1.0, 0.0, 0.0, 0.0],
                source,
            });
        }
        base = base.saturating_add(positions.len() as u32);
    }
    report.warn_count(generated_normals, |n| {
        format!("generated smooth area-weighted normals for {n} face corners (the file has none)")
    });
    report.warn_count(fixed_normals, |n| {
        format!("replaced {n} zero or invalid normals with smooth ones")
    });
    report.warn_count(smooth.degenerate, |n| {
        format!("{n} positions have no face area around them; their normal is +Y")
    });

    let source_vertices = match &file_index {
        Some(_) => {
            let used: std::collections::HashSet<u32> = corners.iter().map(|c| c.source).collect();
            // Exact duplicates of a position share its first file index, so count distinct ones.
            report.warn_count(scan.first.len().saturating_sub(used.len()), |n| {
                format!("dropped {n} vertices that no face uses")
            });
            scan.positions
        }
        None => base as usize,
    };
    let mut mesh = rebuild(&corners).map_err(|e| CoreError::format(path, e.to_string()))?;
    mesh.has_uvs = has_uvs;
    let materials = mats.finish(path, has_uvs, &mut report);
    Ok(Character {
        name: stem(path),
        mesh,
        skeleton: Skeleton::single(),
        clips: Vec::new(),
        materials,
        warnings: report.into_warnings(),
        source_vertices,
    })
}

/// What a plain scan of the statements finds: `l` and `p` counts, the `v` positions in file order,
/// and the largest index that faces use of each kind (tobj overflows on absurd ones).
struct Scan {
    lines: usize,
    points: usize,
    positions: usize,
    texcoords: usize,
    normals: usize,
    /// The first file index of each exact position (as its bits).
    first: HashMap<[u32; 3], u32>,
    /// The first face index beyond its kind's count: (line number, kind, index).
    bad_index: Option<(usize, &'static str, i64)>,
    /// Per kind (v, vt, vn): the largest |index| used by a face and the line that uses it.
    max_index: [(i64, usize); 3],
}

impl Scan {
    fn of(bytes: &[u8]) -> Self {
        let mut scan = Scan {
            lines: 0,
            points: 0,
            positions: 0,
            texcoords: 0,
            normals: 0,
            first: HashMap::new(),
            bad_index: None,
            max_index: [(0, 0); 3],
        };
        for (number, line) in bytes.split(|&b| b == b'\n').enumerate() {
            let line = line.trim_ascii_start();
            let statement = |s: &[u8]| {
                line.starts_with(s) && line.get(s.len()).is_some_and(|c| c.is_ascii_whitespace())
            };
            if statement(b"l") {
                scan.lines += 1;
            } else if statement(b"p") {
                scan.points += 1;
            } else if statement(b"v") {
                // Parsed as tobj parses them (f32's FromStr), so the bits match its positions.
                let text = String::from_utf8_lossy(&line[1..]);
                let mut xyz = text.split_whitespace().map(str::parse::<f32>);
                if let (Some(Ok(x)), Some(Ok(y)), Some(Ok(z))) =
                    (xyz.next(), xyz.next(), xyz.next())
                {
                    let index = scan.positions as u32;
                    scan.first
                        .entry([x, y, z].map(f32::to_bits))
                        .or_insert(index);
                }
                scan.positions += 1;
            } else if statement(b"vt") {
                scan.texcoords += 1;
            } else if statement(b"vn") {
                scan.normals += 1;
            } else if statement(b"f") {
                let text = String::from_utf8_lossy(&line[1..]);
                for vertex in text.split_whitespace() {
                    for (kind, part) in vertex.split('/').take(3).enumerate() {
                        // Malformed numbers are left to tobj; huge ones count as out of range.
                        let value = match part.parse::<i64>() {
                            Ok(v) => v.saturating_abs(),
                            Err(_)
                                if part
                                    .trim_start_matches('-')
                                    .bytes()
                                    .all(|b| b.is_ascii_digit())
                                    && !part.is_empty() =>
                            {
                                i64::MAX
                            }
                            Err(_) => continue,
                        };
                        if value > scan.max_index[kind].0 {
                            scan.max_index[kind] = (value, number + 1);
                        }
                    }
                }
            }
        }
        let counts = [scan.positions, scan.texcoords, scan.normals];
        let kinds = ["vertex", "texture coordinate", "normal"];
        for k in 0..3 {
            let (value, line) = scan.max_index[k];
            if value > counts[k] as i64 && scan.bad_index.is_none() {
                scan.bad_index = Some((line, kinds[k], value));
            }
        }
        scan
    }

    /// The map from a position's bits to its file vertex, when it accounts for every position tobj
    /// read (else `None`, and vertices are numbered object by object).
    fn file_index(&self, models: &[tobj::Model]) -> Option<&HashMap<[u32; 3], u32>> {
        let all_found = models.iter().all(|m| {
            m.mesh.positions.chunks_exact(3).all(|p| {
                self.first
                    .contains_key(&[p[0], p[1], p[2]].map(f32::to_bits))
            })
        });
        all_found.then_some(&self.first)
    }
}

fn vec3_at(flat: &[f32], i: usize) -> Option<Vec3> {
    Some(Vec3::new(
        *flat.get(3 * i)?,
        *flat.get(3 * i + 1)?,
        *flat.get(3 * i + 2)?,
    ))
}

/// The model's positions, refusing NaN and infinity.
fn read_positions(path: &Path, name: &str, flat: &[f32]) -> Result<Vec<Vec3>> {
    let mut out = Vec::with_capacity(flat.len() / 3);
    for (i, p) in flat.chunks_exact(3).enumerate() {
        let p = Vec3::new(p[0], p[1], p[2]);
        if !p.is_finite() {
            return Err(CoreError::format(
                path,
                format!("{name}: vertex {i} has a non-finite position {p}"),
            ));
        }
        out.push(p);
    }
    Ok(out)
}

fn position_key(p: Vec3) -> [u32; 3] {
    // -0.0 and 0.0 are one position.
    [p.x + 0.0, p.y + 0.0, p.z + 0.0].map(f32::to_bits)
}

/// Smooth normals over shared positions: the sum of the (area-weighted) face normals of every face
/// touching a position, whichever model or file index uses it.
struct SmoothNormals {
    sums: HashMap<[u32; 3], Vec3>,
    degenerate: usize,
}

impl SmoothNormals {
    fn of(models: &[tobj::Model]) -> Self {
        let mut sums: HashMap<[u32; 3], Vec3> = HashMap::new();
        for model in models {
            let m = &model.mesh;
            for tri in m.indices.chunks_exact(3) {
                let p = [tri[0], tri[1], tri[2]].map(|i| vec3_at(&m.positions, i as usize));
                let [Some(a), Some(b), Some(c)] = p else {
                    continue;
                };
                // The cross product's length is twice the area: area weighting for free.
                let n = (b - a).cross(c - a);
                if !n.is_finite() {
                    continue;
                }
                for q in [a, b, c] {
                    *sums.entry(position_key(q)).or_insert(Vec3::ZERO) += n;
                }
            }
        }
        let degenerate = sums
            .values()
            .filter(|n| n.normalize_or_zero() == Vec3::ZERO)
            .count();
        SmoothNormals { sums, degenerate }
    }

    fn at(&self, p: Vec3) -> Vec3 {
        let n = self
            .sums
            .get(&position_key(p))
            .copied()
            .unwrap_or(Vec3::ZERO)
            .normalize_or_zero();
        if n == Vec3::ZERO {
            Vec3::Y
        } else {
            n
        }
    }
}

/// The character's materials: the file materials that faces use, in file order of first use, and the
/// default material for faces without one.
struct MaterialTable<'a> {
    file: &'a [tobj::Material],
    dir: PathBuf,
    used: Vec<Option<usize>>,
}

impl<'a> MaterialTable<'a> {
    fn new(file: &'a [tobj::Material], dir: &Path) -> Self {
        MaterialTable {
            file,
            dir: dir.to_path_buf(),
            used: Vec::new(),
        }
    }

    fn index_for(&mut self, id: Option<usize>, name: &str, report: &mut ImportReport) -> u32 {
        let id = match id {
            Some(i) if i < self.file.len() => Some(i),
            Some(i) => {
                report.warn(format!(
                    "{name}: material {i} is not in the material library; the default is used"
                ));
                None
            }
            None => None,
        };
        match self.used.iter().position(|u| *u == id) {
            Some(k) => k as u32,
            None => {
                self.used.push(id);
                (self.used.len() - 1) as u32
            }
        }
    }

    fn finish(self, path: &Path, has_uvs: bool, report: &mut ImportReport) -> Vec<Material> {
        let mut out = Vec::with_capacity(self.used.len());
        for id in &self.used {
            match id {
                Some(i) => {
                    let m = &self.file[*i];
                    let [r, g, b] = m.diffuse.unwrap_or([0.8, 0.8, 0.8]);
                    let a = m.dissolve.unwrap_or(1.0).clamp(0.0, 1.0);
                    let texture = m.diffuse_texture.as_deref().and_then(|t| {
                        // Map statements may carry options before the file name ("-s 1 1 1 a.png").
                        let file = t.split_whitespace().last().unwrap_or(t);
                        self.texture(&self.dir.join(file), &m.name, report)
                    });
                    out.push(Material {
                        name: if m.name.is_empty() {
                            format!("material_{i}")
                        } else {
                            m.name.clone()
                        },
                        base_color: [r, g, b, a],
                        texture,
                        double_sided: false,
                    });
                }
                None => {
                    let mut m = Material::default();
                    if self.file.is_empty() && has_uvs {
                        if let Some(found) = texture_beside(path) {
                            m.texture = self.texture(&found, &m.name, report);
                            if m.texture.is_some() {
                                m.base_color = [1.0; 4];
                                report.warn(format!(
                                    "no material library; using the texture {} found beside the file",
                                    found.file_name().unwrap_or_default().to_string_lossy()
                                ));
                            }
                        }
                    }
                    out.push(m);
                }
            }
        }
        out
    }

    fn texture(
        &self,
        file: &Path,
        material: &str,
        report: &mut ImportReport,
    ) -> Option<crate::material::Texture> {
        let loaded = std::fs::read(file)
            .map_err(|e| e.to_string())
            .and_then(|b| decode_texture(&b, WrapMode::Repeat, WrapMode::Repeat));
        match loaded {
            Ok(t) => Some(t),
            Err(e) => {
                report.warn(format!(
                    "material {material}: texture {} not loaded ({e}); base colour only",
                    file.display()
                ));
                None
            }
        }
    }
}

/// A texture named after the OBJ in its folder, for files that come without a material library.
fn texture_beside(path: &Path) -> Option<PathBuf> {
    let dir = path.parent()?;
    let stem = path.file_stem()?.to_string_lossy().into_owned();
    ["_texture.png", "_texture.jpg", ".png", ".jpg", ".jpeg"]
        .iter()
        .map(|suffix| dir.join(format!("{stem}{suffix}")))
        .find(|p| p.is_file())
}
