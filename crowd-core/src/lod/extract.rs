//! Fast level extraction on the CPU: snapshots of the triangle table already walked to a few levels,
//! so that extracting level n is a copy of the nearest snapshot at or above n plus a fix-up of the
//! few triangles that still hold a corner at or above n.
//!
//! Why: the plain loop ([`LodMesh::extract_walk`], the one the GPU runs one triangle a thread) walks
//! every corner from its full-detail index down the collapse chain; at coarse levels the chains are
//! long and the walk is 20 to 90 times slower than copying the same bytes. The result here is the
//! same, bit for bit: the chain is strictly decreasing, so walking a corner to a snapshot level
//! `s >= n` and then on to n ends where walking it straight to n does.
//!
//! Layout (CPU side only; the pool arrays and the WGSL do not change): snapshot 0 is the triangle
//! table itself (level V); snapshot k > 0 is `triangles[..tri_count[s_k]]` walked to `s_k`, with
//! `s_k` the largest offered level at most `ratio * s_{k-1}`. Next to each snapshot, its events:
//! for every corner whose value c is at or above the smallest level the snapshot serves, one event
//! per step of its chain inside that range, `(threshold c, corner position, collapse[c])`, sorted
//! by threshold, descending. Extracting n from snapshot k copies the level's triangles from the
//! snapshot and applies the events whose threshold is at least n (a prefix, found by binary
//! search), in order: for each corner the last one applied is the step that takes it below n,
//! which is where the walk ends. The loop has no branch that depends on the data: a write to a
//! triangle that dies before n goes to a spare slot past the level's triangles, chosen by a select.
//! (Going through all of a snapshot's events in corner order, so that the writes move forward
//! through the output, was slower: more events for the same cost per event.) Memory: about
//! `1.3 T / (1 - ratio)` triangles in all for a closed mesh of T triangles.

use super::{walk, LodMesh};
use std::sync::OnceLock;

/// Snapshot spacing used by [`LodMesh::extract`]: each snapshot's level is at most this fraction of
/// the one above it (memory about `1 / (1 - ratio)` triangle tables; see the module comment).
pub const SNAPSHOT_RATIO: f32 = 0.95;

/// Snapshots of a [`LodMesh`]'s triangle table walked to a few levels, for fast extraction.
#[derive(Clone, Debug, Default)]
pub struct ExtractIndex {
    /// Snapshot levels, descending; `levels[0]` is V (its table is the mesh's own). Empty when the
    /// mesh's tables are inconsistent: extraction then falls back to the plain walk.
    levels: Vec<u32>,
    /// The table of snapshot k (k >= 1) is `tables[k - 1]`.
    tables: Vec<Vec<[u32; 3]>>,
    /// `thresholds[k]`: the thresholds of snapshot k's events, descending.
    thresholds: Vec<Vec<u32>>,
    /// `writes[k][e]`: (flat corner position, new value) of snapshot k's event e.
    writes: Vec<Vec<(u32, u32)>>,
    /// Vertex and triangle counts of the mesh it was built for (a cheap guard against stale use).
    built_for: (usize, usize),
}

impl ExtractIndex {
    /// Builds the snapshots of `lod` with the given spacing (clamped to 0..=0.99; 0 gives only the
    /// full table, which makes extraction a copy plus a walk of every changed triangle).
    pub fn new(lod: &LodMesh, ratio: f32) -> ExtractIndex {
        let built_for = (lod.vertex_order.len(), lod.triangles.len());
        if lod.check_tables().is_err() {
            return ExtractIndex {
                built_for,
                ..ExtractIndex::default()
            };
        }
        let ratio = if ratio.is_finite() {
            ratio.clamp(0.0, 0.99) as f64
        } else {
            0.0
        };
        let offered = lod.offered_levels();
        let coarsest = offered[0];
        let mut levels = vec![lod.vertex_count()];
        loop {
            let prev = *levels.last().unwrap_or(&0);
            let target = (prev as f64 * ratio).floor() as u32;
            let below = offered.partition_point(|&l| l <= target.min(prev.saturating_sub(1)));
            // Level 0 is never a snapshot: no vertex is left to walk to.
            if below == 0 || target == 0 || offered[below - 1] == 0 {
                break;
            }
            levels.push(offered[below - 1]);
        }
        let collapse = &lod.collapse[..];
        let mut tables: Vec<Vec<[u32; 3]>> = Vec::with_capacity(levels.len() - 1);
        let mut thresholds = Vec::with_capacity(levels.len());
        let mut writes = Vec::with_capacity(levels.len());
        let mut events: Vec<(u32, u32, u32)> = Vec::new();
        for k in 0..levels.len() {
            let src: &[[u32; 3]] = if k == 0 {
                &lod.triangles
            } else {
                &tables[k - 1]
            };
            // The smallest level this snapshot serves: one above the next snapshot's, or the coarsest.
            let lowest = levels.get(k + 1).map_or(coarsest, |&l| l + 1);
            events.clear();
            for (pos, &c0) in src.as_flattened().iter().enumerate() {
                let mut c = c0;
                while c >= lowest {
                    let next = collapse[c as usize];
                    if next >= c {
                        break; // vertex 0 (collapse[0] == 0): no level below it to walk to
                    }
                    events.push((c, pos as u32, next));
                    c = next;
                }
            }
            // Thresholds descending; a corner's steps have distinct thresholds, so they stay in order.
            events.sort_unstable_by(|a, b| b.0.cmp(&a.0).then(a.1.cmp(&b.1)));
            thresholds.push(events.iter().map(|e| e.0).collect());
            writes.push(events.iter().map(|e| (e.1, e.2)).collect());
            if let Some(&next) = levels.get(k + 1) {
                let t = lod.tri_count[next as usize] as usize;
                let table = src[..t.min(src.len())]
                    .iter()
                    .map(|tri| tri.map(|i| walk(collapse, i, next)))
                    .collect();
                tables.push(table);
            }
        }
        ExtractIndex {
            levels,
            tables,
            thresholds,
            writes,
            built_for,
        }
    }

    /// The snapshot levels, descending (the first is the full mesh).
    pub fn levels(&self) -> &[u32] {
        &self.levels
    }

    /// Bytes held by the snapshots and their events (the full table, the mesh's own, not counted).
    pub fn bytes(&self) -> usize {
        let tables: usize = self.tables.iter().map(|t| t.len() * 12).sum();
        let events: usize = self.thresholds.iter().map(|f| f.len() * 12).sum();
        tables + events
    }

    /// The work [`ExtractIndex::extract`] does for `n`: (the snapshot level it starts from, the
    /// triangles its snapshot has, the corner writes it applies). For reports and benchmarks.
    pub fn work(&self, lod: &LodMesh, n: u32) -> (u32, usize, usize) {
        if self.levels.is_empty() {
            return (lod.vertex_count(), lod.triangles.len(), 0);
        }
        let n = lod.level_at_least(n);
        let k = self.levels.partition_point(|&l| l >= n).max(1) - 1;
        let copied = if k == 0 {
            lod.triangles.len()
        } else {
            self.tables[k - 1].len()
        };
        let events = self.thresholds[k].partition_point(|&c| c >= n);
        (self.levels[k], copied, events)
    }

    /// As [`LodMesh::extract`], from these snapshots of `lod` (which must be the mesh they were built
    /// for, unchanged; a mesh of other sizes falls back to the plain walk).
    pub fn extract(&self, lod: &LodMesh, n: u32, out: &mut Vec<[u32; 3]>) -> u32 {
        if self.levels.is_empty() || self.built_for != (lod.vertex_order.len(), lod.triangles.len())
        {
            return lod.extract_walk(n, out);
        }
        let n = lod.level_at_least(n);
        out.clear();
        // levels[0] = V >= n, so at least one snapshot is at or above n.
        let k = self.levels.partition_point(|&l| l >= n).max(1) - 1;
        let src: &[[u32; 3]] = if k == 0 {
            &lod.triangles
        } else {
            &self.tables[k - 1]
        };
        let t = (lod.tri_count[n as usize] as usize).min(src.len());
        // Every event's threshold is a corner of the snapshot, so below its level: at the level
        // itself none applies (no search needed).
        let count = if n == self.levels[k] {
            0
        } else {
            self.thresholds[k].partition_point(|&c| c >= n)
        };
        if count == 0 {
            // A snapshot's own level (the full mesh among them): a plain copy.
            out.extend_from_slice(&src[..t]);
            return n;
        }
        // The level's triangles and one spare: a write to a corner of a triangle that dies before n
        // (past the level's triangles) goes to the spare instead, by a select, not a branch. Room
        // for the spare first, so that pushing it never moves the copy.
        out.reserve(t + 1);
        out.extend_from_slice(&src[..t]);
        out.push([0; 3]);
        let flat = out.as_flattened_mut();
        let spare = 3 * t;
        for &(pos, value) in &self.writes[k][..count] {
            let pos = pos as usize;
            let at = if pos < spare { pos } else { spare };
            if let Some(x) = flat.get_mut(at) {
                *x = value;
            }
        }
        out.truncate(t);
        n
    }
}

/// The [`ExtractIndex`] of a [`LodMesh`], built on its first [`LodMesh::extract`]. Derived data:
/// never stored in the cache or the pool, equal to any other (it does not take part in `==`).
#[derive(Clone, Default)]
pub struct LazyExtractIndex(OnceLock<ExtractIndex>);

impl LazyExtractIndex {
    /// The index of `lod`, built now if it is not yet.
    pub fn get(&self, lod: &LodMesh) -> &ExtractIndex {
        self.0
            .get_or_init(|| ExtractIndex::new(lod, SNAPSHOT_RATIO))
    }

    /// Whether the index has been built.
    pub fn is_built(&self) -> bool {
        self.0.get().is_some()
    }
}

impl PartialEq for LazyExtractIndex {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

impl std::fmt::Debug for LazyExtractIndex {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.0.get() {
            Some(i) => write!(
                f,
                "LazyExtractIndex({} snapshots, {} bytes)",
                i.levels.len(),
                i.bytes()
            ),
            None => write!(f, "LazyExtractIndex(not built)"),
        }
    }
}
