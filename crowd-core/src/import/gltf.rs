//! glTF 2.0 import (`.glb`, `.gltf`, buffers and images as files, GLB chunks or `data:` URIs).
//!
//! # What a file becomes
//! * **Skinned files**: every triangle primitive of every mesh node of the default scene is merged into
//!   one character with one skeleton. The skeleton is the union of the joints of the skins used (skin
//!   order, then joint order), plus any non-joint node that sits between two joints (so the hierarchy
//!   stays exact). Several skins are merged, not refused; it is an error only when two skins give one
//!   joint different bind matrices. A root joint's non-joint ancestors (CesiumMan's `Z_UP` and
//!   `Armature`) go into [`Skeleton::root_parent`].
//! * **Node animation without a skin** (BoxAnimated): a rigid character. Every animated node and all of
//!   its ancestors become joints; each mesh is bound with weight 1 to the joint of its own node or of
//!   its nearest ancestor that is one, else to an added static root joint.
//! * **No skin, no animation**: a static character on [`Skeleton::single`].
//! * A mesh node without a skin in a skinned file is bound rigidly like the above (and warned about).
//!
//! # Model space
//! DESIGN.md: positions are in the scene's root space. For a skinned mesh the spec ignores the mesh
//! node's own and parent transforms, and a vertex `p` is drawn at `sum_j w_j G_j B_j p` (G: the joint's
//! global transform with all its ancestors, B: its inverse bind matrix). With `M = G_r B_r` for the
//! skin's root joint `r` (the mesh's placement at bind time), the importer stores `p' = M p` and
//! `B'_j = B_j M^-1`: `G_j B'_j p' = G_j B_j p` exactly, for every pose, and the stored rest mesh is the
//! bind shape standing in the scene (CesiumMan Y-up). For a rigid binding to joint `j` of a mesh on node
//! `n` it stores `p' = B_j^-1 G_j^-1 G_n p`. A transform that mirrors (negative determinant) also
//! reverses the winding so that front faces stay counter-clockwise.
//!
//! # Fixed and counted (warnings), not refused
//! Skin weights that do not sum to 1 (renormalized), more than 4 influences (JOINTS_1/WEIGHTS_1: the 4
//! largest kept), negative weights, vertices without weight, missing or zero normals (flat normals, the
//! spec's rule), lines and points (skipped), morph targets (ignored), channels that drive nodes that are
//! not joints or morph weights (ignored), repeated key times (dropped), undecodable textures (base
//! colour only).
//!
//! # Flat shading
//! A primitive without normals gets the face normal at each corner (its vertices split per face; the
//! seam table keeps them one surface). [`SourceMesh::flat_shaded`] is set only when EVERY primitive is
//! flat; when some primitives have normals and others not, the flat ones keep their per-face normals
//! but the mesh is not marked flat (a warning says so), because the flag is per character.

use std::collections::{BTreeSet, HashMap};
use std::path::{Path, PathBuf};

use ::gltf::accessor::{DataType, Dimensions};
use ::gltf::animation::util::ReadOutputs;
use ::gltf::animation::Property;
use ::gltf::mesh::Mode;
use ::gltf::texture::WrappingMode;
use ::gltf::{Accessor, Document};
use glam::{Mat3, Mat4, Quat, Vec2, Vec3};

use super::{decode_texture, face_normal, stem, ImportReport};
use crate::character::Character;
use crate::clip::{Channel, ChannelTarget, Clip, Interpolation};
use crate::error::{CoreError, Result};
use crate::material::{Material, Texture, WrapMode};
use crate::mesh::{SourceMesh, MAX_INFLUENCES};
use crate::seam::{rebuild, Corner};
use crate::skeleton::{Skeleton, Transform};
use crate::validate::{MAX_JOINTS, WEIGHT_SUM_TOLERANCE};

/// The buffers of a file, as `gltf::import_buffers` returns them.
type Buffers = [::gltf::buffer::Data];

/// Loads a `.glb` or `.gltf` file as a character. Not validated: [`super::load`] does that.
pub fn load(path: &Path) -> Result<Character> {
    let bytes = std::fs::read(path).map_err(|source| CoreError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let (document, blob) = parse(&bytes).map_err(|e| CoreError::format(path, e))?;
    let mut report = ImportReport::new();
    check_extensions(&document, &mut report).map_err(|e| CoreError::format(path, e))?;
    check_animation_targets(&document).map_err(|e| CoreError::format(path, e))?;
    let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
    let buffers = ::gltf::import_buffers(&document, Some(&dir), blob).map_err(|e| {
        let what = match e {
            ::gltf::Error::Io(io) => missing_buffer_file(&document, &dir)
                .unwrap_or_else(|| format!("cannot read a buffer file: {io}")),
            other => format!("cannot load buffers: {}", describe(&other)),
        };
        CoreError::format(path, what)
    })?;
    Importer {
        path,
        dir,
        doc: &document,
        buffers: &buffers,
        report,
    }
    .run()
}

/// Parses and validates the document. The `gltf` crate's validation itself indexes the accessors with
/// a primitive's POSITION index before checking it, so attribute indices are checked first.
fn parse(bytes: &[u8]) -> std::result::Result<(Document, Option<Vec<u8>>), String> {
    let ::gltf::Gltf { document, blob } =
        ::gltf::Gltf::from_slice_without_validation(bytes).map_err(|e| describe(&e))?;
    let json = document.into_json();
    let accessors = json.accessors.len();
    for (m, mesh) in json.meshes.iter().enumerate() {
        for (p, prim) in mesh.primitives.iter().enumerate() {
            if let Some(i) = prim.attributes.values().find(|i| i.value() >= accessors) {
                return Err(format!(
                    "mesh {m} primitive {p}: an attribute names accessor {}, but the file has {accessors}",
                    i.value()
                ));
            }
        }
    }
    let document = Document::from_json(json).map_err(|e| describe(&e))?;
    Ok((document, blob))
}

/// A clearer message for the errors of the `gltf` crate.
fn describe(e: &::gltf::Error) -> String {
    match e {
        ::gltf::Error::Binary(b) => format!("not a valid GLB (binary glTF) file: {b}"),
        ::gltf::Error::Deserialize(j) => format!("not valid glTF JSON: {j}"),
        ::gltf::Error::Validation(_) => format!("{e}"),
        ::gltf::Error::BufferLength {
            buffer,
            expected,
            actual,
        } => format!(
            "buffer {buffer} should hold {expected} bytes but only {actual} are there (truncated file?)"
        ),
        ::gltf::Error::MissingBlob => {
            "the GLB has no binary chunk, but buffer 0 refers to it (truncated file?)".into()
        }
        ::gltf::Error::Io(io) => format!("cannot read a file it refers to: {io}"),
        ::gltf::Error::Base64(b) => format!("bad base64 in a data: URI: {b}"),
        ::gltf::Error::UnsupportedScheme => "a URI has an unsupported scheme".into(),
        other => other.to_string(),
    }
}

/// Names the external buffer file that cannot be read (the `gltf` crate's error does not).
fn missing_buffer_file(doc: &Document, dir: &Path) -> Option<String> {
    doc.buffers().find_map(|b| match b.source() {
        ::gltf::buffer::Source::Uri(uri) if !uri.starts_with("data:") => {
            let file = dir.join(percent_decode(uri));
            std::fs::metadata(&file).err().map(|e| {
                format!(
                    "buffer {} refers to {uri}, which cannot be read: {e}",
                    b.index()
                )
            })
        }
        _ => None,
    })
}

/// The `gltf` crate's validation leaves animation channel targets unchecked, and its accessors
/// panic on a bad node index or path: check them first.
fn check_animation_targets(doc: &Document) -> std::result::Result<(), String> {
    let nodes = doc.nodes().len();
    for (a, anim) in doc.as_json().animations.iter().enumerate() {
        for (c, ch) in anim.channels.iter().enumerate() {
            let node = ch.target.node.value();
            if node >= nodes {
                return Err(format!(
                    "animation {a} channel {c} targets node {node}, but the file has {nodes} nodes"
                ));
            }
            if !matches!(ch.target.path, ::gltf::json::validation::Checked::Valid(_)) {
                return Err(format!(
                    "animation {a} channel {c} has an unknown target path"
                ));
            }
        }
    }
    Ok(())
}

/// Required extensions that change how data must be read are refused; harmless ones are ignored.
fn check_extensions(doc: &Document, report: &mut ImportReport) -> std::result::Result<(), String> {
    for ext in doc.extensions_required() {
        let harmless = ext.starts_with("KHR_materials_")
            || matches!(
                ext,
                "KHR_texture_transform" | "KHR_lights_punctual" | "KHR_xmp_json_ld"
            );
        if !harmless {
            return Err(format!(
                "requires the glTF extension {ext}, which crowd cannot read"
            ));
        }
        report.warn(format!("ignored the required extension {ext}"));
    }
    Ok(())
}

/// The node hierarchy with rest transforms.
struct Nodes {
    parent: Vec<Option<usize>>,
    rest: Vec<Transform>,
    global: Vec<Mat4>,
    in_scene: Vec<bool>,
    names: Vec<Option<String>>,
    /// Nodes whose matrix has no rotation-and-scale decomposition (they cannot be joints).
    bad_trs: Vec<bool>,
}

/// How the vertices of one mesh node are bound.
#[derive(Clone)]
enum Binding {
    /// By the node's skin: file joint slot -> skeleton joint, and the vertex transform `M`.
    Skin { slots: Vec<u32>, transform: Mat4 },
    /// Rigidly, weight 1 on one joint, vertices transformed into the bind shape.
    Rigid { joint: u32, transform: Mat4 },
}

/// The skeleton, the joint of every node that is one, and the binding of every mesh node.
struct Rig {
    skeleton: Skeleton,
    joint_of_node: Vec<Option<u32>>,
    /// Skinned rigs: the binding of each skin used, by skin index.
    skins: HashMap<usize, Binding>,
    /// The binding of each mesh node, by node index.
    bindings: HashMap<usize, Binding>,
    /// Rigid rigs: how many nodes the animations drive.
    animated_nodes: usize,
}

/// The columns of one JOINTS_n/WEIGHTS_n pair.
type InfluenceSet = (Vec<[u16; 4]>, Vec<[f32; 4]>);

/// One vertex's joints and weights.
type Influences = ([u16; MAX_INFLUENCES], [f32; MAX_INFLUENCES]);

/// The attributes of one primitive, read and checked.
struct PrimData {
    positions: Vec<Vec3>,
    normals: Option<Vec<Vec3>>,
    uvs: Option<Vec<Vec2>>,
    influences: Vec<Influences>,
    triangles: Vec<[u32; 3]>,
}

/// Counts of the fixes made while reading primitives.
#[derive(Default)]
struct Fixes {
    renormalized: usize,
    min_sum: f32,
    over_four: usize,
    negative: usize,
    unweighted: usize,
    bad_normals: usize,
    degenerate_flat: usize,
    non_triangles: usize,
    morph_prims: usize,
    dropped_indices: usize,
    missing_uv_sets: usize,
}

struct Importer<'a> {
    path: &'a Path,
    dir: PathBuf,
    doc: &'a Document,
    buffers: &'a Buffers,
    report: ImportReport,
}

impl<'a> Importer<'a> {
    fn err(&self, what: impl Into<String>) -> CoreError {
        CoreError::format(self.path, what)
    }

    fn limit(&self, what: String) -> CoreError {
        CoreError::Limit {
            context: self.path.display().to_string(),
            what,
            limit: MAX_JOINTS as u64,
        }
    }

    fn run(mut self) -> Result<Character> {
        let nodes = self.nodes()?;
        let mesh_nodes: Vec<usize> = self
            .doc
            .nodes()
            .filter(|n| nodes.in_scene[n.index()] && n.mesh().is_some())
            .map(|n| n.index())
            .collect();
        if mesh_nodes.is_empty() {
            return Err(self.err("the scene has no mesh nodes: nothing to import"));
        }
        let mut rig = self.rig(&nodes, &mesh_nodes)?;
        let (mesh, materials, source_vertices) = self.meshes(&mesh_nodes, &mut rig)?;
        let clips = self.clips(&rig)?;
        Ok(Character {
            name: stem(self.path),
            mesh,
            skeleton: rig.skeleton,
            clips,
            materials,
            warnings: self.report.into_warnings(),
            source_vertices,
        })
    }

    // ---- nodes -------------------------------------------------------------------------------

    fn nodes(&self) -> Result<Nodes> {
        let n = self.doc.nodes().len();
        let mut parent = vec![None; n];
        let mut rest = Vec::with_capacity(n);
        let mut local = Vec::with_capacity(n);
        let mut names = Vec::with_capacity(n);
        let mut bad_trs = Vec::with_capacity(n);
        for node in self.doc.nodes() {
            let i = node.index();
            for child in node.children() {
                let c = child.index();
                if c == i {
                    return Err(self.err(format!("node {i} lists itself as its child")));
                }
                if let Some(p) = parent[c] {
                    return Err(self.err(format!("node {c} has two parents, nodes {p} and {i}")));
                }
                parent[c] = Some(i);
            }
            let (t, r, s) = node.transform().decomposed();
            let q = Quat::from_array(r);
            let (t, s) = (Vec3::from(t), Vec3::from(s));
            let valid = t.is_finite() && s.is_finite() && q.is_finite() && q.length() > 1e-6;
            let trs = Transform {
                translation: t,
                rotation: if valid { q.normalize() } else { Quat::IDENTITY },
                scale: s,
            };
            // Keep a node's own matrix (it may shear); TRS nodes use the TRS that poses will use.
            let m = match node.transform() {
                ::gltf::scene::Transform::Matrix { matrix } => Mat4::from_cols_array_2d(&matrix),
                _ if valid => trs.matrix(),
                _ => Mat4::NAN,
            };
            if !m.is_finite() {
                return Err(self.err(format!(
                    "node {i} has an invalid transform (not finite, or a zero rotation)"
                )));
            }
            // A matrix that does not decompose (zero scale) is fine for a plain node, not a joint.
            bad_trs.push(!valid);
            rest.push(trs);
            local.push(m);
            names.push(node.name().filter(|s| !s.is_empty()).map(str::to_string));
        }
        // Globals: walk up to the nearest computed ancestor (or a root), then fold back down. Every
        // node has at most one parent, so a walk longer than n can only be a cycle.
        let mut global: Vec<Option<Mat4>> = vec![None; n];
        for i in 0..n {
            if global[i].is_some() {
                continue;
            }
            let mut chain = vec![i];
            let mut k = i;
            while let Some(p) = parent[k].filter(|&p| global[p].is_none()) {
                if chain.len() > n {
                    return Err(self.err(format!("node {i} is in a parent cycle")));
                }
                chain.push(p);
                k = p;
            }
            let mut g = parent[k].and_then(|p| global[p]).unwrap_or(Mat4::IDENTITY);
            for &c in chain.iter().rev() {
                g *= local[c];
                global[c] = Some(g);
            }
        }
        let global: Vec<Mat4> = global
            .into_iter()
            .map(|g| g.unwrap_or(Mat4::IDENTITY))
            .collect();
        let roots: Vec<usize> = match self
            .doc
            .default_scene()
            .or_else(|| self.doc.scenes().next())
        {
            Some(scene) => scene.nodes().map(|n| n.index()).collect(),
            None => (0..n).filter(|&i| parent[i].is_none()).collect(),
        };
        let mut in_scene = vec![false; n];
        let mut stack = roots;
        while let Some(i) = stack.pop() {
            if !std::mem::replace(&mut in_scene[i], true) {
                if let Some(node) = self.doc.nodes().nth(i) {
                    stack.extend(node.children().map(|c| c.index()));
                }
            }
        }
        Ok(Nodes {
            parent,
            rest,
            global,
            in_scene,
            names,
            bad_trs,
        })
    }

    // ---- skeleton ------------------------------------------------------------------------------

    fn rig(&mut self, nodes: &Nodes, mesh_nodes: &[usize]) -> Result<Rig> {
        let skins: BTreeSet<usize> = mesh_nodes
            .iter()
            .filter_map(|&i| self.doc.nodes().nth(i)?.skin().map(|s| s.index()))
            .collect();
        let mut rig = if !skins.is_empty() {
            self.skinned_rig(nodes, &skins)?
        } else {
            self.node_animation_rig(nodes)?
        };
        // Mesh nodes without a skin: bound rigidly to their nearest joint, or to a static root joint.
        let (mut to_joint, mut to_static) = (0usize, 0usize);
        let mut static_j = None;
        for &n in mesh_nodes {
            let skin = self.doc.nodes().nth(n).and_then(|x| x.skin());
            if let Some(b) = skin.and_then(|s| rig.skins.get(&s.index())) {
                rig.bindings.insert(n, b.clone());
                continue;
            }
            let mut k = Some(n);
            let mut joint = None;
            while let Some(i) = k {
                if let Some(j) = rig.joint_of_node[i] {
                    joint = Some((j, i));
                    break;
                }
                k = nodes.parent[i];
            }
            let binding = match joint {
                Some((j, jn)) => {
                    to_joint += 1;
                    let ib = rig.skeleton.inverse_bind[j as usize];
                    Binding::Rigid {
                        joint: j,
                        transform: inverse_or_identity(ib)
                            * inverse_or_identity(nodes.global[jn])
                            * nodes.global[n],
                    }
                }
                None => {
                    to_static += 1;
                    let joint = *static_j.get_or_insert_with(|| static_joint(&mut rig.skeleton));
                    Binding::Rigid {
                        joint,
                        transform: nodes.global[n],
                    }
                }
            };
            rig.bindings.insert(n, binding);
        }
        if skins.is_empty() && rig.animated_nodes > 0 {
            self.report.warn(format!(
                "no skin: node animation loaded as a rigid character with {} joints (the {} animated nodes, their ancestors{}); each mesh is bound with weight 1 to its node's joint or its nearest ancestor's",
                rig.skeleton.joint_count(),
                rig.animated_nodes,
                if to_static > 0 { ", and a static root for meshes outside them" } else { "" }
            ));
        }
        if !skins.is_empty() {
            self.report.warn_count(to_joint, |c| {
                format!("{c} mesh nodes without a skin were bound rigidly to their parent joint")
            });
            self.report.warn_count(to_static, |c| {
                format!("{c} mesh nodes without a skin and outside the skeleton were bound to a static root joint")
            });
        }
        if rig.skeleton.joint_count() > MAX_JOINTS {
            return Err(self.limit(format!(
                "the skeleton's joint count {}",
                rig.skeleton.joint_count()
            )));
        }
        Ok(rig)
    }

    fn skinned_rig(&mut self, nodes: &Nodes, skins: &BTreeSet<usize>) -> Result<Rig> {
        let n = nodes.parent.len();
        let mut joint_of_node: Vec<Option<u32>> = vec![None; n];
        let mut joint_nodes: Vec<usize> = Vec::new();
        let mut per_skin = Vec::new();
        for &s in skins {
            let Some(skin) = self.doc.skins().nth(s) else {
                continue;
            };
            let joints: Vec<usize> = skin.joints().map(|j| j.index()).collect();
            if joints.is_empty() {
                return Err(self.err(format!("skin {s} has no joints")));
            }
            if joints.len() > MAX_JOINTS {
                return Err(self.limit(format!("skin {s}'s joint count {}", joints.len())));
            }
            let mut seen = BTreeSet::new();
            for &j in &joints {
                if !seen.insert(j) {
                    return Err(self.err(format!("skin {s} lists node {j} twice")));
                }
                if joint_of_node[j].is_none() {
                    joint_of_node[j] = Some(joint_nodes.len() as u32);
                    joint_nodes.push(j);
                }
            }
            let ibms = match skin.inverse_bind_matrices() {
                Some(acc) => {
                    let what = format!("skin {s} inverse bind matrices");
                    self.check_accessor(&acc, &[Dimensions::Mat4], &[DataType::F32], &what)?;
                    let m: Vec<Mat4> = skin
                        .reader(|b| self.buffers.get(b.index()).map(|d| d.0.as_slice()))
                        .read_inverse_bind_matrices()
                        .ok_or_else(|| self.err(format!("{what}: no data")))?
                        .map(|m| Mat4::from_cols_array_2d(&m))
                        .collect();
                    if m.len() < joints.len() {
                        return Err(self.err(format!(
                            "{what}: {} matrices for {} joints",
                            m.len(),
                            joints.len()
                        )));
                    }
                    if let Some(k) = m.iter().position(|m| !m.is_finite()) {
                        return Err(self.err(format!("{what}: matrix {k} is not finite")));
                    }
                    m
                }
                // The spec: without inverse bind matrices, each is the identity.
                None => vec![Mat4::IDENTITY; joints.len()],
            };
            per_skin.push((s, joints, ibms));
        }
        // Non-joint nodes between two joints become joints too, or their transforms would be lost.
        for j in joint_nodes.clone() {
            let mut chain: Vec<usize> = Vec::new();
            let mut k = nodes.parent[j];
            while let Some(p) = k {
                if joint_of_node[p].is_some() {
                    for &c in &chain {
                        if joint_of_node[c].is_none() {
                            joint_of_node[c] = Some(joint_nodes.len() as u32);
                            joint_nodes.push(c);
                        }
                    }
                    break;
                }
                chain.push(p);
                k = nodes.parent[p];
            }
        }
        if joint_nodes.len() > MAX_JOINTS {
            return Err(self.limit(format!(
                "the skeleton's joint count {} (skins and the nodes between their joints)",
                joint_nodes.len()
            )));
        }
        let mut skeleton = self.skeleton_of(nodes, &joint_nodes, &joint_of_node)?;
        // Bind matrices of the skins, rebased on each skin's bind placement M (see the module doc).
        let mut bound_by: Vec<Option<usize>> = vec![None; joint_nodes.len()];
        let mut skin_bindings = HashMap::new();
        for (s, joints, ibms) in per_skin {
            let set: BTreeSet<usize> = joints.iter().copied().collect();
            let root = joints
                .iter()
                .position(|j| nodes.parent[*j].is_none_or(|p| !set.contains(&p)))
                .unwrap_or(0);
            let mut m = nodes.global[joints[root]] * ibms[root];
            if !(m.is_finite() && m.determinant().abs() > 1e-12) {
                self.report.warn(format!(
                    "skin {s}: the bind placement of its root joint is singular; mesh left in its own space"
                ));
                m = Mat4::IDENTITY;
            }
            let m_inv = m.inverse();
            let mut slots = Vec::with_capacity(joints.len());
            for (k, &node) in joints.iter().enumerate() {
                let j = joint_of_node[node].unwrap_or(0) as usize;
                let ib = ibms[k] * m_inv;
                match bound_by[j] {
                    Some(other) => {
                        let old = skeleton.inverse_bind[j];
                        let scale = old
                            .to_cols_array()
                            .iter()
                            .fold(1.0f32, |a, x| a.max(x.abs()));
                        let diff = (old - ib)
                            .to_cols_array()
                            .iter()
                            .fold(0.0f32, |a, x| a.max(x.abs()));
                        if diff > 1e-4 * scale {
                            return Err(self.err(format!(
                                "skins {other} and {s} bind joint {} (node {node}) differently; crowd merges every skin of a file into one skeleton and cannot merge these",
                                skeleton.names[j]
                            )));
                        }
                    }
                    None => {
                        skeleton.inverse_bind[j] = ib;
                        bound_by[j] = Some(s);
                    }
                }
                slots.push(j as u32);
            }
            skin_bindings.insert(
                s,
                Binding::Skin {
                    slots,
                    transform: m,
                },
            );
        }
        if skins.len() > 1 {
            self.report.warn(format!(
                "merged {} skins into one skeleton of {} joints",
                skins.len(),
                skeleton.joint_count()
            ));
        }
        Ok(Rig {
            skeleton,
            joint_of_node,
            skins: skin_bindings,
            bindings: HashMap::new(),
            animated_nodes: 0,
        })
    }

    /// No skin: every animated node of the scene and its ancestors become joints.
    fn node_animation_rig(&mut self, nodes: &Nodes) -> Result<Rig> {
        let n = nodes.parent.len();
        let mut is_joint = vec![false; n];
        let mut animated = BTreeSet::new();
        for anim in self.doc.animations() {
            for ch in anim.channels() {
                let node = ch.target().node().index();
                if ch.target().property() == Property::MorphTargetWeights || !nodes.in_scene[node] {
                    continue;
                }
                animated.insert(node);
                let mut k = Some(node);
                while let Some(i) = k {
                    is_joint[i] = true;
                    k = nodes.parent[i];
                }
            }
        }
        let joint_nodes: Vec<usize> = (0..n).filter(|&i| is_joint[i]).collect();
        if joint_nodes.len() > MAX_JOINTS {
            return Err(self.limit(format!(
                "the joint count {} (animated nodes and their ancestors)",
                joint_nodes.len()
            )));
        }
        let mut joint_of_node = vec![None; n];
        for (j, &i) in joint_nodes.iter().enumerate() {
            joint_of_node[i] = Some(j as u32);
        }
        let skeleton = self.skeleton_of(nodes, &joint_nodes, &joint_of_node)?;
        Ok(Rig {
            skeleton,
            joint_of_node,
            skins: HashMap::new(),
            bindings: HashMap::new(),
            animated_nodes: animated.len(),
        })
    }

    /// Names, parents, rest transforms, root parents of the given joint nodes; inverse binds are the
    /// inverse rest globals (callers replace them for skin joints).
    fn skeleton_of(
        &self,
        nodes: &Nodes,
        joint_nodes: &[usize],
        joint_of_node: &[Option<u32>],
    ) -> Result<Skeleton> {
        let mut sk = Skeleton::default();
        for (j, &i) in joint_nodes.iter().enumerate() {
            if nodes.bad_trs[i] {
                return Err(self.err(format!(
                    "node {i} is a joint but its matrix does not decompose into translation, rotation and scale"
                )));
            }
            sk.names.push(
                nodes.names[i]
                    .clone()
                    .unwrap_or_else(|| format!("joint_{j}")),
            );
            let parent_joint = nodes.parent[i].and_then(|p| joint_of_node[p]);
            sk.parents.push(parent_joint);
            sk.rest.push(nodes.rest[i]);
            sk.inverse_bind.push(inverse_or_identity(nodes.global[i]));
            sk.root_parent.push(match (parent_joint, nodes.parent[i]) {
                (None, Some(p)) => nodes.global[p],
                _ => Mat4::IDENTITY,
            });
        }
        Ok(sk)
    }

    // ---- meshes --------------------------------------------------------------------------------

    fn meshes(
        &mut self,
        mesh_nodes: &[usize],
        rig: &mut Rig,
    ) -> Result<(SourceMesh, Vec<Material>, usize)> {
        // Source vertex numbering: triangle primitives counted through meshes and primitives in file
        // order, each once however many nodes use it.
        let mut jobs = Vec::new();
        let mut used = BTreeSet::new();
        let mut fixes = Fixes {
            min_sum: f32::INFINITY,
            ..Default::default()
        };
        for &n in mesh_nodes {
            let Some(node) = self.doc.nodes().nth(n) else {
                continue;
            };
            let Some(mesh) = node.mesh() else { continue };
            let Some(binding) = rig.bindings.get(&n).cloned() else {
                continue;
            };
            for prim in mesh.primitives() {
                if matches!(
                    prim.mode(),
                    Mode::Points | Mode::Lines | Mode::LineLoop | Mode::LineStrip
                ) {
                    fixes.non_triangles += 1;
                    continue;
                }
                used.insert((mesh.index(), prim.index()));
                jobs.push((mesh.index(), prim.index(), binding.clone()));
            }
        }
        if jobs.is_empty() {
            return Err(self.err(format!(
                "no triangles to import: all {} primitives are points or lines",
                fixes.non_triangles
            )));
        }
        let mut base = HashMap::new();
        let mut source_vertices = 0usize;
        for &(m, p) in &used {
            base.insert((m, p), source_vertices);
            let count = self
                .doc
                .meshes()
                .nth(m)
                .and_then(|mesh| mesh.primitives().nth(p))
                .and_then(|prim| prim.get(&::gltf::Semantic::Positions))
                .map(|a| a.count())
                .unwrap_or(0);
            source_vertices += count;
        }
        if source_vertices > u32::MAX as usize / 2 {
            return Err(self.err(format!("{source_vertices} vertices is too many")));
        }

        let mut materials: Vec<Option<usize>> = Vec::new();
        let mut corners = Vec::new();
        let (mut flat_prims, mut smooth_prims, mut uv_prims) = (0usize, 0usize, 0usize);
        for (m, p, binding) in jobs {
            let Some(mesh) = self.doc.meshes().nth(m) else {
                continue;
            };
            let Some(prim) = mesh.primitives().nth(p) else {
                continue;
            };
            let what = match mesh.name() {
                Some(name) => format!("mesh {m} ({name}) primitive {p}"),
                None => format!("mesh {m} primitive {p}"),
            };
            let mat_index = prim.material().index();
            let material = match materials.iter().position(|x| *x == mat_index) {
                Some(k) => k as u32,
                None => {
                    materials.push(mat_index);
                    (materials.len() - 1) as u32
                }
            };
            let uv_set = prim
                .material()
                .pbr_metallic_roughness()
                .base_color_texture()
                .map(|t| t.tex_coord())
                .unwrap_or(0);
            let data = self.read_primitive(&prim, &what, &binding, uv_set, &mut fixes)?;
            if prim.morph_targets().len() > 0 {
                fixes.morph_prims += 1;
            }
            if data.normals.is_some() {
                smooth_prims += 1;
            } else {
                flat_prims += 1;
            }
            if data.uvs.is_some() {
                uv_prims += 1;
            }
            let transform = match &binding {
                Binding::Skin { transform, .. } | Binding::Rigid { transform, .. } => *transform,
            };
            self.push_corners(
                &data,
                transform,
                material,
                base[&(m, p)] as u32,
                &mut corners,
                &mut fixes,
            );
        }
        self.report_fixes(&fixes, flat_prims, smooth_prims);

        if corners.is_empty() {
            return Err(self
                .err("no triangles to import: the triangle primitives have fewer than 3 indices"));
        }
        let mut mesh = rebuild(&corners).map_err(|e| self.err(e.to_string()))?;
        mesh.flat_shaded = smooth_prims == 0;
        mesh.has_uvs = uv_prims > 0;
        if rig.skeleton.joint_count() == 0 {
            rig.skeleton = Skeleton::single();
        }
        let materials = self.materials(&materials);
        Ok((mesh, materials, source_vertices))
    }

    fn report_fixes(&mut self, f: &Fixes, flat_prims: usize, smooth_prims: usize) {
        let min_sum = f.min_sum;
        let r = &mut self.report;
        r.warn_count(f.renormalized, |n| {
            format!("renormalized skin weights of {n} vertices whose weights did not sum to 1 (smallest sum {min_sum:.3})")
        });
        r.warn_count(f.over_four, |n| {
            format!("{n} vertices had more than 4 influences: kept the 4 largest and renormalized")
        });
        r.warn_count(f.negative, |n| {
            format!("{n} vertices had negative skin weights, set to 0")
        });
        r.warn_count(f.unweighted, |n| {
            format!(
                "{n} vertices had no skin weight: bound with weight 1 to their first listed joint"
            )
        });
        r.warn_count(f.bad_normals, |n| {
            format!("{n} vertex normals were zero or not finite: replaced by their face's normal")
        });
        r.warn_count(f.degenerate_flat, |n| {
            format!("{n} triangles without area were given the normal +Y")
        });
        r.warn_count(f.non_triangles, |n| {
            format!("skipped {n} primitives of points or lines: only triangles are imported")
        });
        r.warn_count(f.morph_prims, |n| {
            format!("ignored the morph targets of {n} primitives (morph targets are not supported)")
        });
        r.warn_count(f.dropped_indices, |n| {
            format!("ignored {n} trailing indices that do not make a whole triangle")
        });
        r.warn_count(f.missing_uv_sets, |n| {
            format!("{n} primitives lack the texture coordinate set their material's texture uses")
        });
        if flat_prims > 0 && smooth_prims == 0 {
            r.warn(format!(
                "no normals in the file: flat normals made for all {flat_prims} primitives, and the mesh is flat-shaded"
            ));
        } else if flat_prims > 0 {
            r.warn(format!(
                "{flat_prims} primitives have no normals and got flat per-face normals; the others have normals, so the mesh is not marked flat-shaded"
            ));
        }
    }

    /// Reads and checks one primitive's attributes, skin and triangles.
    fn read_primitive(
        &self,
        prim: &::gltf::Primitive,
        what: &str,
        binding: &Binding,
        uv_set: u32,
        fixes: &mut Fixes,
    ) -> Result<PrimData> {
        use ::gltf::Semantic;
        let reader = prim.reader(|b| self.buffers.get(b.index()).map(|d| d.0.as_slice()));
        let no_data = |attr: &str| self.err(format!("{what}: {attr} has no readable data"));

        let pos_acc = prim
            .get(&Semantic::Positions)
            .ok_or_else(|| self.err(format!("{what}: no POSITION attribute")))?;
        self.check_accessor(
            &pos_acc,
            &[Dimensions::Vec3],
            &[DataType::F32],
            &format!("{what} POSITION"),
        )?;
        let positions: Vec<Vec3> = reader
            .read_positions()
            .ok_or_else(|| no_data("POSITION"))?
            .map(Vec3::from)
            .collect();
        let count = positions.len();
        if let Some(i) = positions.iter().position(|p| !p.is_finite()) {
            return Err(self.err(format!(
                "{what}: vertex {i} has a non-finite position {}",
                positions[i]
            )));
        }
        let same_count = |acc: &Accessor, attr: &str| -> Result<()> {
            if acc.count() != count {
                return Err(self.err(format!(
                    "{what}: {attr} has {} entries for {count} positions",
                    acc.count()
                )));
            }
            Ok(())
        };

        let normals = match prim.get(&Semantic::Normals) {
            Some(acc) => {
                self.check_accessor(
                    &acc,
                    &[Dimensions::Vec3],
                    &[DataType::F32],
                    &format!("{what} NORMAL"),
                )?;
                same_count(&acc, "NORMAL")?;
                Some(
                    reader
                        .read_normals()
                        .ok_or_else(|| no_data("NORMAL"))?
                        .map(Vec3::from)
                        .collect::<Vec<_>>(),
                )
            }
            None => None,
        };

        let uvs = match prim.get(&Semantic::TexCoords(uv_set)) {
            Some(acc) => {
                let attr = format!("TEXCOORD_{uv_set}");
                self.check_accessor(
                    &acc,
                    &[Dimensions::Vec2],
                    &[DataType::F32, DataType::U8, DataType::U16],
                    &format!("{what} {attr}"),
                )?;
                same_count(&acc, &attr)?;
                let uv: Vec<Vec2> = reader
                    .read_tex_coords(uv_set)
                    .ok_or_else(|| no_data(&attr))?
                    .into_f32()
                    .map(Vec2::from)
                    .collect();
                if let Some(i) = uv.iter().position(|t| !t.is_finite()) {
                    return Err(self.err(format!(
                        "{what}: vertex {i} has a non-finite texture coordinate"
                    )));
                }
                Some(uv)
            }
            None => {
                let textured = prim
                    .material()
                    .pbr_metallic_roughness()
                    .base_color_texture()
                    .is_some();
                if textured {
                    fixes.missing_uv_sets += 1;
                }
                None
            }
        };

        let influences = match binding {
            Binding::Rigid { joint, .. } => {
                vec![([*joint as u16, 0, 0, 0], [1.0, 0.0, 0.0, 0.0]); count]
            }
            Binding::Skin { slots, .. } => self.read_skin(prim, what, count, slots, fixes)?,
        };

        let indices: Vec<u32> = match prim.indices() {
            Some(acc) => {
                self.check_accessor(
                    &acc,
                    &[Dimensions::Scalar],
                    &[DataType::U8, DataType::U16, DataType::U32],
                    &format!("{what} indices"),
                )?;
                let idx: Vec<u32> = reader
                    .read_indices()
                    .ok_or_else(|| no_data("indices"))?
                    .into_u32()
                    .collect();
                if let Some(k) = idx.iter().position(|&i| i as usize >= count) {
                    return Err(self.err(format!(
                        "{what}: index {k} is {}, out of range for its {count} vertices",
                        idx[k]
                    )));
                }
                idx
            }
            // The spec: without indices, the vertices are used in order.
            None => (0..count as u32).collect(),
        };
        let triangles = match prim.mode() {
            Mode::TriangleStrip => (2..indices.len())
                .map(|i| {
                    let (a, b, c) = (indices[i - 2], indices[i - 1], indices[i]);
                    if i % 2 == 0 {
                        [a, b, c]
                    } else {
                        [b, a, c]
                    }
                })
                .filter(|t| t[0] != t[1] && t[1] != t[2] && t[0] != t[2])
                .collect(),
            Mode::TriangleFan => (2..indices.len())
                .map(|i| [indices[0], indices[i - 1], indices[i]])
                .filter(|t| t[0] != t[1] && t[1] != t[2] && t[0] != t[2])
                .collect(),
            _ => {
                fixes.dropped_indices += indices.len() % 3;
                indices
                    .chunks_exact(3)
                    .map(|t| [t[0], t[1], t[2]])
                    .collect()
            }
        };
        Ok(PrimData {
            positions,
            normals,
            uvs,
            influences,
            triangles,
        })
    }

    /// Every JOINTS_n/WEIGHTS_n set, merged per vertex to the 4 largest influences, renormalized and
    /// mapped to skeleton joints.
    fn read_skin(
        &self,
        prim: &::gltf::Primitive,
        what: &str,
        count: usize,
        slots: &[u32],
        fixes: &mut Fixes,
    ) -> Result<Vec<Influences>> {
        use ::gltf::Semantic;
        let reader = prim.reader(|b| self.buffers.get(b.index()).map(|d| d.0.as_slice()));
        // One (joints, weights) pair of columns per JOINTS_n/WEIGHTS_n set.
        let mut sets: Vec<InfluenceSet> = Vec::new();
        for set in 0u32.. {
            let (Some(ja), Some(wa)) = (
                prim.get(&Semantic::Joints(set)),
                prim.get(&Semantic::Weights(set)),
            ) else {
                break;
            };
            let jn = format!("{what} JOINTS_{set}");
            let wn = format!("{what} WEIGHTS_{set}");
            self.check_accessor(
                &ja,
                &[Dimensions::Vec4],
                &[DataType::U8, DataType::U16],
                &jn,
            )?;
            self.check_accessor(
                &wa,
                &[Dimensions::Vec4],
                &[DataType::F32, DataType::U8, DataType::U16],
                &wn,
            )?;
            for (acc, name) in [(&ja, &jn), (&wa, &wn)] {
                if acc.count() != count {
                    return Err(self.err(format!(
                        "{name} has {} entries for {count} positions",
                        acc.count()
                    )));
                }
            }
            let j: Vec<[u16; 4]> = reader
                .read_joints(set)
                .ok_or_else(|| self.err(format!("{jn}: no readable data")))?
                .into_u16()
                .collect();
            let w: Vec<[f32; 4]> = reader
                .read_weights(set)
                .ok_or_else(|| self.err(format!("{wn}: no readable data")))?
                .into_f32()
                .collect();
            sets.push((j, w));
        }
        if sets.is_empty() {
            return Err(self.err(format!(
                "{what}: its node has a skin but the primitive has no JOINTS_0/WEIGHTS_0"
            )));
        }
        let mut out = Vec::with_capacity(count);
        let mut pairs: Vec<(u16, f32)> = Vec::with_capacity(4 * sets.len());
        for v in 0..count {
            pairs.clear();
            let mut negative = false;
            for (js, ws) in &sets {
                for k in 0..4 {
                    let w = ws[v][k];
                    if !w.is_finite() {
                        return Err(
                            self.err(format!("{what}: vertex {v} has a non-finite skin weight"))
                        );
                    }
                    if w < 0.0 {
                        negative = true;
                        continue;
                    }
                    if w == 0.0 {
                        continue;
                    }
                    let slot = js[v][k];
                    match pairs.iter_mut().find(|(s, _)| *s == slot) {
                        Some(p) => p.1 += w,
                        None => pairs.push((slot, w)),
                    }
                }
            }
            fixes.negative += negative as usize;
            let sum: f32 = pairs.iter().map(|p| p.1).sum();
            if pairs.is_empty() {
                // Nothing moves this vertex: pin it to the joint its first slot names.
                fixes.unweighted += 1;
                pairs.push((sets[0].0[v][0], 1.0));
            } else if (sum - 1.0).abs() > WEIGHT_SUM_TOLERANCE {
                fixes.renormalized += 1;
                fixes.min_sum = fixes.min_sum.min(sum);
            }
            // Largest first; ties by slot so the result does not depend on file slot order.
            pairs.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
            if pairs.len() > MAX_INFLUENCES {
                fixes.over_four += 1;
                pairs.truncate(MAX_INFLUENCES);
            }
            let kept: f32 = pairs.iter().map(|p| p.1).sum();
            let mut joints = [0u16; MAX_INFLUENCES];
            let mut weights = [0f32; MAX_INFLUENCES];
            for (k, &(slot, w)) in pairs.iter().enumerate() {
                let Some(&j) = slots.get(slot as usize) else {
                    return Err(self.err(format!(
                        "{what}: vertex {v} names joint {slot}, but its skin has {} joints",
                        slots.len()
                    )));
                };
                joints[k] = j as u16;
                weights[k] = w / kept;
            }
            out.push((joints, weights));
        }
        Ok(out)
    }

    /// Appends the primitive's triangles as corners in model space.
    fn push_corners(
        &self,
        data: &PrimData,
        transform: Mat4,
        material: u32,
        base: u32,
        corners: &mut Vec<Corner>,
        fixes: &mut Fixes,
    ) {
        let linear = Mat3::from_mat4(transform);
        let det = linear.determinant();
        let normal_matrix = if det.abs() > 1e-20 && det.is_finite() {
            linear.inverse().transpose()
        } else {
            Mat3::IDENTITY
        };
        let mirrored = det < 0.0;
        let positions: Vec<Vec3> = data
            .positions
            .iter()
            .map(|p| transform.transform_point3(*p))
            .collect();
        corners.reserve(data.triangles.len() * 3);
        for tri in &data.triangles {
            let tri = if mirrored {
                [tri[0], tri[2], tri[1]]
            } else {
                *tri
            };
            let [a, b, c] = tri.map(|i| positions[i as usize]);
            let face = face_normal(a, b, c);
            if face.is_none() && data.normals.is_none() {
                fixes.degenerate_flat += 1;
            }
            let face = face.unwrap_or(Vec3::Y);
            for &i in &tri {
                let i = i as usize;
                let normal = match &data.normals {
                    Some(n) => {
                        let n = (normal_matrix * n[i]).normalize_or_zero();
                        if n.is_finite() && n != Vec3::ZERO {
                            n
                        } else {
                            fixes.bad_normals += 1;
                            face
                        }
                    }
                    None => face,
                };
                let (joints, weights) = data.influences[i];
                corners.push(Corner {
                    position: positions[i],
                    normal,
                    uv: data.uvs.as_ref().map_or(Vec2::ZERO, |uv| uv[i]),
                    material,
                    joints,
                    weights,
                    source: base + i as u32,
                });
            }
        }
    }

    // ---- accessors -----------------------------------------------------------------------------

    /// Refuses an accessor the `gltf` readers would misread or panic on: wrong type, empty, a stride
    /// shorter than an element, or a range beyond its buffer view or buffer.
    fn check_accessor(
        &self,
        acc: &Accessor,
        dims: &[Dimensions],
        types: &[DataType],
        what: &str,
    ) -> Result<()> {
        let a = acc.index();
        if !dims.contains(&acc.dimensions()) || !types.contains(&acc.data_type()) {
            return Err(self.err(format!(
                "{what}: accessor {a} is {:?} of {:?}, expected {:?} of one of {:?}",
                acc.dimensions(),
                acc.data_type(),
                dims,
                types
            )));
        }
        if acc.count() == 0 {
            return Err(self.err(format!("{what}: accessor {a} is empty")));
        }
        let size = acc.size();
        match acc.view() {
            Some(view) => self.check_range(&view, acc.offset(), acc.count(), size, what, a)?,
            None if acc.sparse().is_none() => {
                return Err(self.err(format!("{what}: accessor {a} has no buffer view")))
            }
            None => {}
        }
        if let Some(sparse) = acc.sparse() {
            if sparse.count() == 0 {
                return Err(self.err(format!("{what}: accessor {a} has an empty sparse part")));
            }
            let idx = sparse.indices();
            self.check_range(
                &idx.view(),
                idx.offset(),
                sparse.count(),
                idx.index_type().size(),
                what,
                a,
            )?;
            let values = sparse.values();
            self.check_range(
                &values.view(),
                values.offset(),
                sparse.count(),
                size,
                what,
                a,
            )?;
        }
        Ok(())
    }

    fn check_range(
        &self,
        view: &::gltf::buffer::View,
        offset: usize,
        count: usize,
        size: usize,
        what: &str,
        a: usize,
    ) -> Result<()> {
        let stride = view.stride().unwrap_or(size);
        if stride < size {
            return Err(self.err(format!(
                "{what}: accessor {a} has a stride of {stride} bytes, less than its {size}-byte elements"
            )));
        }
        let end = stride
            .checked_mul(count - 1)
            .and_then(|x| x.checked_add(size))
            .and_then(|x| x.checked_add(offset));
        if end.is_none_or(|end| end > view.length()) {
            return Err(self.err(format!(
                "{what}: accessor {a} reaches past the end of buffer view {}",
                view.index()
            )));
        }
        let buffer = view.buffer().index();
        let len = self.buffers.get(buffer).map_or(0, |d| d.0.len());
        if view
            .offset()
            .checked_add(view.length())
            .is_none_or(|e| e > len)
        {
            return Err(self.err(format!(
                "{what}: buffer view {} reaches past the end of buffer {buffer} ({len} bytes; truncated file?)",
                view.index()
            )));
        }
        Ok(())
    }

    // ---- materials -----------------------------------------------------------------------------

    fn materials(&mut self, used: &[Option<usize>]) -> Vec<Material> {
        let mut cache: HashMap<usize, Option<(u32, u32, Vec<u8>)>> = HashMap::new();
        let mut out = Vec::with_capacity(used.len());
        for &index in used {
            let Some(i) = index else {
                out.push(Material::default());
                continue;
            };
            let Some(m) = self.doc.materials().nth(i) else {
                out.push(Material::default());
                continue;
            };
            let pbr = m.pbr_metallic_roughness();
            let texture = pbr.base_color_texture().and_then(|info| {
                let tex = info.texture();
                let img = tex.source().index();
                let decoded = cache
                    .entry(img)
                    .or_insert_with(|| {
                        let r = self
                            .image_bytes(img)
                            .and_then(|b| decode_texture(&b, WrapMode::Repeat, WrapMode::Repeat));
                        match r {
                            Ok(t) => Some((t.width, t.height, t.rgba8)),
                            Err(e) => {
                                self.report.warn(format!(
                                    "image {img} not loaded ({e}); base colour only"
                                ));
                                None
                            }
                        }
                    })
                    .clone()?;
                let sampler = tex.sampler();
                Some(Texture {
                    width: decoded.0,
                    height: decoded.1,
                    rgba8: decoded.2,
                    wrap_u: wrap(sampler.wrap_s()),
                    wrap_v: wrap(sampler.wrap_t()),
                })
            });
            out.push(Material {
                name: m
                    .name()
                    .filter(|s| !s.is_empty())
                    .map(str::to_string)
                    .unwrap_or_else(|| format!("material_{i}")),
                base_color: pbr.base_color_factor(),
                texture,
                double_sided: m.double_sided(),
            });
        }
        out
    }

    /// The encoded bytes of image `index`, from a buffer view, a `data:` URI or a file beside the glTF.
    /// Read from the JSON directly: the `gltf` crate's `Image::source` panics on a buffer view without
    /// a MIME type.
    fn image_bytes(&self, index: usize) -> std::result::Result<Vec<u8>, String> {
        let json = self
            .doc
            .as_json()
            .images
            .get(index)
            .ok_or("no such image")?;
        if let Some(view) = &json.buffer_view {
            let view = self
                .doc
                .views()
                .nth(view.value())
                .ok_or("no such buffer view")?;
            let data = self
                .buffers
                .get(view.buffer().index())
                .ok_or("no such buffer")?;
            let end = view.offset().saturating_add(view.length());
            return data
                .0
                .get(view.offset()..end)
                .map(<[u8]>::to_vec)
                .ok_or_else(|| "its buffer view lies outside the buffer".into());
        }
        let uri = json
            .uri
            .as_deref()
            .ok_or("it has neither a buffer view nor a URI")?;
        if let Some(rest) = uri.strip_prefix("data:") {
            let (_, payload) = rest
                .split_once(";base64,")
                .ok_or("data: URI that is not base64")?;
            return base64_decode(payload).ok_or_else(|| "bad base64 in its data: URI".into());
        }
        let file = self.dir.join(percent_decode(uri));
        std::fs::read(&file).map_err(|e| format!("{}: {e}", file.display()))
    }

    // ---- animation -----------------------------------------------------------------------------

    fn clips(&mut self, rig: &Rig) -> Result<Vec<Clip>> {
        let mut clips = Vec::new();
        let (mut non_joint, mut morph, mut dropped_keys) = (0usize, 0usize, 0usize);
        let buffers = self.buffers;
        let read = |b: ::gltf::Buffer| buffers.get(b.index()).map(|d| d.0.as_slice());
        for (ai, anim) in self.doc.animations().enumerate() {
            let name = anim
                .name()
                .filter(|s| !s.is_empty())
                .map(str::to_string)
                .unwrap_or_else(|| format!("animation_{ai}"));
            let mut channels = Vec::new();
            for (ci, ch) in anim.channels().enumerate() {
                let what = format!("animation {name} channel {ci}");
                let target = match ch.target().property() {
                    Property::Translation => ChannelTarget::Translation,
                    Property::Rotation => ChannelTarget::Rotation,
                    Property::Scale => ChannelTarget::Scale,
                    Property::MorphTargetWeights => {
                        morph += 1;
                        continue;
                    }
                };
                let Some(joint) = rig
                    .joint_of_node
                    .get(ch.target().node().index())
                    .copied()
                    .flatten()
                else {
                    non_joint += 1;
                    continue;
                };
                let sampler = ch.sampler();
                let interpolation = match sampler.interpolation() {
                    ::gltf::animation::Interpolation::Step => Interpolation::Step,
                    ::gltf::animation::Interpolation::Linear => Interpolation::Linear,
                    ::gltf::animation::Interpolation::CubicSpline => Interpolation::CubicSpline,
                };
                self.check_accessor(
                    &sampler.input(),
                    &[Dimensions::Scalar],
                    &[DataType::F32],
                    &format!("{what} input"),
                )?;
                let out_types: &[DataType] = match target {
                    ChannelTarget::Rotation => &[
                        DataType::F32,
                        DataType::I8,
                        DataType::U8,
                        DataType::I16,
                        DataType::U16,
                    ],
                    _ => &[DataType::F32],
                };
                let out_dims = match target {
                    ChannelTarget::Rotation => Dimensions::Vec4,
                    _ => Dimensions::Vec3,
                };
                self.check_accessor(
                    &sampler.output(),
                    &[out_dims],
                    out_types,
                    &format!("{what} output"),
                )?;
                let reader = ch.reader(read);
                let times: Vec<f32> = reader
                    .read_inputs()
                    .ok_or_else(|| self.err(format!("{what}: key times have no readable data")))?
                    .collect();
                let values: Vec<[f32; 4]> = match reader
                    .read_outputs()
                    .ok_or_else(|| self.err(format!("{what}: values have no readable data")))?
                {
                    ReadOutputs::Translations(it) | ReadOutputs::Scales(it) => {
                        it.map(|[x, y, z]| [x, y, z, 0.0]).collect()
                    }
                    ReadOutputs::Rotations(r) => r.into_f32().collect(),
                    ReadOutputs::MorphTargetWeights(_) => continue,
                };
                let per_key = if interpolation == Interpolation::CubicSpline {
                    3
                } else {
                    1
                };
                if values.len() != times.len() * per_key {
                    return Err(self.err(format!(
                        "{what}: {} key times but {} values (expected {} for {:?})",
                        times.len(),
                        values.len(),
                        times.len() * per_key,
                        interpolation
                    )));
                }
                if let Some(t) = times.iter().find(|t| !t.is_finite() || **t < 0.0) {
                    return Err(self.err(format!("{what}: key time {t} is negative or not finite")));
                }
                if values.iter().flatten().any(|x| !x.is_finite()) {
                    return Err(self.err(format!("{what}: a key value is not finite")));
                }
                // Keep only strictly increasing keys (exporters sometimes repeat a time).
                let (mut kt, mut kv) = (Vec::with_capacity(times.len()), Vec::new());
                for (k, &t) in times.iter().enumerate() {
                    if kt.last().is_some_and(|&last| t <= last) {
                        dropped_keys += 1;
                        continue;
                    }
                    kt.push(t);
                    kv.extend_from_slice(&values[k * per_key..(k + 1) * per_key]);
                }
                if target == ChannelTarget::Rotation && per_key == 1 {
                    for v in &mut kv {
                        let q = Quat::from_array(*v);
                        *v = if q.length() > 1e-6 {
                            q.normalize().to_array()
                        } else {
                            Quat::IDENTITY.to_array()
                        };
                    }
                }
                channels.push(Channel {
                    joint,
                    target,
                    interpolation,
                    times: kt,
                    values: kv,
                });
            }
            if channels.is_empty() {
                self.report.warn(format!(
                    "animation {name} drives no joint of the skeleton: skipped"
                ));
                continue;
            }
            let duration = channels
                .iter()
                .filter_map(|c| c.times.last().copied())
                .fold(0.0f32, f32::max);
            clips.push(Clip {
                name,
                duration,
                channels,
                looping: true,
            });
        }
        self.report.warn_count(non_joint, |n| {
            format!("ignored {n} animation channels that drive nodes that are not joints")
        });
        self.report.warn_count(morph, |n| {
            format!("ignored {n} morph-target weight channels (morph targets are not supported)")
        });
        self.report.warn_count(dropped_keys, |n| {
            format!("dropped {n} animation keys whose time did not increase")
        });
        Ok(clips)
    }
}

/// Adds the static root joint (identity) that meshes outside any joint hierarchy are bound to.
fn static_joint(sk: &mut Skeleton) -> u32 {
    let name = if sk.joint_count() == 0 {
        "root"
    } else {
        "static"
    };
    sk.names.push(name.into());
    sk.parents.push(None);
    sk.rest.push(Transform::IDENTITY);
    sk.inverse_bind.push(Mat4::IDENTITY);
    sk.root_parent.push(Mat4::IDENTITY);
    (sk.joint_count() - 1) as u32
}

fn inverse_or_identity(m: Mat4) -> Mat4 {
    if m.determinant().abs() > 1e-20 {
        m.inverse()
    } else {
        Mat4::IDENTITY
    }
}

fn wrap(w: WrappingMode) -> WrapMode {
    match w {
        WrappingMode::ClampToEdge => WrapMode::ClampToEdge,
        WrappingMode::MirroredRepeat => WrapMode::MirroredRepeat,
        WrappingMode::Repeat => WrapMode::Repeat,
    }
}

/// Standard or URL-safe base64, padding optional, whitespace ignored; `None` on any other byte.
fn base64_decode(s: &str) -> Option<Vec<u8>> {
    let mut out = Vec::with_capacity(s.len() / 4 * 3);
    let (mut acc, mut bits) = (0u32, 0u32);
    for c in s.bytes() {
        let v = match c {
            b'A'..=b'Z' => c - b'A',
            b'a'..=b'z' => c - b'a' + 26,
            b'0'..=b'9' => c - b'0' + 52,
            b'+' | b'-' => 62,
            b'/' | b'_' => 63,
            b'=' => break,
            b' ' | b'\n' | b'\r' | b'\t' => continue,
            _ => return None,
        };
        acc = (acc << 6) | v as u32;
        bits += 6;
        if bits >= 8 {
            bits -= 8;
            out.push((acc >> bits) as u8);
            acc &= (1 << bits) - 1;
        }
    }
    Some(out)
}

/// `%XX` escapes of a relative URI.
fn percent_decode(s: &str) -> String {
    let b = s.as_bytes();
    let hex = |c: u8| (c as char).to_digit(16);
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'%' && i + 2 < b.len() {
            if let (Some(h), Some(l)) = (hex(b[i + 1]), hex(b[i + 2])) {
                out.push((h * 16 + l) as u8);
                i += 3;
                continue;
            }
        }
        out.push(b[i]);
        i += 1;
    }
    String::from_utf8_lossy(&out).into_owned()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_round_trip() {
        assert_eq!(base64_decode("aGVsbG8=").unwrap(), b"hello");
        assert_eq!(base64_decode("aGVsbG8").unwrap(), b"hello");
        assert!(base64_decode("a$b").is_none());
    }

    #[test]
    fn percent_escapes() {
        assert_eq!(percent_decode("my%20tex.png"), "my tex.png");
        assert_eq!(percent_decode("bad%2"), "bad%2");
        assert_eq!(percent_decode("%"), "%");
    }
}
