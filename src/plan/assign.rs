//! Assigning UAVs to arrival points (issue 20): the assignment whose longest time is least
//! (a bottleneck assignment: bisection over the costs with a bipartite matching), and
//! among those the least total (the Hungarian method). Pure, over a cost matrix.
//!
//! Part of the pipeline (`plan`): imports nothing of the crate.

/// An assignment's quality: its longest time, then its total (smaller is better).
#[derive(Debug, Clone, Copy, PartialEq, PartialOrd)]
pub struct Score(pub f64, pub f64);

/// The assignment of rows (UAVs) to columns (points) whose largest cost is least, and
/// among those the least total: per row its column, with its score; `None` where every
/// assignment has an infinite cost.
pub fn assign(costs: &[Vec<f64>]) -> Option<(Score, Vec<usize>)> {
    let n = costs.len();
    let mut levels: Vec<f64> = costs.iter().flatten().copied().filter(|c| c.is_finite()).collect();
    levels.sort_by(f64::total_cmp);
    levels.dedup();
    // The least level under which a perfect matching exists (binary search).
    let fits = |cap: f64| matching(costs, cap).is_some();
    let (mut lo, mut hi) = (0usize, levels.len());
    if hi == 0 || !fits(levels[hi - 1]) {
        return None;
    }
    while lo < hi {
        let mid = (lo + hi) / 2;
        if fits(levels[mid]) { hi = mid } else { lo = mid + 1 }
    }
    let cap = levels[lo];
    let capped: Vec<Vec<f64>> =
        costs.iter().map(|r| r.iter().map(|&c| if c <= cap { c } else { f64::INFINITY }).collect()).collect();
    let order = hungarian(&capped).or_else(|| matching(costs, cap))?;
    let total = (0..n).map(|i| costs[i][order[i]]).sum();
    Some((Score(cap, total), order))
}

/// A perfect matching using only costs at most `cap` (Kuhn's augmenting paths).
fn matching(costs: &[Vec<f64>], cap: f64) -> Option<Vec<usize>> {
    let n = costs.len();
    let mut col_of_row = vec![usize::MAX; n];
    let mut row_of_col = vec![usize::MAX; n];
    fn augment(
        r: usize,
        costs: &[Vec<f64>],
        cap: f64,
        seen: &mut [bool],
        row_of_col: &mut [usize],
        col_of_row: &mut [usize],
    ) -> bool {
        for c in 0..costs.len() {
            if costs[r][c] <= cap && !seen[c] {
                seen[c] = true;
                if row_of_col[c] == usize::MAX || augment(row_of_col[c], costs, cap, seen, row_of_col, col_of_row) {
                    row_of_col[c] = r;
                    col_of_row[r] = c;
                    return true;
                }
            }
        }
        false
    }
    for r in 0..n {
        let mut seen = vec![false; n];
        if !augment(r, costs, cap, &mut seen, &mut row_of_col, &mut col_of_row) {
            return None;
        }
    }
    Some(col_of_row)
}

/// The least-total assignment (Hungarian method with potentials, O(n^3)); `None` where
/// every assignment uses an infinite cost.
pub fn hungarian(costs: &[Vec<f64>]) -> Option<Vec<usize>> {
    let n = costs.len();
    // Infinite costs as a large finite one, so the potentials stay finite.
    let big = 1.0 + costs.iter().flatten().copied().filter(|c| c.is_finite()).fold(0.0, |a: f64, c| a + c.abs());
    let c = |i: usize, j: usize| if costs[i][j].is_finite() { costs[i][j] } else { big * (n as f64 + 1.0) };
    let (mut u, mut v) = (vec![0.0; n + 1], vec![0.0; n + 1]);
    let (mut p, mut way) = (vec![0usize; n + 1], vec![0usize; n + 1]);
    for i in 1..=n {
        p[0] = i;
        let mut j0 = 0;
        let mut minv = vec![f64::INFINITY; n + 1];
        let mut used = vec![false; n + 1];
        loop {
            used[j0] = true;
            let (i0, mut delta, mut j1) = (p[j0], f64::INFINITY, 0);
            for j in 1..=n {
                if !used[j] {
                    let cur = c(i0 - 1, j - 1) - u[i0] - v[j];
                    if cur < minv[j] {
                        minv[j] = cur;
                        way[j] = j0;
                    }
                    if minv[j] < delta {
                        delta = minv[j];
                        j1 = j;
                    }
                }
            }
            for j in 0..=n {
                if used[j] {
                    u[p[j]] += delta;
                    v[j] -= delta;
                } else {
                    minv[j] -= delta;
                }
            }
            j0 = j1;
            if p[j0] == 0 {
                break;
            }
        }
        loop {
            let j1 = way[j0];
            p[j0] = p[j1];
            j0 = j1;
            if j0 == 0 {
                break;
            }
        }
    }
    let mut order = vec![0; n];
    for j in 1..=n {
        order[p[j] - 1] = j - 1;
    }
    (0..n).all(|i| costs[i][order[i]].is_finite()).then_some(order)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_bottleneck_assignment_makes_the_longest_shortest() {
        // The diagonal's longest is 100; row 2 on column 0 (9), rows 0 and 1 on columns 1
        // and 2 (5 each) make the longest 9.
        let c = vec![vec![1.0, 5.0, 10.0], vec![10.0, 1.0, 5.0], vec![9.0, 50.0, 100.0]];
        let (score, order) = assign(&c).unwrap();
        assert_eq!(score.0, 9.0);
        assert_eq!(order, vec![1, 2, 0]);
        assert_eq!(score.1, 19.0);
        let inf = f64::INFINITY;
        assert!(assign(&[vec![inf, 1.0], vec![inf, 2.0]]).is_none());
    }

    #[test]
    fn the_hungarian_method_finds_the_least_total() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        for _ in 0..200 {
            let n = rng.gen_range(1..6);
            let c: Vec<Vec<f64>> = (0..n).map(|_| (0..n).map(|_| rng.gen_range(0.0..10.0)).collect()).collect();
            let order = hungarian(&c).unwrap();
            let total: f64 = (0..n).map(|i| c[i][order[i]]).sum();
            // Against every permutation.
            let mut perm: Vec<usize> = (0..n).collect();
            let mut best = f64::INFINITY;
            permutations(&mut perm, 0, &mut |p| best = best.min((0..n).map(|i| c[i][p[i]]).sum()));
            assert!((total - best).abs() < 1e-9, "{total} vs {best}");
        }
    }

    fn permutations(p: &mut Vec<usize>, k: usize, f: &mut dyn FnMut(&[usize])) {
        if k == p.len() {
            return f(p);
        }
        for i in k..p.len() {
            p.swap(k, i);
            permutations(p, k + 1, f);
            p.swap(k, i);
        }
    }
}
