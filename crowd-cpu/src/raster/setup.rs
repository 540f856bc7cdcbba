//! Triangle setup: viewport transform, snapping to 8 sub-pixel bits, facing and culling, integer edge
//! functions with the top-left rule (METHODS.md "Rasterization rules to match a GPU"; Giesen,
//! "Triangle rasterization in practice", 2013).
//!
//! Screen coordinates have y down, row 0 at the top: wgpu's viewport maps NDC y = +1 to the top row.
//! A snapped coordinate is `round_ties_even(screen * 256)`; pixel (px, py) has its centre at
//! `(256 px + 128, 256 py + 128)`. Front faces are counter-clockwise in NDC (y up), which is negative
//! signed area in y-down screen space.
//!
//! Edge function of the directed edge a -> b at point p: `E(p) = (bx - ax)(py - ay) - (by - ay)(px - ax)`.
//! Triangles are stored with positive area so that all three are >= 0 inside. A sample exactly on an
//! edge (E = 0) is covered only if the edge is a top edge (horizontal, dx > 0: the interior lies below)
//! or a left edge (dy < 0: the interior lies to the right), so a sample on an edge shared by two
//! triangles is covered by exactly one of them.

/// Sub-pixel bits of snapped coordinates (the Vulkan roadmap 2022 minimum, what GPUs use).
pub const SUBPIXEL_BITS: u32 = 8;
/// One pixel in snapped units.
pub const ONE: i64 = 1 << SUBPIXEL_BITS;
const HALF: i64 = ONE / 2;

/// Largest |screen coordinate| in pixels a vertex may have after guard-band clipping: 2^18 pixels is
/// 2^26 snapped units, so edge-function products stay below 2^55 and fit `i64` with room to spare.
pub const MAX_SCREEN: f32 = (1u32 << 18) as f32;

/// The guard band in units of w along an axis of `pixels` pixels: a vertex inside it lands within
/// [`MAX_SCREEN`] of the viewport's centre.
pub fn guard_band(pixels: u32) -> f32 {
    // screen = (ndc + 1) * pixels / 2, so |ndc| <= g keeps |screen| <= (g + 1) * pixels / 2.
    (2.0 * MAX_SCREEN / pixels.max(1) as f32 - 1.0).max(1.0)
}

/// Bit of [`SetupTri::flags`] set when the triangle faces the camera (the low byte holds the
/// provoking vertex's flags).
pub const FRONT: u32 = 1 << 8;

/// One triangle ready to rasterize: snapped, positive area, with what the shading pass needs.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SetupTri {
    /// Snapped x of the three vertices.
    pub x: [i32; 3],
    /// Snapped y of the three vertices (down).
    pub y: [i32; 3],
    /// Depth z/w of each vertex.
    pub z: [f32; 3],
    /// 1/w of each vertex.
    pub inv_w: [f32; 3],
    /// Vertex references for the attributes: a frame vertex, or with [`EXTRA`] set an extra vertex
    /// of the triangle's chunk (ground or made by clipping).
    pub v: [u32; 3],
    /// Material index (from the provoking vertex).
    pub material: u32,
    /// Slot, or `GROUND_ID` for the ground.
    pub slot: u32,
    /// Low byte: the provoking vertex's flags (`VERTEX_FLAT`, `VERTEX_GROUND`); [`FRONT`].
    pub flags: u32,
    /// 1 / (twice the snapped area), in snapped units squared.
    pub inv_area: f32,
    /// Inclusive pixel bounds `[x0, y0, x1, y1]`, inside the target.
    pub bbox: [u16; 4],
}

/// The per-triangle values setup copies into every [`SetupTri`] of a source triangle.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Flat {
    /// Material index.
    pub material: u32,
    /// Slot or `GROUND_ID`.
    pub slot: u32,
    /// Vertex flags (low byte).
    pub flags: u32,
}

/// Bit of a vertex reference that marks an extra vertex (ground or made by clipping).
pub const EXTRA: u32 = 1 << 31;

/// One edge's function `E(p) = a px + b py + c` (snapped units) and its top-left bias (0 or -1).
#[derive(Clone, Copy, Debug)]
pub struct Edge {
    /// Coefficient of px.
    pub a: i64,
    /// Coefficient of py.
    pub b: i64,
    /// Constant.
    pub c: i64,
    /// 0 for a top or left edge, -1 otherwise: covered iff `E + bias >= 0`.
    pub bias: i64,
}

impl Edge {
    /// The edge from (ax, ay) to (bx, by).
    #[inline]
    pub fn new(ax: i64, ay: i64, bx: i64, by: i64) -> Edge {
        let dx = bx - ax;
        let dy = by - ay;
        let top_left = (dy == 0 && dx > 0) || dy < 0;
        Edge {
            a: -dy,
            b: dx,
            c: dy * ax - dx * ay,
            bias: if top_left { 0 } else { -1 },
        }
    }

    /// E at the centre of pixel (px, py).
    #[inline]
    pub fn at_pixel(&self, px: i64, py: i64) -> i64 {
        self.a * (px * ONE + HALF) + self.b * (py * ONE + HALF) + self.c
    }
}

impl SetupTri {
    /// The three edges, `edges[i]` opposite vertex i (so E_i / (2 area) is vertex i's barycentric).
    #[inline]
    pub fn edges(&self) -> [Edge; 3] {
        let (x, y) = (self.x.map(i64::from), self.y.map(i64::from));
        [
            Edge::new(x[1], y[1], x[2], y[2]),
            Edge::new(x[2], y[2], x[0], y[0]),
            Edge::new(x[0], y[0], x[1], y[1]),
        ]
    }
}

/// A projected vertex: snapped screen position, depth, 1/w and its attribute reference.
#[derive(Clone, Copy, Debug, Default)]
pub struct ScreenVertex {
    /// Snapped x.
    pub x: i32,
    /// Snapped y.
    pub y: i32,
    /// z/w.
    pub z: f32,
    /// 1/w.
    pub inv_w: f32,
    /// Attribute reference.
    pub v: u32,
}

/// Rounds to the nearest integer, ties to even, as a GPU's float-to-fixed conversion does: adding and
/// subtracting 1.5 * 2^52 in f64 leaves the integer the default rounding mode picks (exact for
/// |v| < 2^51; callers pass |v| < 2^27). Cheaper than `round_ties_even` on baseline x86-64.
#[inline]
pub fn snap(v: f32) -> i32 {
    const MAGIC: f64 = 6_755_399_441_055_744.0;
    ((v as f64 + MAGIC) - MAGIC) as i32
}

/// The viewport: target size in pixels.
#[derive(Clone, Copy, Debug)]
pub struct Viewport {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
}

impl Viewport {
    /// Projects a clip-space position (inside the guard band, w > 0) the way a GPU's viewport transform
    /// does, and snaps it. Returns `None` for w <= 0 or a non-finite result.
    #[inline]
    pub fn project(&self, clip: glam::Vec4, v: u32) -> Option<ScreenVertex> {
        if clip.w.is_nan() || clip.w <= 0.0 {
            return None;
        }
        let inv_w = 1.0 / clip.w;
        let (hw, hh) = (self.width as f32 * 0.5, self.height as f32 * 0.5);
        let sx = clip.x * inv_w * hw + hw;
        let sy = -(clip.y * inv_w) * hh + hh;
        let z = clip.z * inv_w;
        let limit = MAX_SCREEN + self.width.max(self.height) as f32;
        let inside = sx.abs() <= limit && sy.abs() <= limit;
        if !inside || !z.is_finite() {
            return None;
        }
        let scale = ONE as f32;
        Some(ScreenVertex {
            x: snap(sx * scale),
            y: snap(sy * scale),
            z,
            inv_w,
            v,
        })
    }
}

/// Why a triangle was not set up.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SetupOutcome {
    /// Zero area after snapping.
    Degenerate,
    /// Back-facing and not double-sided.
    Culled,
    /// Covers no pixel centre's bounding box inside the viewport.
    Offscreen,
}

/// Sets up a projected triangle: orientation, culling, bounds. `vertices` in the source triangle's
/// order. `cull_back`: whether back faces are dropped.
#[inline]
pub fn setup(
    vp: &Viewport,
    vertices: [ScreenVertex; 3],
    cull_back: bool,
    flat: Flat,
) -> Result<SetupTri, SetupOutcome> {
    let [p0, mut p1, mut p2] = vertices;
    let area = (p1.x as i64 - p0.x as i64) * (p2.y as i64 - p0.y as i64)
        - (p1.y as i64 - p0.y as i64) * (p2.x as i64 - p0.x as i64);
    if area == 0 {
        return Err(SetupOutcome::Degenerate);
    }
    // Counter-clockwise in NDC (y up) is negative area in y-down screen space.
    let front = area < 0;
    if !front && cull_back {
        return Err(SetupOutcome::Culled);
    }
    if area < 0 {
        std::mem::swap(&mut p1, &mut p2);
    }
    let xs = [p0.x, p1.x, p2.x];
    let ys = [p0.y, p1.y, p2.y];
    // Pixel px is inside the bounds when min <= 256 px + 128 <= max.
    let first = |lo: i32| {
        (lo as i64 - HALF).div_euclid(ONE) + i64::from((lo as i64 - HALF).rem_euclid(ONE) != 0)
    };
    let last = |hi: i32| (hi as i64 - HALF).div_euclid(ONE);
    let x0 = first(*xs.iter().min().unwrap_or(&0)).max(0);
    let y0 = first(*ys.iter().min().unwrap_or(&0)).max(0);
    let x1 = last(*xs.iter().max().unwrap_or(&0)).min(vp.width as i64 - 1);
    let y1 = last(*ys.iter().max().unwrap_or(&0)).min(vp.height as i64 - 1);
    if x0 > x1 || y0 > y1 {
        return Err(SetupOutcome::Offscreen);
    }
    Ok(SetupTri {
        x: xs,
        y: ys,
        z: [p0.z, p1.z, p2.z],
        inv_w: [p0.inv_w, p1.inv_w, p2.inv_w],
        v: [p0.v, p1.v, p2.v],
        material: flat.material,
        slot: flat.slot,
        flags: (flat.flags & 0xff) | if front { FRONT } else { 0 },
        inv_area: 1.0 / area.unsigned_abs() as f32,
        bbox: [x0 as u16, y0 as u16, x1 as u16, y1 as u16],
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn snapping_rounds_ties_to_even() {
        for v in [
            0.5f32,
            1.5,
            2.5,
            -0.5,
            -1.5,
            3.49,
            3.51,
            -7.5,
            1e7 + 0.5,
            -67_108_863.0,
        ] {
            assert_eq!(snap(v), v.round_ties_even() as i32, "{v}");
        }
    }

    #[test]
    fn guard_band_keeps_coordinates_small() {
        for px in [1, 64, 1280, 16384] {
            let g = guard_band(px);
            assert!((g + 1.0) * px as f32 / 2.0 <= MAX_SCREEN * 1.001 || g == 1.0);
        }
    }
}
