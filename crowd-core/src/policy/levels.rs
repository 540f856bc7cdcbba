//! Level arithmetic on one character's tables: which levels are offered, the coarsest drawable one,
//! the level for an error or a triangle count. Each is a binary search or a table read.

/// The coarsest offered level that has at least one triangle: `level_up[k]` for the first `k` with
/// `tri_count[k] > 0` (the full mesh when no level has a triangle).
pub fn min_level(tri_count: &[u32], level_up: &[u32]) -> u32 {
    let v = level_up.len().saturating_sub(1);
    let k = tri_count.partition_point(|&t| t == 0).min(v);
    level_up.get(k).copied().unwrap_or(0)
}

/// The fewest vertices whose stored error is at most `e`: `level_up[k]` for the first `k` with
/// `error[k] <= e` (the full mesh, whose error is 0, when none coarser is; a NaN `e` gives the full
/// mesh too).
#[inline]
pub fn level_for_error(error: &[f32], level_up: &[u32], e: f32) -> u32 {
    let v = level_up.len() - 1;
    // `x > e || e is NaN`: a NaN threshold admits no level but the full one.
    let k = error.partition_point(|&x| x > e || e.is_nan()).min(v);
    level_up[k]
}

/// The fewest vertices with at least `t` triangles: `level_up[k]` for the first `k` with
/// `tri_count[k] >= t`.
#[inline]
pub fn level_for_triangles(tri_count: &[u32], level_up: &[u32], t: u32) -> u32 {
    let v = level_up.len() - 1;
    let k = tri_count.partition_point(|&x| x < t).min(v);
    level_up[k]
}

/// The largest offered level at most `n` (`level_up[0]` when none is).
#[inline]
pub fn offered_at_most(level_up: &[u32], n: u32) -> u32 {
    // level_up is non-decreasing and level_up[k] >= k; the entries <= n form a prefix.
    let k = level_up.partition_point(|&l| l <= n);
    if k == 0 {
        level_up[0]
    } else {
        level_up[k - 1]
    }
}

/// The next offered level above `n`, or `None` at full detail.
#[inline]
pub fn next_offered(level_up: &[u32], n: u32) -> Option<u32> {
    level_up.get(n as usize + 1).copied()
}

#[cfg(test)]
mod tests {
    use super::*;

    // 6 vertices; offered levels 0, 2, 3, 6.
    const UP: [u32; 7] = [0, 2, 2, 3, 6, 6, 6];
    const TRI: [u32; 7] = [0, 0, 1, 2, 2, 3, 5];
    const ERR: [f32; 7] = [9.0, 4.0, 4.0, 1.0, 0.5, 0.5, 0.0];

    #[test]
    fn table_lookups() {
        assert_eq!(min_level(&TRI, &UP), 2);
        assert_eq!(level_for_error(&ERR, &UP, 100.0), 0);
        assert_eq!(level_for_error(&ERR, &UP, 4.0), 2);
        assert_eq!(level_for_error(&ERR, &UP, 0.7), 6);
        assert_eq!(level_for_error(&ERR, &UP, 0.0), 6);
        assert_eq!(level_for_error(&ERR, &UP, f32::NAN), 6);
        assert_eq!(level_for_triangles(&TRI, &UP, 2), 3);
        assert_eq!(level_for_triangles(&TRI, &UP, 4), 6);
        assert_eq!(offered_at_most(&UP, 5), 3);
        assert_eq!(offered_at_most(&UP, 2), 2);
        assert_eq!(offered_at_most(&UP, 1), 0);
        assert_eq!(next_offered(&UP, 3), Some(6));
        assert_eq!(next_offered(&UP, 2), Some(3));
        assert_eq!(next_offered(&UP, 6), None);
    }
}
