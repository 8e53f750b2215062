//! PointNet++ grouping indices, computed in plain Rust outside autodiff: farthest-point
//! sampling picks the centroids, ball query picks each centroid's neighbours.
//!
//! Both follow the reference CUDA kernels of PointNet++ (Qi et al. 2017), so that a network
//! trained here groups points exactly as the original code does:
//! - FPS starts at point 0 and repeatedly adds the point whose squared distance to the chosen
//!   set is largest (the first such index on ties);
//! - ball query scans the points in index order, keeps the first `k` with squared distance
//!   `< r²` to the centroid and pads the rest with the first one kept.

/// Farthest-point sampling: the indices of `m` points of `points` that cover them evenly.
///
/// Returns `min(m, n)` indices; the first is 0. Cost O(n·m).
pub fn farthest_point_sample(points: &[[f32; 3]], m: usize) -> Vec<usize> {
    let n = points.len();
    let m = m.min(n);
    let mut chosen = Vec::with_capacity(m);
    if m == 0 {
        return chosen;
    }
    let mut dist2 = vec![f32::INFINITY; n];
    let mut last = 0usize;
    chosen.push(last);
    while chosen.len() < m {
        let c = points[last];
        let mut best = 0usize;
        let mut best_d = -1.0f32;
        for (i, (p, d)) in points.iter().zip(dist2.iter_mut()).enumerate() {
            let e = sq_dist(p, &c);
            if e < *d {
                *d = e;
            }
            if *d > best_d {
                best_d = *d;
                best = i;
            }
        }
        last = best;
        chosen.push(last);
    }
    chosen
}

/// Ball query: for each centroid, `k` indices into `points` within `radius` of it.
///
/// Returns a row-major `centroids.len() × k` index table. A centroid with fewer than `k`
/// neighbours repeats its first neighbour; one with none (impossible when the centroids are
/// drawn from `points`) gets index 0 everywhere.
pub fn ball_query(
    points: &[[f32; 3]],
    centroids: &[[f32; 3]],
    radius: f32,
    k: usize,
) -> Vec<usize> {
    let r2 = radius * radius;
    let mut out = Vec::with_capacity(centroids.len() * k);
    for c in centroids {
        let start = out.len();
        for (i, p) in points.iter().enumerate() {
            if sq_dist(p, c) < r2 {
                out.push(i);
                if out.len() - start == k {
                    break;
                }
            }
        }
        let first = out.get(start).copied().unwrap_or(0);
        out.resize(start + k, first);
    }
    out
}

#[inline]
fn sq_dist(a: &[f32; 3], b: &[f32; 3]) -> f32 {
    let d = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
}
