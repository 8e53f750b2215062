//! A uniform grid over a fixed point set, for "all points in this box" queries.
//!
//! Cells are stored compressed (counting sort), so a query touches only the cells that overlap
//! the query box and allocates nothing.

use crate::math::{Point3, Real, Vec3};

/// A static point set bucketed into cubic cells.
#[derive(Clone, Debug)]
pub struct PointGrid {
    points: Vec<Point3>,
    origin: Point3,
    cell: Real,
    dims: [usize; 3],
    /// `cell_start[c]..cell_start[c + 1]` indexes `order` for cell `c`.
    cell_start: Vec<u32>,
    order: Vec<u32>,
    /// The largest distance of a point from its cell's centre: at most half the cell's
    /// diagonal, more only in the last cells when the dimensions are capped.
    cell_radius: Real,
}

impl PointGrid {
    /// Buckets `points` into cells of side `cell` metres (> 0). Non-finite points are dropped.
    pub fn new(points: Vec<Point3>, cell: Real) -> Self {
        let points: Vec<Point3> = points
            .into_iter()
            .filter(|p| p.coords.iter().all(|x| x.is_finite()))
            .collect();
        let cell = if cell.is_finite() && cell > 0.0 {
            cell
        } else {
            0.01
        };
        let (lo, hi) = points.iter().fold(
            (
                Point3::new(Real::MAX, Real::MAX, Real::MAX),
                Point3::new(Real::MIN, Real::MIN, Real::MIN),
            ),
            |(lo, hi), p| (lo.inf(p), hi.sup(p)),
        );
        let origin = if points.is_empty() {
            Point3::origin()
        } else {
            lo
        };
        let extent = if points.is_empty() {
            Vec3::zeros()
        } else {
            hi - lo
        };
        let dims = [0, 1, 2].map(|k| ((extent[k] / cell).floor() as usize + 1).min(1 << 10));
        let n_cells = dims[0] * dims[1] * dims[2];
        let mut grid = Self {
            points,
            origin,
            cell,
            dims,
            cell_start: vec![0; n_cells + 1],
            order: Vec::new(),
            cell_radius: 0.0,
        };
        let cells: Vec<usize> = grid.points.iter().map(|p| grid.cell_of(p)).collect();
        for &c in &cells {
            grid.cell_start[c + 1] += 1;
        }
        for c in 0..n_cells {
            grid.cell_start[c + 1] += grid.cell_start[c];
        }
        let mut fill = grid.cell_start.clone();
        grid.order = vec![0; grid.points.len()];
        for (i, &c) in cells.iter().enumerate() {
            grid.order[fill[c] as usize] = i as u32;
            fill[c] += 1;
        }
        grid.cell_radius = cells
            .iter()
            .zip(&grid.points)
            .map(|(&c, p)| (p - grid.cell_centre(c)).norm())
            .fold(0.0, Real::max);
        grid
    }

    /// The centre of cell `c`.
    fn cell_centre(&self, c: usize) -> Point3 {
        let (i, rest) = (c % self.dims[0], c / self.dims[0]);
        let (j, k) = (rest % self.dims[1], rest / self.dims[1]);
        self.origin + (Vec3::new(i as Real, j as Real, k as Real) + Vec3::repeat(0.5)) * self.cell
    }

    /// The stored points.
    pub fn points(&self) -> &[Point3] {
        &self.points
    }

    fn coord(&self, x: Real, k: usize) -> usize {
        (((x - self.origin[k]) / self.cell).floor().max(0.0) as usize).min(self.dims[k] - 1)
    }

    fn cell_of(&self, p: &Point3) -> usize {
        let [i, j, k] = [0, 1, 2].map(|a| self.coord(p[a], a));
        (k * self.dims[1] + j) * self.dims[0] + i
    }

    /// The lowest and highest cell coordinates of the cells overlapping the box `[lo, hi]`;
    /// `None` when no point can lie in it.
    fn cell_range(&self, lo: &Point3, hi: &Point3) -> Option<([usize; 3], [usize; 3])> {
        if self.points.is_empty() {
            return None;
        }
        for a in 0..3 {
            let top = self.origin[a] + self.cell * self.dims[a] as Real;
            if hi[a] < self.origin[a] || lo[a] > top {
                return None;
            }
        }
        let l = [0, 1, 2].map(|a| self.coord(lo[a], a));
        let h = [0, 1, 2].map(|a| self.coord(hi[a], a));
        Some((l, h))
    }

    /// Calls `f(index, point)` for every point in cells overlapping the box `[lo, hi]` (a
    /// superset of the points inside it).
    pub fn for_each_near(&self, lo: &Point3, hi: &Point3, mut f: impl FnMut(usize, &Point3)) {
        self.for_each_near_pruned(lo, hi, &mut (), |_, _, _| true, |_, i, p| f(i, p));
    }

    /// [`PointGrid::for_each_near`], cell by cell in the same order, with a test first:
    /// `keep(state, centre, radius)` is asked of each cell (every point of the cell lies
    /// within `radius` of `centre`) and a cell it refuses is skipped whole. `f(state, index,
    /// point)` may change `state`, and later cells are judged by the changed state; the points
    /// it visits come in the order `for_each_near` gives them.
    pub fn for_each_near_pruned<S>(
        &self,
        lo: &Point3,
        hi: &Point3,
        state: &mut S,
        keep: impl Fn(&S, &Point3, Real) -> bool,
        mut f: impl FnMut(&mut S, usize, &Point3),
    ) {
        let Some((l, h)) = self.cell_range(lo, hi) else {
            return;
        };
        for k in l[2]..=h[2] {
            for j in l[1]..=h[1] {
                let row = (k * self.dims[1] + j) * self.dims[0];
                for c in row + l[0]..=row + h[0] {
                    let (s, e) = (self.cell_start[c], self.cell_start[c + 1]);
                    if s == e || !keep(state, &self.cell_centre(c), self.cell_radius) {
                        continue;
                    }
                    for &i in &self.order[s as usize..e as usize] {
                        f(state, i as usize, &self.points[i as usize]);
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_pruned_query_skips_whole_cells_and_keeps_the_order_of_the_rest() {
        let pts: Vec<Point3> = (0..2000)
            .map(|i| {
                let t = i as Real;
                Point3::new((t * 0.37).sin(), (t * 0.71).cos(), (t * 0.13).sin() * 0.5)
            })
            .collect();
        let grid = PointGrid::new(pts.clone(), 0.1);
        let (lo, hi) = (Point3::new(-0.6, -0.5, -0.3), Point3::new(0.4, 0.6, 0.2));
        let mut all = Vec::new();
        grid.for_each_near(&lo, &hi, |i, _| all.push(i));
        // Cells refused while fewer than 40 points were visited, then every cell kept.
        let mut refused: Vec<(Point3, Real)> = Vec::new();
        let mut seen = Vec::new();
        let refusals = std::cell::RefCell::new(&mut refused);
        grid.for_each_near_pruned(
            &lo,
            &hi,
            &mut seen,
            |seen: &Vec<usize>, centre, radius| {
                let keep = seen.len() >= 40 || centre.x > 0.0;
                if !keep {
                    refusals.borrow_mut().push((*centre, radius));
                }
                keep
            },
            |seen, i, p| {
                assert_eq!(p, &pts[i]);
                seen.push(i)
            },
        );
        assert!(!refused.is_empty() && seen.len() >= 40 && seen.len() < all.len());
        // What was visited is `for_each_near`'s sequence with some points left out ...
        let mut rest = all.iter();
        assert!(seen.iter().all(|i| rest.any(|j| j == i)));
        // ... and each point left out lies in a refused cell's ball.
        for i in all.iter().filter(|i| !seen.contains(i)) {
            assert!(
                refused.iter().any(|(c, r)| (pts[*i] - c).norm() <= *r),
                "point {i} skipped outside every refused cell"
            );
        }
        // The balls are no bigger than half a cell's diagonal here (no capped dimension).
        assert!(refused
            .iter()
            .all(|(_, r)| *r <= 0.1 * 3f64.sqrt() / 2.0 + 1e-12));
    }

    #[test]
    fn box_query_finds_exactly_the_points_inside_among_its_candidates() {
        let pts: Vec<Point3> = (0..1000)
            .map(|i| {
                let t = i as Real;
                Point3::new((t * 0.37).sin(), (t * 0.71).cos(), (t * 0.13).sin() * 0.5)
            })
            .collect();
        let grid = PointGrid::new(pts.clone(), 0.1);
        let (lo, hi) = (Point3::new(-0.2, -0.3, -0.1), Point3::new(0.4, 0.1, 0.2));
        let inside = |p: &Point3| (0..3).all(|a| p[a] >= lo[a] && p[a] <= hi[a]);
        let mut found = Vec::new();
        grid.for_each_near(&lo, &hi, |i, p| {
            if inside(p) {
                found.push(i)
            }
        });
        found.sort();
        let want: Vec<usize> = (0..pts.len()).filter(|&i| inside(&pts[i])).collect();
        assert_eq!(found, want);
        assert!(!want.is_empty());
    }
}
