//! Raster passes shared by the segmentation and its evaluation: a distance
//! transform capped just above the distance that matters, and run-based
//! 4-connected component labelling.

/// Label of a cell in no component.
pub const NO_LABEL: u32 = u32::MAX;

/// Unsigned integer types [`capped_squared_distances`] works in: `u16`
/// keeps eight lanes per vector where `2·cap²` fits, `u32` otherwise.
pub trait SquaredDistance:
    Copy + Ord + std::ops::Add<Output = Self> + std::ops::Mul<Output = Self> + From<u8> + Into<u64>
{
}
impl SquaredDistance for u16 {}
impl SquaredDistance for u32 {}

/// Squared Euclidean distances (cells²) from every cell to the nearest
/// `is_obstacle` cell, exact below `cap²` and at least `cap²` beyond (the
/// segmentation only needs to know "far" there); `T` must hold `2·cap²`.
/// A column sweep capped at `cap`, then a windowed minimum along each row:
/// O(cells · cap) in straight loops the compiler vectorises.
pub fn capped_squared_distances<T: SquaredDistance>(
    width: usize,
    height: usize,
    is_obstacle: &[bool],
    cap: T,
) -> Vec<T> {
    let (zero, one) = (T::from(0), T::from(1));
    // vertical distance to the nearest obstacle in the column, capped
    let mut col = vec![cap; width * height];
    for r in 0..height {
        let (above, row) = col.split_at_mut(r * width);
        let obstacle_row = &is_obstacle[r * width..(r + 1) * width];
        if r == 0 {
            for (v, &o) in row.iter_mut().zip(obstacle_row) {
                *v = if o { zero } else { cap };
            }
        } else {
            for ((v, &p), &o) in row.iter_mut().zip(&above[(r - 1) * width..]).zip(obstacle_row) {
                *v = if o { zero } else { (p + one).min(cap) };
            }
        }
    }
    for r in (0..height.saturating_sub(1)).rev() {
        let (head, below) = col.split_at_mut((r + 1) * width);
        for (v, &b) in head[r * width..].iter_mut().zip(&below[..width]) {
            *v = (*v).min(b + one);
        }
    }
    for v in col.iter_mut() {
        *v = *v * *v;
    }
    // d²(r, c) = min over |dc| < cap of dc² + col²(r, c + dc), computed only
    // between the row's first and last non-obstacle cells (0 elsewhere)
    let mut d2 = col.clone();
    let cap_cells = Into::<u64>::into(cap) as usize;
    for r in 0..height {
        let src = &col[r * width..(r + 1) * width];
        let Some(lo) = src.iter().position(|&v| v != zero) else {
            continue;
        };
        let hi = src.iter().rposition(|&v| v != zero).unwrap_or(lo) + 1;
        let out = &mut d2[r * width..(r + 1) * width];
        let mut dc_t = zero;
        for dc in 1..cap_cells.min(width) {
            dc_t = dc_t + one;
            let step = dc_t * dc_t;
            let right_end = hi.min(width - dc);
            if lo < right_end {
                for (o, &s) in out[lo..right_end].iter_mut().zip(&src[lo + dc..]) {
                    *o = (*o).min(s + step);
                }
            }
            let left_start = lo.max(dc);
            if left_start < hi {
                for (o, &s) in out[left_start..hi].iter_mut().zip(&src[left_start - dc..]) {
                    *o = (*o).min(s + step);
                }
            }
        }
    }
    d2
}

/// 4-connected components of cells where `member` holds; returns labels
/// (`NO_LABEL` elsewhere), numbered in row-major order of each component's
/// first cell, and sizes.
pub fn components4(width: usize, height: usize, member: impl Fn(usize) -> bool) -> (Vec<u32>, Vec<usize>) {
    let (runs, count) = runs4(width, height, member);
    let mut label = vec![NO_LABEL; width * height];
    let mut sizes = vec![0; count];
    for &(s, e, l) in &runs {
        label[s..e].fill(l);
        sizes[l as usize] += e - s;
    }
    (label, sizes)
}

/// The runs `(start, end, component)` of member cells, row by row in scan
/// order (cell indices `start..end`), and the number of 4-connected
/// components, numbered in row-major order of their first cell. Each run is
/// joined to the runs it touches in the row above by union–find.
pub(crate) fn runs4(width: usize, height: usize, member: impl Fn(usize) -> bool) -> (Vec<(usize, usize, u32)>, usize) {
    fn find(parent: &mut [u32], mut x: u32) -> u32 {
        while parent[x as usize] != x {
            parent[x as usize] = parent[parent[x as usize] as usize];
            x = parent[x as usize];
        }
        x
    }
    // (row start index, end index, provisional label), in scan order
    let mut runs: Vec<(usize, usize, u32)> = Vec::new();
    let mut parent: Vec<u32> = Vec::new();
    let mut prev_rows = 0..0; // the previous row's runs in `runs`
    for r in 0..height {
        let row_start = runs.len();
        let mut j = prev_rows.start;
        let mut c = 0;
        while c < width {
            if !member(r * width + c) {
                c += 1;
                continue;
            }
            let s = c;
            while c < width && member(r * width + c) {
                c += 1;
            }
            // runs above that overlap columns s..c
            while j < prev_rows.end && runs[j].1 - (r - 1) * width <= s {
                j += 1;
            }
            let mut label = NO_LABEL;
            let mut k = j;
            while k < prev_rows.end && runs[k].0 - (r - 1) * width < c {
                let above = find(&mut parent, runs[k].2);
                if label == NO_LABEL {
                    label = above;
                } else if above != label {
                    let (lo, hi) = (label.min(above), label.max(above));
                    parent[hi as usize] = lo;
                    label = lo;
                }
                k += 1;
            }
            if label == NO_LABEL {
                parent.push(parent.len() as u32);
                label = parent.len() as u32 - 1;
            }
            // the last overlapping run above may also touch the next run here
            j = k.saturating_sub(1).max(j);
            runs.push((r * width + s, r * width + c, label));
        }
        prev_rows = row_start..runs.len();
    }
    let mut dense = vec![NO_LABEL; parent.len()];
    let mut count = 0;
    for run in runs.iter_mut() {
        let root = find(&mut parent, run.2) as usize;
        if dense[root] == NO_LABEL {
            dense[root] = count;
            count += 1;
        }
        run.2 = dense[root];
    }
    (runs, count as usize)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn capped_distances_by_hand() {
        let obs = [true, false, false, false, false];
        assert_eq!(capped_squared_distances(5, 1, &obs, 10u16), vec![0, 1, 4, 9, 16]);
        // beyond the cap only "at least cap²" holds
        assert_eq!(capped_squared_distances(5, 1, &obs, 2u32), vec![0, 1, 4, 4, 4]);
        let obs = [false, false, false, false, true, false, false, false, false];
        assert_eq!(capped_squared_distances(3, 3, &obs, 10u16), vec![2, 1, 2, 1, 0, 1, 2, 1, 2]);
    }

    /// Reference 4-connected labelling by depth-first search.
    fn components_by_search(w: usize, h: usize, member: &[bool]) -> Vec<u32> {
        let mut label = vec![NO_LABEL; w * h];
        let mut next = 0;
        for s in 0..w * h {
            if !member[s] || label[s] != NO_LABEL {
                continue;
            }
            label[s] = next;
            let mut stack = vec![s];
            while let Some(i) = stack.pop() {
                let (r, c) = (i / w, i % w);
                let near = [
                    (r > 0).then(|| i - w),
                    (r + 1 < h).then(|| i + w),
                    (c > 0).then(|| i - 1),
                    (c + 1 < w).then(|| i + 1),
                ];
                for j in near.into_iter().flatten() {
                    if member[j] && label[j] == NO_LABEL {
                        label[j] = next;
                        stack.push(j);
                    }
                }
            }
            next += 1;
        }
        label
    }

    proptest::proptest! {
        #[test]
        fn capped_distances_match_brute_force(
            w in 1usize..12, h in 1usize..12, cap in 1usize..8,
            bits in proptest::collection::vec(proptest::bool::weighted(0.15), 144),
        ) {
            let obs = &bits[..w * h];
            let d2 = capped_squared_distances(w, h, obs, cap as u16);
            for (i, &got) in d2.iter().enumerate() {
                let (r, c) = ((i / w) as i64, (i % w) as i64);
                let exact = (0..w * h)
                    .filter(|&j| obs[j])
                    .map(|j| ((j / w) as i64 - r).pow(2) + ((j % w) as i64 - c).pow(2))
                    .min();
                let cap2 = (cap * cap) as i64;
                match exact {
                    Some(e) if e < cap2 => proptest::prop_assert_eq!(got as i64, e),
                    _ => proptest::prop_assert!(got as i64 >= cap2),
                }
            }
        }

        #[test]
        fn run_labelling_matches_search(
            w in 1usize..14, h in 1usize..14,
            bits in proptest::collection::vec(proptest::bool::weighted(0.55), 196),
        ) {
            let member = &bits[..w * h];
            let (label, sizes) = components4(w, h, |i| member[i]);
            proptest::prop_assert_eq!(&label, &components_by_search(w, h, member));
            for (l, &size) in sizes.iter().enumerate() {
                proptest::prop_assert_eq!(label.iter().filter(|&&x| x == l as u32).count(), size);
            }
        }
    }
}
