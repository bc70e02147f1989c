//! Geometric nested dissection of an `rows × cols` 8-connected pixel grid.
//!
//! A full row (or column) of pixels separates an 8-connected grid, so the grid is split
//! recursively across its longer side; each half is ordered first, the separator last. For
//! 2-D grids this gives O(n log n) fill and O(n^1.5) flops, against O(n·w²) for a band.

/// Returns (forward, inverse): `forward[k]` is the row-major index eliminated k-th.
pub fn nested_dissection(rows: usize, cols: usize) -> (Vec<usize>, Vec<usize>) {
    nested_dissection_with_leaf(rows, cols, DEFAULT_LEAF)
}

/// Like [`nested_dissection`], stopping at blocks of at most `leaf` pixels.
pub fn nested_dissection_with_leaf(rows: usize, cols: usize, leaf: usize) -> (Vec<usize>, Vec<usize>) {
    let n = rows * cols;
    let mut fwd = Vec::with_capacity(n);
    dissect(0, rows, 0, cols, cols, leaf.max(1), &mut fwd);
    let mut inv = vec![0; n];
    for (k, &i) in fwd.iter().enumerate() {
        inv[i] = k;
    }
    (fwd, inv)
}

/// Blocks at most this many pixels are ordered row by row (tuned by `sononav bench confidence`).
pub const DEFAULT_LEAF: usize = 32;

fn dissect(r0: usize, r1: usize, c0: usize, c1: usize, cols: usize, leaf: usize, out: &mut Vec<usize>) {
    let (h, w) = (r1 - r0, c1 - c0);
    if h == 0 || w == 0 {
        return;
    }
    if h * w <= leaf || h < 3 && w < 3 {
        for r in r0..r1 {
            for c in c0..c1 {
                out.push(r * cols + c);
            }
        }
        return;
    }
    if h >= w {
        let m = r0 + h / 2;
        dissect(r0, m, c0, c1, cols, leaf, out);
        dissect(m + 1, r1, c0, c1, cols, leaf, out);
        out.extend((c0..c1).map(|c| m * cols + c));
    } else {
        let m = c0 + w / 2;
        dissect(r0, r1, c0, m, cols, leaf, out);
        dissect(r0, r1, m + 1, c1, cols, leaf, out);
        out.extend((r0..r1).map(|r| r * cols + m));
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn is_a_permutation() {
        for (r, c) in [(1, 1), (1, 7), (148, 150), (5, 300), (33, 2)] {
            let (f, i) = super::nested_dissection(r, c);
            let mut s = f.clone();
            s.sort();
            assert_eq!(s, (0..r * c).collect::<Vec<_>>());
            assert!(f.iter().enumerate().all(|(k, &x)| i[x] == k));
        }
    }
}
