//! Safe parallel writes into disjoint ranges of one buffer: the buffer is split recursively at the
//! groups' start offsets and the halves are handed to `rayon::join`. No allocation, no unsafe code.

/// Calls `f(g, slice)` for every group `g` in `groups`, where group g owns `buf[start(g)..start(g +
/// 1)]` relative to `base = start(groups.start)`. `start` must be non-decreasing; groups of at most
/// `leaf` are run on one thread.
pub fn for_each_group<T: Send>(
    buf: &mut [T],
    groups: std::ops::Range<usize>,
    leaf: usize,
    start: &(dyn Fn(usize) -> usize + Sync),
    f: &(dyn Fn(usize, &mut [T]) + Sync),
) {
    let count = groups.end - groups.start;
    if count == 0 {
        return;
    }
    if count <= leaf.max(1) {
        let mut rest = buf;
        for g in groups {
            let len = start(g + 1) - start(g);
            let (head, tail) = std::mem::take(&mut rest).split_at_mut(len);
            f(g, head);
            rest = tail;
        }
        return;
    }
    let mid = groups.start + count / 2;
    let cut = start(mid) - start(groups.start);
    let (a, b) = buf.split_at_mut(cut);
    rayon::join(
        || for_each_group(a, groups.start..mid, leaf, start, f),
        || for_each_group(b, mid..groups.end, leaf, start, f),
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_group_gets_its_own_range() {
        let starts: Vec<usize> = vec![0, 3, 3, 10, 11, 20];
        let mut buf = vec![usize::MAX; 20];
        for_each_group(&mut buf, 0..5, 1, &|g| starts[g], &|g, s| {
            assert_eq!(s.len(), starts[g + 1] - starts[g]);
            s.fill(g)
        });
        let want: Vec<usize> = (0..5)
            .flat_map(|g| std::iter::repeat_n(g, starts[g + 1] - starts[g]))
            .collect();
        assert_eq!(buf, want);
    }
}
