//! Two-phase occlusion culling of a CPU frame (see [`crowd_core::occlusion`] for the test and why
//! it leaves the image unchanged).
//!
//! The frame's plan (every instance in the frustum, at the level the policy chose) is split in two:
//! - phase 1: the instances that had a visible pixel in the last frame (on a first frame, or for a
//!   new crowd, those whose bounding sphere projects to at least `occluder_min_radius_px`). They
//!   are generated, skinned and drawn into the frame's image first;
//! - phase 2: every other instance is tested against a max pyramid of the phase-1 depth (the
//!   ground left out, so that the plan does not depend on whether it is drawn); only those not
//!   hidden are generated, skinned and drawn, into the same image.
//!
//! Nothing is drawn twice: the phase-1 depth is the frame's own. The last frame's visibility only
//! decides what is drawn first; an instance that becomes visible is found by the phase-2 test, so
//! the image is exactly that of drawing every instance (crowd-cpu/tests/occlusion.rs checks it,
//! frame after frame). This is the two-pass "hierarchical-Z from the previous frame's visible set"
//! of GPU-driven renderers (Haar and Aaltonen 2015), done exactly.

use crowd_core::anim::frame_blend;
use crowd_core::frame::{FramePlan, InstanceRecord, PlannedInstance};
use crowd_core::occlusion::{
    box_footprint, reduce_rows, sphere_footprint, sphere_footprints, DepthPyramid, FootprintView,
    OcclusionBoxes, OcclusionSettings, SphereFootprint,
};
use crowd_core::pool::CharacterPool;
use crowd_core::scene::instance::{
    clip_time, heading_sin_cos, origin_relative_sc, sphere_relative, sphere_relative_sc,
};
use crowd_core::scene::Camera;
use crowd_core::shading::{EMPTY_ID, GROUND_ID};
use glam::Vec3;
use rayon::prelude::*;
use serde::Serialize;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Mutex, OnceLock};
use std::time::Instant;

use super::occlusion_scan::PyramidRead;
use super::stages::{clip_bounds, clip_index};

/// Rebuilds `pyramid` over the phase-1 image (`depth` and `ids`, `width` x `height`), the ground's
/// pixels counted as the far plane (so that what is culled does not depend on drawing it); its
/// two largest levels row by row on every thread. `false` (left empty) when the sizes disagree.
fn build_pyramid(
    pyramid: &mut DepthPyramid,
    width: u32,
    height: u32,
    depth: &[f32],
    ids: &[u32],
) -> bool {
    let n = width as usize * height as usize;
    if depth.len() != n || ids.len() != n || !pyramid.resize(width, height) {
        pyramid.levels.clear();
        return false;
    }
    let w = width as usize;
    let (first, rest) = pyramid.levels.split_at_mut(1);
    let level0 = &mut first[0];
    let Some(level1) = rest.first_mut() else {
        fill_level0(&mut level0.texels, depth, ids);
        return true;
    };
    // Level 0 and level 1 in one pass over pairs of rows, each pair reduced while it is in cache
    // (the separate passes read level 0 back from memory: 1.4 to 2.1 ms of the stage at
    // 1280x720 in session 5).
    let w1 = level1.width as usize;
    level0
        .texels
        .par_chunks_mut(2 * w)
        .zip(level1.texels.par_chunks_mut(w1))
        .zip(depth.par_chunks(2 * w).zip(ids.par_chunks(2 * w)))
        .for_each(|((t, row1), (d, i))| fill_row_pair(w, t, row1, d, i));
    pyramid.reduce_from(1);
    true
}

/// Level-0 texels from depth pixels `d` and their ids `i`: the depth, or the far plane for the
/// ground.
fn fill_level0(t: &mut [f32], d: &[f32], i: &[u32]) {
    for ((t, &d), &i) in t.iter_mut().zip(d).zip(i) {
        *t = if i == GROUND_ID { 1.0 } else { d };
    }
}

/// One or two rows of level 0 (`t`, `w` texels a row) filled from their pixels (`d`, `i`) and
/// reduced into their level-1 row `row1`.
fn fill_row_pair(w: usize, t: &mut [f32], row1: &mut [f32], d: &[f32], i: &[u32]) {
    fill_level0(t, d, i);
    let (r0, r1) = t.split_at(w.min(t.len()));
    reduce_rows(r0, if r1.is_empty() { r0 } else { r1 }, row1);
}

/// Levels 0 and 1 of the phase-1 pyramid built by the rasterizer as it finishes each band of
/// the phase-1 draw ([`crate::raster::FrameInput::after_band`]), while the band's pixels are in
/// cache: the same texels as [`build_pyramid`]'s, band by band (a band's rows are an even
/// number, so its row pairs are the image's). Made by [`OcclusionPass::pyramid_bands`].
pub struct PyramidBands<'a> {
    /// Per band: its level-0 rows, its level-1 rows, and whether it was filled.
    bands: Vec<Mutex<BandRows<'a>>>,
    /// Texels per level-0 row.
    width: usize,
}

/// One band's texels in levels 0 and 1 of the pyramid, and whether [`PyramidBands::fill`] filled
/// them.
type BandRows<'a> = (&'a mut [f32], &'a mut [f32], bool);

impl PyramidBands<'_> {
    /// Fills band `b`'s level-0 and level-1 texels from its depth and id pixels.
    pub fn fill(&self, b: usize, depth: &[f32], ids: &[u32]) {
        let Some(band) = self.bands.get(b) else {
            return;
        };
        let mut band = band.lock().unwrap_or_else(|e| e.into_inner());
        let (t0, t1, filled) = &mut *band;
        let (w, w1) = (self.width, self.width.div_ceil(2));
        let n = t0.len().min(depth.len()).min(ids.len());
        let (d, i) = (&depth[..n], &ids[..n]);
        for ((t, row1), (d, i)) in t0[..n]
            .chunks_mut(2 * w)
            .zip(t1.chunks_mut(w1))
            .zip(d.chunks(2 * w).zip(i.chunks(2 * w)))
        {
            fill_row_pair(w, t, row1, d, i);
        }
        *filled = true;
    }

    /// Whether every band was filled (each at least once: a band filled twice does not stand in
    /// for one never filled).
    pub fn complete(&self) -> bool {
        self.bands
            .iter()
            .all(|b| b.lock().unwrap_or_else(|e| e.into_inner()).2)
    }
}

/// The scan of the finished image for the next frame's phase 1 ([`OcclusionPass::remember`]),
/// done by the rasterizer band by band as the frame's last draw finishes each
/// ([`crate::raster::FrameInput::after_band`]). Made by [`OcclusionPass::seen_bands`].
pub struct SeenBands<'a> {
    /// Per plan slot: it has a pixel.
    slot_seen: &'a [AtomicBool],
    /// Per band: its pixels covered by a character and by the ground, once scanned.
    bands: Vec<OnceLock<(u64, u64)>>,
}

impl SeenBands<'_> {
    /// Scans band `b`'s ids (the bands in any order; a band scanned again keeps its first
    /// counts, its flags are the same).
    pub fn scan(&self, b: usize, ids: &[u32]) {
        if let Some(band) = self.bands.get(b) {
            let counts = scan_band(ids, self.slot_seen);
            let _ = band.set(counts);
        }
    }

    /// The pixels covered by a character and by the ground, when every band was scanned (a band
    /// scanned twice does not stand in for one never scanned).
    pub fn counts(&self) -> Option<(u64, u64)> {
        self.bands.iter().try_fold((0, 0), |(c, g), b| {
            b.get().map(|&(bc, bg)| (c + bc, g + bg))
        })
    }
}

/// One band of the finished id image: its pixels covered by a character and by the ground, and
/// each slot seen in it flagged in `slot_seen`. Counted run by run (a slot, the ground and the sky
/// cover runs of pixels along a row), so a pixel costs one comparison with the last.
fn scan_band(band: &[u32], slot_seen: &[AtomicBool]) -> (u64, u64) {
    let (mut covered, mut ground) = (0u64, 0u64);
    let mut close = |id: u32, len: u64| match id {
        GROUND_ID => ground += len,
        EMPTY_ID => {}
        s => {
            covered += len;
            // Loaded first: a slot covers many runs, and a store for each would bounce the
            // flag's cache line between the threads. An id past the slots is not flagged.
            if let Some(f) = slot_seen.get(s as usize) {
                if !f.load(Ordering::Relaxed) {
                    f.store(true, Ordering::Relaxed);
                }
            }
        }
    };
    let (mut last, mut run) = (EMPTY_ID, 0u64);
    for &s in band {
        if s == last {
            run += 1;
        } else {
            close(last, run);
            (last, run) = (s, 1);
        }
    }
    close(last, run);
    (covered, ground)
}

/// The animated box `inst`'s test reads at scene time `time` ([`OcclusionBoxes`]): its clip's
/// (`CharacterPool::clip_boxes`), or that of the interval between the two baked frames its pose
/// blends (`CharacterPool::interval_boxes`, found as the skinning finds the frames); the clip's
/// when the pool has no interval boxes, `None` when it has no boxes.
fn test_box<'a>(
    pool: &'a CharacterPool,
    inst: &InstanceRecord,
    time: f32,
    boxes: OcclusionBoxes,
) -> Option<&'a [f32; 6]> {
    let k = clip_index(pool, inst)?;
    let interval = || {
        let clip = &pool.clips[k];
        let looping = clip.flags & 1 != 0;
        let t = clip_time(inst, time);
        let (f0, _, _) = frame_blend(clip.rate_hz, clip.frame_count, clip.duration, looping, t);
        let first = *pool.clip_interval_first.get(k)? as usize;
        pool.interval_boxes.get(first + f0 as usize)
    };
    match boxes {
        OcclusionBoxes::Interval => interval().or_else(|| pool.clip_boxes.get(k)),
        OcclusionBoxes::Clip => pool.clip_boxes.get(k),
    }
}

/// Instances [`InstanceTest::margins`] takes at a time (eight lanes: two SSE registers of the
/// x86-64 baseline).
pub const TEST_LANES: usize = 8;

/// Phase 2's test of one instance against the phase-1 pyramid, with everything it reads: its
/// clip's sphere first, then (when that does not hide it) its animated box ([`OcclusionBoxes`]).
#[derive(Clone, Copy, Debug)]
pub struct InstanceTest<'a> {
    /// The pool the instances' characters and clips are in.
    pub pool: &'a CharacterPool,
    /// The camera's footprint quantities.
    pub view: FootprintView,
    /// The camera's position (footprints are camera-relative).
    pub eye: Vec3,
    /// Scene time of the frame.
    pub time: f32,
    /// The phase-1 depth pyramid (ground as far).
    pub pyramid: &'a DepthPyramid,
    /// [`OcclusionSettings::test_span`].
    pub span: u32,
    /// [`OcclusionSettings::boxes`].
    pub boxes: OcclusionBoxes,
    /// How the pyramid is read ([`PyramidRead::best`] in the frame).
    pub read: PyramidRead,
}

impl InstanceTest<'_> {
    /// `inst`'s occlusion margin ([`crowd_core::occlusion::occlusion_margin`]: `> 0` hidden), the
    /// larger of its sphere's and its box's; NaN when neither could be tested (it names no clip
    /// of the pool, or both reach the near plane), which keeps it.
    pub fn margin(&self, inst: &InstanceRecord) -> f32 {
        // One `sin_cos` for the sphere and the box.
        let sc = heading_sin_cos(inst);
        self.after_sphere(inst, sc, self.sphere_margin(inst, sc))
    }

    /// [`Self::margin`] of each `Some` instance of `insts` into the same place of `out` (the
    /// others' left as they are), the spheres' footprints [`TEST_LANES`] at a time
    /// (`crowd_core::occlusion::sphere_footprints`): the same margins, bit for bit.
    pub fn margins(&self, insts: &[Option<&InstanceRecord>], out: &mut [f32]) {
        const L: usize = TEST_LANES;
        for (insts, out) in insts.chunks(L).zip(out.chunks_mut(L)) {
            let (mut c, mut radius) = ([[0.0f32; L]; 3], [0.0f32; L]);
            let mut sc = [(0.0f32, 1.0f32); L];
            let mut sphere = [false; L];
            for (k, inst) in insts.iter().enumerate() {
                let Some((inst, bounds)) = inst.and_then(|i| Some((i, clip_bounds(self.pool, i)?)))
                else {
                    continue;
                };
                sc[k] = heading_sin_cos(inst);
                let s = sphere_relative_sc(inst, bounds, self.eye, self.time, sc[k].0, sc[k].1);
                (c[0][k], c[1][k], c[2][k], radius[k]) =
                    (s.center.x, s.center.y, s.center.z, s.radius);
                sphere[k] = true;
            }
            let mut fps = [None; L];
            sphere_footprints(&self.view, [&c[0], &c[1], &c[2]], &radius, &mut fps);
            for (k, (inst, out)) in insts.iter().zip(out).enumerate() {
                let Some(inst) = inst else {
                    continue;
                };
                let m = match fps[k] {
                    Some(fp) if sphere[k] => self.footprint_margin(&fp),
                    _ => f32::NAN,
                };
                *out = self.after_sphere(inst, sc[k], m);
            }
        }
    }

    /// [`Self::margin`] after its sphere's margin `m`: `m` when it hides `inst`, else the box's
    /// step.
    fn after_sphere(&self, inst: &InstanceRecord, (sin, cos): (f32, f32), m: f32) -> f32 {
        // The box, narrower than the sphere for a standing person, hides more behind a crowd
        // (default frame, 14,813 tested: 10,815 hidden by spheres alone, 12,899 with the clips'
        // boxes, 13,141 with the intervals'). The sphere goes first: it needs no second
        // footprint for those, and the box alone, though it hides as many, reads more texels
        // (the `tests-box-only` bench: 1.5 times the time).
        if m > 0.0 {
            return m;
        }
        let bm = self.box_margin(inst, (sin, cos));
        if m.is_nan() {
            bm
        } else {
            m.max(bm)
        }
    }

    /// The margin of `inst`'s clip sphere (heading `(sin, cos)`), NaN when it cannot be tested.
    pub fn sphere_margin(&self, inst: &InstanceRecord, (sin, cos): (f32, f32)) -> f32 {
        let Some(bounds) = clip_bounds(self.pool, inst) else {
            return f32::NAN;
        };
        let s = sphere_relative_sc(inst, bounds, self.eye, self.time, sin, cos);
        match sphere_footprint(&self.view, s.center, s.radius) {
            Some(fp) => self.footprint_margin(&fp),
            None => f32::NAN,
        }
    }

    /// [`crowd_core::occlusion::occlusion_margin`] of `fp`, the pyramid read as `self.read` says
    /// (the same sign).
    fn footprint_margin(&self, fp: &SphereFootprint) -> f32 {
        fp.depth
            - self
                .read
                .occlusion_max(self.pyramid, fp.rect, fp.depth, self.span)
    }

    /// The margin of `inst`'s animated box (heading `(sin, cos)`), NaN when it cannot be tested.
    pub fn box_margin(&self, inst: &InstanceRecord, (sin, cos): (f32, f32)) -> f32 {
        let Some(b) = test_box(self.pool, inst, self.time, self.boxes) else {
            return f32::NAN;
        };
        let (lo, hi) = (Vec3::from_slice(&b[..3]), Vec3::from_slice(&b[3..]));
        let origin = origin_relative_sc(inst, self.eye, self.time, sin, cos);
        match box_footprint(&self.view, origin, (sin, cos), inst.scale, lo, hi) {
            Some(fp) => self.footprint_margin(&fp),
            None => f32::NAN,
        }
    }
}

/// What the occlusion stage did in the last frame.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct OcclusionStats {
    /// Instances drawn in phase 1 (seen in the last frame, or large on screen).
    pub occluders: u32,
    /// Of those, the ones drawn first because the last frame saw them.
    pub remembered: u32,
    /// Vertices of phase 1.
    pub occluder_vertices: u64,
    /// Triangles of phase 1.
    pub occluder_triangles: u64,
    /// Instances tested against the phase-1 depth (in the frustum, not in phase 1).
    pub tested: u32,
    /// Tested instances found hidden and removed from the frame.
    pub occluded: u32,
    /// Tested instances not hidden: drawn in phase 2.
    pub second_phase: u32,
    /// Where the stage's time went.
    pub ms: OcclusionTimings,
}

/// Milliseconds of each part of the occlusion stage in the last frame (wall time; their sum is
/// the frame's `occlusion` timing, less the odd microsecond between them).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct OcclusionTimings {
    /// Choosing phase 1 (the last frame's visibility, or the large instances) and laying it out.
    pub first_phase: f64,
    /// The max pyramid over the phase-1 depth.
    pub pyramid: f64,
    /// The sphere and box tests of every instance not in phase 1.
    pub tests: f64,
    /// Laying out phase 2 and keeping the margins.
    pub second_layout: f64,
    /// The scan of the finished image for the next frame's phase 1.
    pub remember: f64,
}

/// The occlusion stage's state, kept from frame to frame: the last frame's visibility and the
/// buffers of the split and the test.
#[derive(Debug, Default)]
pub struct OcclusionPass {
    /// Per instance: it had a visible pixel in the last frame.
    seen: Vec<bool>,
    /// Whether `seen` holds a frame's visibility.
    remembered: bool,
    /// Per plan slot of the last frame: it has a pixel.
    slot_seen: Vec<AtomicBool>,
    pyramid: DepthPyramid,
    /// Per entry of the full plan: its occlusion margin (NaN where untested).
    tested: Vec<f32>,
    /// Per entry of the full plan: it is drawn in phase 1 (set by `first_phase`).
    in_first: Vec<bool>,
    /// Per instance, the last frame's margin (NaN where untested).
    margins: Vec<f32>,
    /// [`OcclusionSettings::test_span`] of this frame (set by `first_phase`).
    test_span: u32,
    /// [`OcclusionSettings::boxes`] of this frame (set by `first_phase`).
    boxes: OcclusionBoxes,
    /// The pyramid's levels 0 and 1 were filled by the phase-1 draw ([`PyramidBands`]).
    pyramid_from_bands: bool,
    stats: OcclusionStats,
}

/// Takes `entries` (a plan's, in its order) into `plan`, with offsets laid out from `vertices`
/// and `triangles` on: the prefix sums of their counts.
fn lay_out(
    entries: impl Iterator<Item = PlannedInstance>,
    mut vertices: u64,
    mut triangles: u64,
    plan: &mut FramePlan,
) {
    for e in entries {
        plan.instances.push(PlannedInstance {
            vertex_offset: vertices as u32,
            index_offset: (3 * triangles) as u32,
            ..e
        });
        vertices += e.n as u64;
        triangles += e.t as u64;
    }
    plan.vertices = vertices;
    plan.triangles = triangles;
}

impl OcclusionPass {
    /// A pass with no history (its first frame draws only the large instances first).
    pub fn new() -> Self {
        Self::default()
    }

    /// Phase 1 of `full` (every instance in the frustum, planned): into `first` the entries seen in
    /// the last frame or large on screen, laid out from offset 0; `first.culled` is left to the
    /// caller. Offsets fit because `full`'s did.
    #[allow(clippy::too_many_arguments)]
    pub fn first_phase(
        &mut self,
        pool: &CharacterPool,
        instances: &[InstanceRecord],
        camera: &Camera,
        time: f32,
        settings: &OcclusionSettings,
        full: &FramePlan,
        first: &mut FramePlan,
    ) {
        let t = Instant::now();
        self.stats = OcclusionStats::default();
        self.test_span = settings.test_span;
        self.boxes = settings.boxes;
        self.pyramid_from_bands = false;
        if self.seen.len() != instances.len() {
            // Another crowd (or the first frame): no history.
            self.seen.clear();
            self.seen.resize(instances.len(), false);
            self.remembered = false;
        }
        // With a history, a large instance the last frame did not see is left to the test (it
        // is most likely still hidden); without one, the large instances are the occluders.
        let history = self.remembered;
        let (k, near, eye) = (camera.projection_scale(), camera.near, camera.position);
        let seen = &self.seen;
        let large = |e: &PlannedInstance| {
            let inst = &instances[e.id as usize];
            clip_bounds(pool, inst).is_some_and(|b| {
                let s = sphere_relative(inst, b, eye, time);
                settings.is_occluder(s.radius, s.center.length(), k, near)
            })
        };
        first.instances.clear();
        self.in_first.clear();
        self.in_first.extend(
            full.instances
                .iter()
                .map(|e| seen[e.id as usize] || (!history && large(e))),
        );
        let remembered = full
            .instances
            .iter()
            .filter(|e| seen[e.id as usize])
            .count();
        let chosen = full.instances.iter().zip(&self.in_first);
        lay_out(chosen.filter(|(_, &f)| f).map(|(e, _)| *e), 0, 0, first);
        self.stats.remembered = remembered as u32;
        self.stats.occluders = first.instances.len() as u32;
        self.stats.occluder_vertices = first.vertices;
        self.stats.occluder_triangles = first.triangles;
        self.stats.ms.first_phase = super::ms(t);
    }

    /// Phase 2: the entries of `full` not in phase 1 (this frame's [`Self::first_phase`] made
    /// `first` from the same `full`) whose sphere and box are not hidden behind `depth` (the image
    /// after phase 1, `ids` its instance ids: ground pixels count as far), appended to `first`
    /// with offsets after its own. Returns the index of the first phase-2 entry in `first`.
    #[allow(clippy::too_many_arguments)]
    pub fn second_phase(
        &mut self,
        pool: &CharacterPool,
        instances: &[InstanceRecord],
        camera: &Camera,
        time: f32,
        full: &FramePlan,
        depth: &[f32],
        ids: &[u32],
        first: &mut FramePlan,
    ) -> usize {
        let t = Instant::now();
        let start = first.instances.len();
        self.margins.clear();
        self.margins.resize(instances.len(), f32::NAN);
        let filled = std::mem::take(&mut self.pyramid_from_bands)
            && self
                .pyramid
                .levels
                .first()
                .is_some_and(|l| (l.width, l.height) == (camera.width, camera.height));
        let built = if filled {
            self.pyramid.reduce_from(1);
            true
        } else {
            build_pyramid(&mut self.pyramid, camera.width, camera.height, depth, ids)
        };
        self.stats.ms.pyramid = super::ms(t);
        let t = Instant::now();
        let test = InstanceTest {
            pool,
            view: FootprintView::new(camera),
            eye: camera.position,
            time,
            pyramid: &self.pyramid,
            span: self.test_span,
            boxes: self.boxes,
            read: PyramidRead::best(),
        };
        self.tested.clear();
        self.tested.resize(full.instances.len(), f32::NAN);
        let firsts = &self.in_first;
        full.instances
            .par_chunks(TEST_LANES)
            .zip(self.tested.par_chunks_mut(TEST_LANES))
            .zip(firsts.par_chunks(TEST_LANES))
            .for_each(|((es, ms), fs)| {
                if !built {
                    return;
                }
                let mut lanes = [None; TEST_LANES];
                for ((l, e), &f) in lanes.iter_mut().zip(es).zip(fs) {
                    *l = (!f).then(|| &instances[e.id as usize]);
                }
                test.margins(&lanes[..es.len()], ms);
            });
        self.stats.ms.tests = super::ms(t);
        let laid = Instant::now();
        let kept = full
            .instances
            .iter()
            .zip(&self.tested)
            .zip(firsts.iter())
            .filter(|((_, &m), &f)| !f && (m.is_nan() || m <= 0.0))
            .map(|((e, _), _)| *e);
        let (v, t) = (first.vertices, first.triangles);
        lay_out(kept, v, t, first);
        for (e, &m) in full.instances.iter().zip(&self.tested) {
            if !m.is_nan() {
                self.margins[e.id as usize] = m;
                self.stats.tested += 1;
                self.stats.occluded += u32::from(m > 0.0);
            }
        }
        self.stats.second_phase = (first.instances.len() - start) as u32;
        self.stats.ms.second_layout = super::ms(laid);
        start
    }

    /// Levels 0 and 1 of this frame's pyramid for the phase-1 draw to fill band by band
    /// ([`PyramidBands`]; then call [`Self::bands_filled_pyramid`]), sized for a `width` x
    /// `height` image; `None` for an image too small for a level 1 (phase 2 then builds the
    /// pyramid itself).
    pub fn pyramid_bands(&mut self, width: u32, height: u32) -> Option<PyramidBands<'_>> {
        self.pyramid_from_bands = false;
        if !self.pyramid.resize(width, height) || self.pyramid.levels.len() < 2 {
            return None;
        }
        let (w, rows) = (width as usize, crate::raster::TILE_ROWS as usize);
        let (first, rest) = self.pyramid.levels.split_at_mut(1);
        let level1 = &mut rest[0];
        let w1 = level1.width as usize;
        let bands = first[0]
            .texels
            .chunks_mut(rows * w)
            .zip(level1.texels.chunks_mut(rows / 2 * w1))
            .map(|(t0, t1)| Mutex::new((t0, t1, false)))
            .collect();
        Some(PyramidBands { bands, width: w })
    }

    /// Records whether the phase-1 draw filled every band of [`Self::pyramid_bands`]: if it
    /// did, [`Self::second_phase`] only reduces the levels above them.
    pub fn bands_filled_pyramid(&mut self, complete: bool) {
        self.pyramid_from_bands = complete;
    }

    /// The frame's last draw's scan of its finished bands for the next frame's phase 1
    /// ([`SeenBands`]; then call [`Self::remember_scanned`]), for `plan` on an image of
    /// `height` rows.
    pub fn seen_bands(&mut self, plan: &FramePlan, height: u32) -> SeenBands<'_> {
        self.reset_slot_seen(plan.instances.len());
        let bands = height.div_ceil(crate::raster::TILE_ROWS) as usize;
        SeenBands {
            slot_seen: &self.slot_seen,
            bands: (0..bands).map(|_| OnceLock::new()).collect(),
        }
    }

    /// Remembers which instances of `plan` have a pixel in `ids` (the finished image), for the
    /// next frame's phase 1; returns the pixels covered by a character and by the ground.
    /// `scanned`: the counts of [`Self::seen_bands`]'s scan of this image, when it scanned every
    /// band (its flags are then kept, and `ids` not read again).
    pub fn remember_scanned(
        &mut self,
        ids: &[u32],
        plan: &FramePlan,
        instance_count: usize,
        scanned: Option<(u64, u64)>,
    ) -> (u64, u64) {
        let t = Instant::now();
        let counts = match scanned {
            Some(c) if self.slot_seen.len() == plan.instances.len() => c,
            _ => {
                self.reset_slot_seen(plan.instances.len());
                let slot_seen = &self.slot_seen;
                ids.par_chunks(1 << 14)
                    .map(|band| scan_band(band, slot_seen))
                    .reduce(|| (0, 0), |a, b| (a.0 + b.0, a.1 + b.1))
            }
        };
        self.seen.clear();
        self.seen.resize(instance_count, false);
        self.remembered = true;
        for (e, f) in plan.instances.iter().zip(&self.slot_seen) {
            if f.load(Ordering::Relaxed) {
                self.seen[e.id as usize] = true;
            }
        }
        self.stats.ms.remember = super::ms(t);
        counts
    }

    /// Remembers which instances of `plan` have a pixel in `ids` (the finished image), for the
    /// next frame's phase 1; returns the pixels covered by a character and by the ground.
    pub fn remember(&mut self, ids: &[u32], plan: &FramePlan, instance_count: usize) -> (u64, u64) {
        self.remember_scanned(ids, plan, instance_count, None)
    }

    /// `slot_seen` cleared for `slots` slots. (Per slot, seen anywhere: set from every band at
    /// once, a flag, so the order of the stores does not matter.)
    fn reset_slot_seen(&mut self, slots: usize) {
        self.slot_seen.clear();
        self.slot_seen.resize_with(slots, || AtomicBool::new(false));
    }

    /// What the last frame's stage did.
    pub fn stats(&self) -> &OcclusionStats {
        &self.stats
    }

    /// Each instance's occlusion margin in the last frame (see
    /// [`crowd_core::occlusion::occlusion_margin`]; `> 0` occluded), NaN where it was not tested.
    pub fn margins(&self) -> &[f32] {
        &self.margins
    }

    /// The phase-1 depth pyramid of the last frame (ground left out), `None` before a frame.
    pub fn pyramid(&self) -> Option<&DepthPyramid> {
        (!self.pyramid.levels.is_empty()).then_some(&self.pyramid)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crowd_core::scene::rng::SplitMix64;

    /// The fused build (level 0 and 1 in one pass, on the threads) gives the pyramid that
    /// `DepthPyramid::rebuild` gives over the depth with the ground at the far plane, at even and
    /// odd sizes, one row and one column included.
    #[test]
    fn fused_pyramid_build_matches_the_plain_one() {
        let mut rng = SplitMix64::new(5);
        for (w, h) in [
            (1280u32, 720u32),
            (13, 7),
            (1, 1),
            (1, 9),
            (9, 1),
            (6, 3),
            (31, 32),
        ] {
            let (depth, ids) = random_image(&mut rng, (w * h) as usize);
            let mapped: Vec<f32> = depth
                .iter()
                .zip(&ids)
                .map(|(&d, &i)| if i == GROUND_ID { 1.0 } else { d })
                .collect();
            let mut plain = DepthPyramid::new();
            assert!(plain.rebuild(w, h, &mapped));
            let mut fused = DepthPyramid::new();
            // Twice: the second build reuses the first one's buffers, stale texels and all.
            for _ in 0..2 {
                assert!(build_pyramid(&mut fused, w, h, &depth, &ids));
                assert_eq!(fused, plain, "{w}x{h}");
            }
        }
        let mut p = DepthPyramid::new();
        assert!(!build_pyramid(&mut p, 4, 4, &[0.0; 15], &[0; 16]));
        assert!(p.levels.is_empty());
    }
    /// Random depth and ids, a quarter of them ground and a quarter empty.
    fn random_image(rng: &mut SplitMix64, n: usize) -> (Vec<f32>, Vec<u32>) {
        let depth: Vec<f32> = (0..n).map(|_| rng.next_f32()).collect();
        let ids: Vec<u32> = (0..n)
            .map(|_| match rng.below(4) {
                0 => GROUND_ID,
                1 => EMPTY_ID,
                k => k as u32,
            })
            .collect();
        (depth, ids)
    }

    /// The rasterizer's bands filling levels 0 and 1 (in any order) give the pyramid that
    /// `build_pyramid` gives, at sizes whose last band is short, odd, or one row; and the pass
    /// takes it (only reducing the levels above) exactly when every band was filled.
    #[test]
    fn pyramid_bands_build_the_plain_pyramid() {
        let rows = crate::raster::TILE_ROWS;
        let mut rng = SplitMix64::new(11);
        for (w, h) in [
            (1280u32, 720u32),
            (13, 7),
            (9, 2 * rows + 1),
            (6, rows),
            (5, 1),
            (31, 45),
        ] {
            let (depth, ids) = random_image(&mut rng, (w * h) as usize);
            let mut plain = DepthPyramid::new();
            assert!(build_pyramid(&mut plain, w, h, &depth, &ids));
            let mut pass = OcclusionPass::new();
            for _ in 0..2 {
                let band = (rows * w) as usize;
                let bands = pass.pyramid_bands(w, h).expect("two levels");
                let count = depth.chunks(band).len();
                // Back to front: the order of the bands does not matter.
                for b in (0..count).rev() {
                    assert!(!bands.complete());
                    let r = b * band..((b + 1) * band).min(depth.len());
                    bands.fill(b, &depth[r.clone()], &ids[r]);
                }
                assert!(bands.complete());
                pass.pyramid.reduce_from(1);
                assert_eq!(pass.pyramid, plain, "{w}x{h}");
            }
            // One band filled twice and another never: not complete.
            let band = (rows * w) as usize;
            let bands = pass.pyramid_bands(w, h).expect("two levels");
            let count = depth.chunks(band).len();
            if count > 1 {
                for b in (0..count).map(|b| b.max(1)) {
                    let r = b * band..((b + 1) * band).min(depth.len());
                    bands.fill(b, &depth[r.clone()], &ids[r]);
                }
                assert!(!bands.complete(), "{w}x{h}: band 0 was never filled");
            }
        }
        // A 1x1 image has no level 1: no bands.
        assert!(OcclusionPass::new().pyramid_bands(1, 1).is_none());
    }

    /// The bands' visibility scan flags and counts what `remember`'s own scan does.
    #[test]
    fn seen_bands_remember_what_the_full_scan_does() {
        let rows = crate::raster::TILE_ROWS;
        let mut rng = SplitMix64::new(13);
        let (w, h) = (37u32, 3 * rows + 5);
        let (_, ids) = random_image(&mut rng, (w * h) as usize);
        let plan = FramePlan {
            instances: (0..4u32)
                .map(|k| PlannedInstance {
                    id: 3 * k,
                    ..PlannedInstance::default()
                })
                .collect(),
            ..FramePlan::default()
        };
        let mut full = OcclusionPass::new();
        let want = full.remember(&ids, &plan, 12);
        let mut banded = OcclusionPass::new();
        let seen = banded.seen_bands(&plan, h);
        // Back to front: the order of the bands does not matter.
        let bands: Vec<&[u32]> = ids.chunks((rows * w) as usize).collect();
        for (b, band) in bands.iter().enumerate().rev() {
            assert!(seen.counts().is_none());
            seen.scan(b, band);
        }
        // A band scanned again counts once.
        seen.scan(1, bands[1]);
        let counts = seen.counts();
        assert_eq!(counts, Some(want));
        assert_eq!(banded.remember_scanned(&[], &plan, 12, counts), want);
        assert_eq!(banded.seen, full.seen);
        assert!(full.seen.iter().any(|&s| s) && !full.seen.iter().all(|&s| s));
        // One band scanned twice and another never: no counts.
        let seen = banded.seen_bands(&plan, h);
        for b in (0..bands.len()).map(|b| b.max(1)) {
            seen.scan(b, bands[b]);
        }
        assert_eq!(seen.counts(), None, "band 0 was never scanned");
    }

    /// The band scan counts and flags what the plain per-pixel loop does.
    #[test]
    fn band_scan_matches_the_plain_loop() {
        let mut rng = SplitMix64::new(9);
        for slots in [0usize, 1, 7, 300] {
            // Runs of ids, as an image has them.
            let mut ids = Vec::new();
            while ids.len() < 50_000 {
                let id = match rng.below(5) {
                    0 => GROUND_ID,
                    1 => EMPTY_ID,
                    // Some ids past the slots: a stale id is not flagged.
                    _ => rng.below(slots + 3) as u32,
                };
                ids.extend(std::iter::repeat_n(id, 1 + rng.below(40)));
            }
            let flags: Vec<AtomicBool> = (0..slots).map(|_| AtomicBool::new(false)).collect();
            let (covered, ground) = scan_band(&ids, &flags);
            let want_ground = ids.iter().filter(|&&s| s == GROUND_ID).count() as u64;
            let want_covered = ids
                .iter()
                .filter(|&&s| s != GROUND_ID && s != EMPTY_ID)
                .count() as u64;
            assert_eq!((covered, ground), (want_covered, want_ground));
            for (k, f) in flags.iter().enumerate() {
                assert_eq!(
                    f.load(Ordering::Relaxed),
                    ids.contains(&(k as u32)),
                    "slot {k}"
                );
            }
        }
    }
}
