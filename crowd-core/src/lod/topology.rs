//! The welded topology that the builder simplifies: one point per seam group, one face per distinct
//! triple of groups, and the kind of each point (manifold, border, complex).
//!
//! Why weld: after import, a vertex with several UVs or normals is split into several vertices, and a
//! flat-shaded triangle soup (Fox.glb) has three vertices of its own per triangle. The [`SeamTable`]
//! ties the copies of one surface point together. Simplifying the vertices one by one would see every
//! seam as a hole (and a soup as a heap of loose triangles); simplifying groups sees one surface, and
//! moving all copies of a point in the same step keeps every seam closed.
//!
//! [`SeamTable`]: crate::mesh::SeamTable

use crate::error::{CoreError, Result};
use crate::mesh::SourceMesh;
use glam::Vec3;
use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

/// A small multiplicative hasher for the welding maps (u32 keys, looked up, never iterated, so the
/// order of the result does not depend on it): SipHash was a tenth of the collapse-order build.
#[derive(Clone, Copy, Default)]
pub struct FastHasher(u64);

impl Hasher for FastHasher {
    fn finish(&self) -> u64 {
        // The high bits, which the multiplications mix best, folded into the low ones that pick
        // the bucket.
        self.0 ^ (self.0 >> 32)
    }
    fn write(&mut self, bytes: &[u8]) {
        let mut chunks = bytes.chunks_exact(8);
        for c in &mut chunks {
            self.write_u64(u64::from_le_bytes(c.try_into().unwrap_or_default()));
        }
        for &b in chunks.remainder() {
            self.write_u64(b as u64);
        }
    }
    fn write_u32(&mut self, x: u32) {
        self.write_u64(x as u64);
    }
    fn write_u64(&mut self, x: u64) {
        self.0 = (self.0.rotate_left(5) ^ x).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
    }
    fn write_usize(&mut self, x: usize) {
        self.write_u64(x as u64);
    }
}

/// A `HashMap` with [`FastHasher`].
pub type FastMap<K, V> = HashMap<K, V, BuildHasherDefault<FastHasher>>;

/// What a welded point may do, after meshoptimizer's `classifyVertices` (METHODS.md).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum VertexKind {
    /// Every edge has two faces and the faces form one closed fan: may collapse onto any neighbour.
    Manifold,
    /// One open fan with exactly two border edges: may only slide along its own border.
    Border,
    /// A non-manifold edge, several fans (a bow-tie) or more than two border edges: never moves
    /// (others may collapse onto it).
    Complex,
}

/// Compressed rows: the items of row `r` are `items[start[r]..start[r + 1]]`.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Rows {
    /// Start of each row; one more entry than rows.
    pub start: Vec<u32>,
    /// The items, row after row.
    pub items: Vec<u32>,
}

impl Rows {
    /// Builds rows from `(row, item)` pairs; items keep their order within a row.
    pub fn from_pairs(rows: usize, pairs: &[(u32, u32)]) -> Rows {
        let mut fill = Rows::counted(rows, pairs.iter().map(|&(r, _)| r));
        for &(r, x) in pairs {
            fill.put(r, x);
        }
        fill.finish()
    }

    /// A [`RowsFill`] for items whose rows are `rows_of` (one per item): put every item, in the
    /// order that [`Rows::from_pairs`] would have them, then `finish`; the same rows without a
    /// list of pairs.
    pub fn counted(rows: usize, rows_of: impl Iterator<Item = u32>) -> RowsFill {
        let mut start = vec![0u32; rows + 1];
        for r in rows_of {
            start[r as usize + 1] += 1;
        }
        for i in 0..rows {
            start[i + 1] += start[i];
        }
        let at = start[..rows].to_vec();
        let items = vec![0u32; start[rows] as usize];
        RowsFill {
            rows: Rows { start, items },
            at,
        }
    }

    /// Each index `i` of `row_of` in row `row_of[i]` (`u32::MAX`: in none), in index order: the
    /// rows [`Rows::from_pairs`] gives for the pairs `(row_of[i], i)`, without the list of pairs.
    pub fn of_indices(rows: usize, row_of: &[u32]) -> Rows {
        // Most often every row holds one index and the rows come in index order (the bunny's
        // points, one copy each, and its faces, one triangle each): then the items are the
        // indices in a row, without the counts and the fill.
        let mut items = Vec::with_capacity(rows);
        for (i, &r) in row_of.iter().enumerate() {
            if r != u32::MAX {
                if r as usize != items.len() {
                    break;
                }
                items.push(i as u32);
            }
        }
        if items.len() == rows
            && row_of[items.last().map_or(0, |&i| i as usize + 1)..]
                .iter()
                .all(|&r| r == u32::MAX)
        {
            return Rows {
                start: (0..=rows as u32).collect(),
                items,
            };
        }
        let mut fill = Rows::counted(rows, row_of.iter().copied().filter(|&r| r != u32::MAX));
        for (i, &r) in row_of.iter().enumerate() {
            if r != u32::MAX {
                fill.put(r, i as u32);
            }
        }
        fill.finish()
    }

    /// Row `r`.
    pub fn row(&self, r: u32) -> &[u32] {
        &self.items[self.start[r as usize] as usize..self.start[r as usize + 1] as usize]
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.start.len().saturating_sub(1)
    }

    /// True when there are no rows.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Rows being filled ([`Rows::counted`]).
pub struct RowsFill {
    rows: Rows,
    /// Where the next item of each row goes.
    at: Vec<u32>,
}

impl RowsFill {
    /// Appends `x` to row `r` (within the counts given).
    pub fn put(&mut self, r: u32, x: u32) {
        let at = &mut self.at[r as usize];
        self.rows.items[*at as usize] = x;
        *at += 1;
    }

    /// The rows.
    pub fn finish(self) -> Rows {
        debug_assert!(self
            .at
            .iter()
            .zip(&self.rows.start[1..])
            .all(|(a, e)| a == e));
        self.rows
    }
}

/// The welded mesh of a [`SourceMesh`].
#[derive(Clone, Debug, Default)]
pub struct Welded {
    /// Position of each group (that of its first used member).
    pub positions: Vec<Vec3>,
    /// The used vertices of each group (vertices that some kept triangle references).
    pub members: Rows,
    /// Group of each source vertex (`u32::MAX` for an unused vertex).
    pub group_of: Vec<u32>,
    /// Faces as group triples, in the orientation of their first triangle.
    pub faces: Vec<[u32; 3]>,
    /// The source triangles of each face (more than one for duplicated triangles).
    pub face_triangles: Rows,
    /// Face of each source triangle, `u32::MAX` for a dropped one.
    pub triangle_face: Vec<u32>,
    /// Faces around each group.
    pub group_faces: Rows,
    /// Kind of each group.
    pub kinds: Vec<VertexKind>,
    /// Whether each group's faces form one closed fan wound one way (each neighbour follows it
    /// in exactly one face; such a group is manifold), as `classify` found on the way: the
    /// builder stamps these groups' neighbours one corner a face.
    pub oriented: Vec<bool>,
    /// Source vertices that no kept triangle references.
    pub unused: Vec<u32>,
    /// Triangles dropped because two corners are one surface point (zero area by construction).
    pub dropped_triangles: usize,
}

impl Welded {
    /// Welds `mesh` through its seam table. Fails on indices out of range, non-finite positions or a
    /// seam table of the wrong size (an empty table counts as "no seams").
    pub fn new(mesh: &SourceMesh, context: &str) -> Result<Welded> {
        let v = mesh.vertex_count();
        for (name, len) in [
            ("normals", mesh.normals.len()),
            ("uvs", mesh.uvs.len()),
            ("joints", mesh.joints.len()),
            ("weights", mesh.weights.len()),
            ("vertex_materials", mesh.vertex_materials.len()),
        ] {
            if len != v {
                return Err(CoreError::invalid(
                    context,
                    format!("{name} has {len} entries for {v} vertices"),
                ));
            }
        }
        if let Some(i) = mesh.positions.iter().position(|p| !p.is_finite()) {
            return Err(CoreError::invalid(
                context,
                format!("vertex {i} has a non-finite position"),
            ));
        }
        // Seam ids renumbered densely (0..v) in order of first vertex, so that every later map is a
        // plain array: the hash maps were most of the weld's time.
        let seam_id: Vec<u32> = if mesh.seams.group_of.is_empty() {
            (0..v as u32).collect()
        } else if mesh.seams.group_of.len() == v {
            dense_ids(&mesh.seams.group_of)
        } else {
            return Err(CoreError::invalid(
                context,
                format!(
                    "seam table covers {} vertices, the mesh has {v}",
                    mesh.seams.group_of.len()
                ),
            ));
        };
        for (t, tri) in mesh.triangles.iter().enumerate() {
            if let Some(&i) = tri.iter().find(|&&i| i as usize >= v) {
                return Err(CoreError::invalid(
                    context,
                    format!("triangle {t} uses vertex {i}, the mesh has {v}"),
                ));
            }
        }

        // Faces from triangles whose corners are three distinct surface points.
        let mut face_of_key: FastMap<(u64, u32), u32> =
            FastMap::with_capacity_and_hasher(mesh.triangles.len(), Default::default());
        let mut faces_seam: Vec<[u32; 3]> = Vec::new();
        let mut triangle_face = vec![u32::MAX; mesh.triangles.len()];
        let mut used = vec![false; v];
        let mut dropped = 0;
        for (t, tri) in mesh.triangles.iter().enumerate() {
            let g = tri.map(|i| seam_id[i as usize]);
            if g[0] == g[1] || g[1] == g[2] || g[0] == g[2] {
                dropped += 1;
                continue;
            }
            let (lo, hi) = (g[0].min(g[1]), g[0].max(g[1]));
            let key = if g[2] < lo {
                [g[2], lo, hi]
            } else if g[2] < hi {
                [lo, g[2], hi]
            } else {
                [lo, hi, g[2]]
            };
            let next = faces_seam.len() as u32;
            let key = ((u64::from(key[0]) << 32) | u64::from(key[1]), key[2]);
            let f = *face_of_key.entry(key).or_insert_with(|| {
                faces_seam.push(g);
                next
            });
            triangle_face[t] = f;
            for &i in tri {
                used[i as usize] = true;
            }
        }

        // Dense group ids over used vertices only.
        let mut dense = vec![u32::MAX; v];
        let mut group_of = vec![u32::MAX; v];
        let mut positions = Vec::new();
        let mut unused = Vec::new();
        for i in 0..v {
            if !used[i] {
                unused.push(i as u32);
                continue;
            }
            let d = &mut dense[seam_id[i] as usize];
            if *d == u32::MAX {
                *d = positions.len() as u32;
                positions.push(mesh.positions[i]);
            }
            group_of[i] = *d;
        }
        let groups = positions.len();
        // The used vertices of each group, in vertex order.
        let members = Rows::of_indices(groups, &group_of);
        let faces: Vec<[u32; 3]> = faces_seam
            .iter()
            .map(|f| f.map(|s| dense[s as usize]))
            .collect();

        // Triangles by face and faces by group, counted and filled straight from their sources
        // (the pair lists they were built from were a tenth of the weld).
        let face_triangles = Rows::of_indices(faces.len(), &triangle_face);
        let mut fill = Rows::counted(groups, faces.iter().flatten().copied());
        for (f, c) in faces.iter().enumerate() {
            for &g in c {
                fill.put(g, f as u32);
            }
        }
        let group_faces = fill.finish();
        let (kinds, oriented) = classify(&faces, &group_faces, groups);
        Ok(Welded {
            positions,
            members,
            group_of,
            faces,
            face_triangles,
            triangle_face,
            group_faces,
            kinds,
            oriented,
            unused,
            dropped_triangles: dropped,
        })
    }

    /// Number of groups (welded points).
    pub fn group_count(&self) -> usize {
        self.positions.len()
    }
}

/// Ids renumbered `0..` in order of first occurrence (a table when the ids are small, as a seam
/// table's are, else a map).
fn dense_ids(ids: &[u32]) -> Vec<u32> {
    let max = ids.iter().copied().max().unwrap_or(0) as usize;
    if max <= 4 * ids.len() + 1024 {
        let mut table = vec![u32::MAX; max + 1];
        let mut next = 0;
        ids.iter()
            .map(|&id| {
                let d = &mut table[id as usize];
                if *d == u32::MAX {
                    *d = next;
                    next += 1;
                }
                *d
            })
            .collect()
    } else {
        let mut map: FastMap<u32, u32> = FastMap::default();
        ids.iter()
            .map(|&id| {
                let next = map.len() as u32;
                *map.entry(id).or_insert(next)
            })
            .collect()
    }
}

/// The corner that follows `c` (one of its corners) in `face`, without a branch.
#[inline(always)]
pub(crate) fn corner_after(face: [u32; 3], c: u32) -> u32 {
    debug_assert!(face.contains(&c));
    let [x, y, z] = face;
    // x == c: y, and y != c keeps it; y == c: z; z == c: x. The second choice by a mask: as an
    // `if` the compiler made it a branch in the builder's stamp, a coin toss (0.34 M
    // mispredictions on the bunny).
    let a = if x == c { y } else { x };
    let m = 0u32.wrapping_sub(u32::from(y == c));
    (z & m) | (a & !m)
}

/// The two corners of `face` other than `c` (one of its corners), in face order. Picked by
/// selects, not by a test per corner: which corner is `c` is a coin toss for the branch
/// predictor, and those tests were a tenth of the bunny's mispredictions (callgrind's branch
/// simulation), in fewer instructions.
#[inline(always)]
pub(crate) fn other_corners(face: [u32; 3], c: u32) -> [u32; 2] {
    debug_assert!(face.contains(&c));
    let [x, y, z] = face;
    [if x == c { y } else { x }, if z == c { y } else { z }]
}

/// The corner of `face` that is neither `a` nor `b` (two of its corners: faces have three
/// distinct corners), without a branch.
#[inline(always)]
pub(crate) fn third_corner(face: [u32; 3], a: u32, b: u32) -> u32 {
    debug_assert!(face.contains(&a) && face.contains(&b) && a != b);
    face[0] ^ face[1] ^ face[2] ^ a ^ b
}

/// Whether `g`'s faces `fs` form one closed fan wound one way: following, from face to face,
/// the corner before `g` to the face where it is the corner after `g` visits every face once
/// and comes back. Such a point is manifold by [`classify`]'s rule (every neighbour on two
/// faces, one cycle), found without its counts and union-find, whose tests are coin tosses for
/// the branch predictor. `next` (one word a point) holds, for each corner a after `g` in a face
/// (g, a, b), `g` over b: entries of other points are stale, never cleared (a pass of its own
/// over the fan), as they name another point.
fn oriented_cycle(faces: &[[u32; 3]], fs: &[u32], g: u32, next: &mut [u64]) -> bool {
    let Some(&first) = fs.first() else {
        return false;
    };
    // Each corner after g once, or not this case.
    let mine = u64::from(g) << 32;
    let mut once = true;
    for &f in fs {
        let face = faces[f as usize];
        let a = corner_after(face, g);
        let b = third_corner(face, g, a);
        let n = &mut next[a as usize];
        once &= *n >> 32 != u64::from(g);
        *n = mine | u64::from(b);
    }
    // From the first face's corner after g: back to it after exactly as many steps as faces
    // (then those steps visited every corner after g once, and every corner before g is one
    // of them: each neighbour is on two faces and they make one cycle).
    let start = corner_after(faces[first as usize], g);
    let (mut x, mut steps) = (start, 0);
    while once && steps < fs.len() {
        let n = next[x as usize];
        if n >> 32 != u64::from(g) {
            once = false;
        }
        x = n as u32;
        steps += 1;
        if x == start {
            break;
        }
    }
    once && x == start && steps == fs.len()
}

/// Classifies every group from its fan: the faces around it form a "link" graph on its neighbours (one
/// link edge per face); one cycle is manifold, one path is a border, anything else is complex. And
/// whether each group is an [`oriented_cycle`] ([`Welded::oriented`]).
// Not inlined: inlined into `Welded::new` it cost the bunny's weld 1.4 M more instructions
// (55.7 M against 54.4 M, callgrind; register pressure in its loops).
#[inline(never)]
fn classify(faces: &[[u32; 3]], group_faces: &Rows, groups: usize) -> (Vec<VertexKind>, Vec<bool>) {
    let mut kinds = vec![VertexKind::Complex; groups];
    let mut oriented = vec![false; groups];
    let mut nbrs: Vec<u32> = Vec::new();
    let mut parent: Vec<u32> = Vec::new();
    // While g is classified: for each neighbour n, the faces on edge (g, n) (faces are distinct
    // triples, so the faces of g that hold n; low byte, 1 or 2, a third marks the edge
    // non-manifold) over n's index in `nbrs`, in one word (one array read per corner). Reset
    // after each g; a sort of the neighbours and a map of all edges did the same work at several
    // times the cost.
    let mut on_edge = vec![0u32; groups];
    // No point's entries at first (`u32::MAX` is no point: groups are counted in u32).
    let mut next = vec![u64::MAX; groups];
    for g in 0..groups as u32 {
        let fs = group_faces.row(g);
        if oriented_cycle(faces, fs, g, &mut next) {
            kinds[g as usize] = VertexKind::Manifold;
            oriented[g as usize] = true;
            continue;
        }
        // `nbrs` and `parent` have room for every corner and are written by index (their pushes
        // and extends were a tenth of `classify`).
        if nbrs.len() < 3 * fs.len() {
            nbrs.resize(3 * fs.len(), 0);
            parent.resize(3 * fs.len(), 0);
        }
        let mut k = 0;
        // Border edges (neighbours on one face of g) and non-manifold ones (three or more)
        // counted as the faces come.
        let mut border = 0i32;
        let mut non_manifold = false;
        for &f in fs {
            for c in other_corners(faces[f as usize], g) {
                let n = &mut on_edge[c as usize];
                match *n & 0xff {
                    0 => {
                        *n = ((k as u32) << 8) | 1;
                        nbrs[k] = c;
                        k += 1;
                        border += 1;
                    }
                    1 => {
                        *n += 1;
                        border -= 1;
                    }
                    _ => non_manifold = true,
                }
            }
        }
        let nbrs = &nbrs[..k];
        if non_manifold || !(border == 0 || border == 2) {
            for &n in nbrs {
                on_edge[n as usize] = 0;
            }
            continue;
        }
        // Components of the link graph by union-find on the (few) neighbours.
        let parent = &mut parent[..k];
        for (i, p) in parent.iter_mut().enumerate() {
            *p = i as u32;
        }
        fn find(p: &mut [u32], mut x: u32) -> u32 {
            while p[x as usize] != x {
                p[x as usize] = p[p[x as usize] as usize];
                x = p[x as usize];
            }
            x
        }
        let mut components = k;
        for &f in fs {
            // The two corners other than g, by their index in `nbrs`.
            let [a, b] = other_corners(faces[f as usize], g);
            let (a, b) = (on_edge[a as usize] >> 8, on_edge[b as usize] >> 8);
            let (a, b) = (find(parent, a), find(parent, b));
            if a != b {
                parent[a as usize] = b;
                components -= 1;
            }
        }
        for &n in nbrs {
            on_edge[n as usize] = 0;
        }
        if components == 1 {
            kinds[g as usize] = if border == 0 {
                VertexKind::Manifold
            } else {
                VertexKind::Border
            };
        }
    }
    (kinds, oriented)
}

/// The welded mesh as the builder changes it: faces lose corners as groups collapse.
#[derive(Clone, Debug)]
pub struct Live {
    /// Group positions (fixed: half-edge collapses create no positions).
    pub positions: Vec<Vec3>,
    /// Current group corners of every face.
    pub faces: Vec<[u32; 3]>,
    /// Whether each face is still there.
    pub face_alive: Vec<bool>,
    /// Faces around each group; may hold dead faces until [`Live::tidy`] runs.
    pub group_faces: Fans,
    /// Whether each group is still there.
    pub group_alive: Vec<bool>,
}

impl Live {
    /// The full-detail state of `w`, with `positions` (the bind pose or a skinned pose, per group).
    pub fn new(w: &Welded, positions: Vec<Vec3>) -> Live {
        let groups = w.group_count();
        Live {
            positions,
            faces: w.faces.clone(),
            face_alive: vec![true; w.faces.len()],
            group_faces: Fans::new(&w.group_faces),
            group_alive: vec![true; groups],
        }
    }

    /// Drops dead faces from `g`'s list.
    pub fn tidy(&mut self, g: u32) {
        let alive = &self.face_alive;
        self.group_faces.retain(g, |f| alive[f as usize]);
    }

    /// Drops face `f` from `g`'s list ([`Live::tidy`] for one face known dead, without reading
    /// which faces are alive: when every other face in the list is alive, the same list).
    pub fn drop_face(&mut self, g: u32, f: u32) {
        self.group_faces.remove(g, f);
    }

    /// The live faces around `g`.
    pub fn faces_of(&self, g: u32) -> impl Iterator<Item = u32> + '_ {
        self.group_faces
            .row(g)
            .iter()
            .copied()
            .filter(|&f| self.face_alive[f as usize])
    }

    /// The neighbours of `g`, sorted, into `out`.
    pub fn neighbours(&self, g: u32, out: &mut Vec<u32>) {
        out.clear();
        for f in self.faces_of(g) {
            for &c in &self.faces[f as usize] {
                if c != g {
                    out.push(c);
                }
            }
        }
        out.sort_unstable();
        out.dedup();
    }

    /// Unnormalised normal (twice the area) of face `f` with corner `from` moved to `to`.
    pub fn face_normal_moved(&self, f: u32, from: u32, to: u32) -> Vec3 {
        let c = self.faces[f as usize].map(|g| {
            let g = if g == from { to } else { g };
            self.positions[g as usize]
        });
        (c[1] - c[0]).cross(c[2] - c[0])
    }

    /// Unnormalised normal (twice the area) of face `f`.
    pub fn face_normal(&self, f: u32) -> Vec3 {
        let c = self.faces[f as usize].map(|g| self.positions[g as usize]);
        (c[1] - c[0]).cross(c[2] - c[0])
    }

    /// Moves group `u` onto `v`: faces holding both die (into `dead`), the other faces of `u` now hold
    /// `v` (into `changed`); `v`'s list holds no dead face after.
    pub fn collapse(&mut self, u: u32, v: u32, dead: &mut Vec<u32>, changed: &mut Vec<u32>) {
        dead.clear();
        changed.clear();
        for &f in self.group_faces.row(u) {
            if !self.face_alive[f as usize] {
                continue;
            }
            let face = &mut self.faces[f as usize];
            if face.contains(&v) {
                self.face_alive[f as usize] = false;
                dead.push(f);
            } else {
                // Without a branch per corner (which corner is u is a coin toss).
                for c in face.iter_mut() {
                    *c = if *c == u { v } else { *c };
                }
                changed.push(f);
            }
        }
        self.group_faces.clear(u);
        // v's own faces tidied before u's join them (those are alive): the same list as a tidy
        // after, over fewer faces.
        self.tidy(v);
        self.group_faces.extend(v, changed);
        self.group_alive[u as usize] = false;
    }
}

/// Growable rows in one array: each row has a span `[start, len, capacity]` in `items`, and a row
/// that outgrows its capacity moves to the end. A `Vec` per point was a separate allocation per
/// point, its header and items in two places; here a point's faces are one read away from its
/// span, and the rows of nearby points lie together as in the [`Rows`] they start from.
#[derive(Clone, Debug, Default)]
pub struct Fans {
    span: Vec<[u32; 3]>,
    items: Vec<u32>,
}

impl Fans {
    /// The rows of `rows`, each with room for a few more items.
    pub fn new(rows: &Rows) -> Fans {
        let n = rows.len();
        let mut span = Vec::with_capacity(n);
        // Room for the rows that outgrow theirs and move to the end (the bunny moves a tenth of
        // its rows, 16 items each, a quarter of its items): growing `items` by doubling copied
        // all of it. Reserved, not written.
        let mut items = Vec::with_capacity(rows.items.len() + 4 * n + rows.items.len() / 2 + 64);
        for r in 0..n as u32 {
            let row = rows.row(r);
            let cap = row.len() + 4;
            span.push([items.len() as u32, row.len() as u32, cap as u32]);
            items.extend_from_slice(row);
            items.resize(items.len() + 4, 0);
        }
        Fans { span, items }
    }

    /// Row `r`.
    #[inline]
    pub fn row(&self, r: u32) -> &[u32] {
        let [start, len, _] = self.span[r as usize];
        &self.items[start as usize..(start + len) as usize]
    }

    /// Keeps the items of row `r` for which `keep` is true, in their order.
    pub fn retain(&mut self, r: u32, mut keep: impl FnMut(u32) -> bool) {
        let [start, len, _] = self.span[r as usize];
        let row = &mut self.items[start as usize..(start + len) as usize];
        let mut n = 0;
        for k in 0..row.len() {
            // Every item written, the kept ones counted: no branch on `keep` (n <= k).
            let x = row[k];
            row[n] = x;
            n += usize::from(keep(x));
        }
        self.span[r as usize][1] = n as u32;
    }

    /// Removes the first `x` from row `r`, keeping the others' order (nothing when it is not there).
    pub fn remove(&mut self, r: u32, x: u32) {
        let [start, len, _] = self.span[r as usize];
        let (start, len) = (start as usize, len as usize);
        let row = &mut self.items[start..start + len];
        if let Some(k) = row.iter().position(|&y| y == x) {
            row.copy_within(k + 1.., k);
            self.span[r as usize][1] = len as u32 - 1;
        }
    }

    /// Empties row `r` (its room is not reused).
    pub fn clear(&mut self, r: u32) {
        self.span[r as usize][1] = 0;
    }

    /// Appends `more` to row `r`, moving the row to the end when it has no room.
    pub fn extend(&mut self, r: u32, more: &[u32]) {
        let [start, len, cap] = self.span[r as usize];
        let need = len as usize + more.len();
        if need > cap as usize {
            let new_start = self.items.len();
            let new_cap = (2 * need).max(8);
            self.items
                .extend_from_within(start as usize..(start + len) as usize);
            self.items.resize(new_start + new_cap, 0);
            self.span[r as usize] = [new_start as u32, len, new_cap as u32];
        }
        let [start, len, _] = self.span[r as usize];
        let at = (start + len) as usize;
        self.items[at..at + more.len()].copy_from_slice(more);
        self.span[r as usize][1] = need as u32;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// [`Welded::oriented`] by its definition: manifold, and the corners after the point, one
    /// a face, all different (a closed fan has as many neighbours as faces).
    fn oriented_reference(
        faces: &[[u32; 3]],
        group_faces: &Rows,
        kinds: &[VertexKind],
    ) -> Vec<bool> {
        (0..kinds.len() as u32)
            .map(|g| {
                let mut after: Vec<u32> = (group_faces.row(g).iter())
                    .map(|&f| corner_after(faces[f as usize], g))
                    .collect();
                after.sort_unstable();
                after.dedup();
                kinds[g as usize] == VertexKind::Manifold && after.len() == group_faces.row(g).len()
            })
            .collect()
    }

    /// `classify` as it was at 5a401be, before session 7 (a saturating count per neighbour, the
    /// border counted in a pass of its own, growing lists), verbatim: a reference written
    /// independently of the packed word the new one keeps per neighbour.
    fn classify_reference(
        faces: &[[u32; 3]],
        group_faces: &Rows,
        groups: usize,
    ) -> Vec<VertexKind> {
        let mut kinds = vec![VertexKind::Complex; groups];
        let mut nbrs: Vec<u32> = Vec::new();
        let mut parent: Vec<usize> = Vec::new();
        // While g is classified: for each neighbour n, the faces on edge (g, n) (faces are distinct
        // triples, so the faces of g that hold n) and n's index in `nbrs`. Reset after each g; a sort
        // of the neighbours and a map of all edges did the same work at several times the cost.
        let mut on_edge = vec![0u8; groups];
        let mut local = vec![0u32; groups];
        for g in 0..groups as u32 {
            nbrs.clear();
            let fs = group_faces.row(g);
            for &f in fs {
                for &c in &faces[f as usize] {
                    if c != g {
                        let n = &mut on_edge[c as usize];
                        if *n == 0 {
                            local[c as usize] = nbrs.len() as u32;
                            nbrs.push(c);
                        }
                        *n = n.saturating_add(1);
                    }
                }
            }
            let mut border = 0;
            let mut non_manifold = false;
            for &n in &nbrs {
                match on_edge[n as usize] {
                    1 => border += 1,
                    2 => {}
                    _ => non_manifold = true,
                }
            }
            for &n in &nbrs {
                on_edge[n as usize] = 0;
            }
            if non_manifold || !(border == 0 || border == 2) {
                continue;
            }
            // Components of the link graph by union-find on the (few) neighbours.
            parent.clear();
            parent.extend(0..nbrs.len());
            fn find(p: &mut [usize], mut x: usize) -> usize {
                while p[x] != x {
                    p[x] = p[p[x]];
                    x = p[x];
                }
                x
            }
            let mut components = nbrs.len();
            for &f in fs {
                let face = faces[f as usize];
                let mut others = face
                    .iter()
                    .filter(|&&c| c != g)
                    .map(|&c| local[c as usize] as usize);
                let (Some(a), Some(b)) = (others.next(), others.next()) else {
                    continue;
                };
                let (a, b) = (find(&mut parent, a), find(&mut parent, b));
                if a != b {
                    parent[a] = b;
                    components -= 1;
                }
            }
            if components == 1 {
                kinds[g as usize] = if border == 0 {
                    VertexKind::Manifold
                } else {
                    VertexKind::Border
                };
            }
        }
        kinds
    }

    /// `classify` against the reference on random sets of distinct faces over few points (closed
    /// fans, open fans, bow-ties, non-manifold edges, isolated points) and on a closed grid
    /// torus: the same kinds.
    #[test]
    fn classify_matches_the_reference() {
        let mut x: u64 = 0x2545_f491_4f6c_dd1d;
        let mut rnd = |n: u64| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x % n) as u32
        };
        let mut seen = [0usize; 3];
        for round in 0..400 {
            let groups = 4 + rnd(12) as usize;
            let count = 1 + rnd(3 * groups as u64) as usize;
            let mut keys = std::collections::HashSet::new();
            let mut faces = Vec::new();
            for _ in 0..count {
                let f = [rnd(groups as u64), rnd(groups as u64), rnd(groups as u64)];
                let mut k = f;
                k.sort_unstable();
                if f[0] != f[1] && f[1] != f[2] && f[0] != f[2] && keys.insert(k) {
                    faces.push(f);
                }
            }
            if round % 4 == 0 {
                // A closed torus of 3 x 4 points (every point manifold), with a random face
                // dropped now and then (borders).
                faces.clear();
                for i in 0..3u32 {
                    for j in 0..4u32 {
                        let at = |a: u32, b: u32| (a % 3) * 4 + b % 4;
                        faces.push([at(i, j), at(i + 1, j), at(i + 1, j + 1)]);
                        faces.push([at(i, j), at(i + 1, j + 1), at(i, j + 1)]);
                    }
                }
                if round % 8 == 0 {
                    faces.remove(rnd(faces.len() as u64) as usize);
                }
            }
            let groups = groups.max(12);
            let pairs: Vec<(u32, u32)> = (faces.iter().enumerate())
                .flat_map(|(f, c)| c.map(|g| (g, f as u32)))
                .collect();
            let group_faces = Rows::from_pairs(groups, &pairs);
            let (kinds, oriented) = classify(&faces, &group_faces, groups);
            assert_eq!(kinds, classify_reference(&faces, &group_faces, groups));
            assert_eq!(oriented, oriented_reference(&faces, &group_faces, &kinds));
            for k in kinds {
                seen[k as usize] += 1;
            }
        }
        assert!(seen.iter().all(|&n| n > 0), "every kind met: {seen:?}");
        // A book of 300 pages on one edge (its count passes a byte) and a closed fan beside it.
        let mut faces: Vec<[u32; 3]> = (2..302).map(|i| [0, 1, i]).collect();
        faces.extend((0..5).map(|i| [302, 303 + i, 303 + (i + 1) % 5]));
        let pairs: Vec<(u32, u32)> = (faces.iter().enumerate())
            .flat_map(|(f, c)| c.map(|g| (g, f as u32)))
            .collect();
        let group_faces = Rows::from_pairs(308, &pairs);
        let (kinds, oriented) = classify(&faces, &group_faces, 308);
        assert_eq!(kinds, classify_reference(&faces, &group_faces, 308));
        assert_eq!(oriented, oriented_reference(&faces, &group_faces, &kinds));
        assert!(oriented[302]);
        assert_eq!(kinds[0], VertexKind::Complex);
        assert_eq!(kinds[302], VertexKind::Manifold);
    }

    #[test]
    fn rows_from_pairs_keep_each_rows_items_in_order() {
        let rows = Rows::from_pairs(4, &[(2, 7), (0, 1), (2, 5), (3, 9), (0, 4), (2, 6)]);
        assert_eq!(rows.len(), 4);
        assert_eq!(rows.row(0), [1, 4]);
        assert!(rows.row(1).is_empty());
        assert_eq!(rows.row(2), [7, 5, 6]);
        assert_eq!(rows.row(3), [9]);
        assert!(Rows::from_pairs(0, &[]).is_empty());
        // The general rule, and one index a row in order (`of_indices`' shortcut) with the
        // cases next to it: a repeat after the last row, a row left empty, none.
        let x = u32::MAX;
        for (rows, row_of) in [
            (4, &[2, x, 0, 2, 3, x, 2][..]),
            (4, &[0, x, 1, 2, x, 3, x][..]),
            (3, &[0, 1, 2, 1][..]),
            (4, &[0, 1, x, 3][..]),
            (2, &[x, 0, 1][..]),
            (0, &[x, x][..]),
            (0, &[][..]),
        ] {
            let pairs: Vec<(u32, u32)> = (row_of.iter().enumerate())
                .filter(|(_, &r)| r != u32::MAX)
                .map(|(i, &r)| (r, i as u32))
                .collect();
            let (a, b) = (
                Rows::of_indices(rows, row_of),
                Rows::from_pairs(rows, &pairs),
            );
            assert_eq!((a.start, a.items), (b.start, b.items), "{row_of:?}");
        }
    }
}
