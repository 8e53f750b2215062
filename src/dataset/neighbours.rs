//! Neighbouring triples: the warm-started extra IK attempts of `gen_dataset --neighbours`.
//!
//! A certified attempt a = (a₀, a₁, a₂) (thumb, index, middle candidate indices) has
//! neighbours that move one finger f to a candidate c near its own, within
//! [`NEIGHBOUR_RADIUS`]: a with a_f replaced by c. A neighbour's IK starts from the
//! certified configuration ([`crate::optimisation::reach_from`]), one seed instead of the
//! planned attempt's screen of wrist seeds, so it costs a fraction of one.
//!
//! # Order
//! By rank, then finger: every finger's nearest candidate (thumb, index, middle), then every
//! finger's second nearest, and so on, keeping those the caller's test admits (the pruning
//! stages 1–4, [`super::triples`]) until `k` are found or the radius is exhausted.
//!
//! # Uniqueness
//! A neighbour n is never a planned attempt, and it belongs to one planned attempt only: its
//! *parent*, the first attempt in plan order that differs from n in one finger. Only the
//! parent tries n. So no two units, shards or parents make the same assignment, and no unit
//! needs to know what another found.

use super::candidates::SurfacePoints;
use crate::math::Real;
use std::collections::{HashMap, HashSet};

/// How far a neighbour's moved contact may be from the one it replaces, metres: about two
/// candidate spacings on the scans (256 candidates), so the certified configuration is a
/// near warm start.
pub const NEIGHBOUR_RADIUS: Real = 0.025;

/// The neighbours of a pose's planned attempts (module docs).
#[derive(Clone, Debug)]
pub struct Neighbours<'a> {
    planned: &'a [[u32; 3]],
    /// Per candidate, the other candidates within [`NEIGHBOUR_RADIUS`], nearest first (ties
    /// by index).
    near: Vec<Vec<u32>>,
    /// Per finger f, keyed by the other two fingers' candidates: the first planned attempt
    /// with those.
    first: [HashMap<(u32, u32), usize>; 3],
    set: HashSet<[u32; 3]>,
}

/// The candidates of `a` other than finger `f`'s, in finger order.
fn others(a: &[u32; 3], f: usize) -> (u32, u32) {
    match f {
        0 => (a[1], a[2]),
        1 => (a[0], a[2]),
        _ => (a[0], a[1]),
    }
}

impl<'a> Neighbours<'a> {
    /// The index of `planned` (a pose's attempts, plan order) over `cands`.
    pub fn new(cands: &SurfacePoints, planned: &'a [[u32; 3]]) -> Self {
        let p = &cands.points;
        let r2 = NEIGHBOUR_RADIUS * NEIGHBOUR_RADIUS;
        let near = (0..p.len())
            .map(|i| {
                let mut by: Vec<(Real, u32)> = (0..p.len())
                    .filter(|&j| j != i)
                    .map(|j| ((p[i] - p[j]).norm_squared(), j as u32))
                    .filter(|&(d2, _)| d2 <= r2)
                    .collect();
                by.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                by.into_iter().map(|(_, j)| j).collect()
            })
            .collect();
        let mut first: [HashMap<(u32, u32), usize>; 3] = Default::default();
        for (k, a) in planned.iter().enumerate() {
            for (f, map) in first.iter_mut().enumerate() {
                map.entry(others(a, f)).or_insert(k);
            }
        }
        Self {
            planned,
            near,
            first,
            set: planned.iter().copied().collect(),
        }
    }

    /// The first planned attempt one finger away from `n`, over every finger that may have
    /// moved.
    fn parent(&self, n: &[u32; 3]) -> Option<usize> {
        (0..3)
            .filter_map(|f| self.first[f].get(&others(n, f)).copied())
            .min()
    }

    /// Up to `k` neighbours of planned attempt `index` (module docs: order, uniqueness), each
    /// admitted by `admit`.
    pub fn of(
        &self,
        index: usize,
        k: usize,
        mut admit: impl FnMut([u32; 3]) -> bool,
    ) -> Vec<[u32; 3]> {
        let a = self.planned[index];
        let mut out = Vec::new();
        let deepest = a
            .iter()
            .map(|&c| self.near[c as usize].len())
            .max()
            .unwrap_or(0);
        for rank in 0..deepest {
            for f in 0..3 {
                if out.len() >= k {
                    return out;
                }
                let Some(&c) = self.near[a[f] as usize].get(rank) else {
                    continue;
                };
                if a.contains(&c) {
                    continue;
                }
                let mut n = a;
                n[f] = c;
                if self.set.contains(&n) || self.parent(&n) != Some(index) {
                    continue;
                }
                if admit(n) {
                    out.push(n);
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{Point3, Vec3};

    /// Candidates on a line, 1/128 m apart (exact in binary, so equal distances tie).
    fn line(n: usize) -> SurfacePoints {
        SurfacePoints {
            points: (0..n)
                .map(|i| Point3::new(i as Real / 128.0, 0.0, 0.0))
                .collect(),
            normals: vec![Vec3::z(); n],
        }
    }

    #[test]
    fn neighbours_move_one_finger_nearest_first() {
        let c = line(20);
        let planned = [[0, 10, 19]];
        let nb = Neighbours::new(&c, &planned);
        let got = nb.of(0, 6, |_| true);
        assert_eq!(
            got,
            vec![
                [1, 10, 19],
                [0, 9, 19],
                [0, 10, 18],
                [2, 10, 19],
                [0, 11, 19],
                [0, 10, 17]
            ]
        );
        // Within the radius only: candidate 0 has 3 others within 2.5 cm.
        let all = nb.of(0, 100, |_| true);
        assert_eq!(all.iter().filter(|n| n[1] == 10 && n[2] == 19).count(), 3);
        assert_eq!(all.len(), 3 + 6 + 3);
        assert!(all
            .iter()
            .all(|n| (0..3).filter(|&f| n[f] != planned[0][f]).count() == 1));
    }

    #[test]
    fn each_neighbour_has_one_parent_and_is_never_planned() {
        let c = line(30);
        // Attempts 0 and 1 share index and middle; 2 is a neighbour of 0; [2, 10, 20] is
        // one finger from 0 (the thumb) and from 4 (the index).
        let planned = [
            [0, 10, 20],
            [3, 10, 20],
            [1, 10, 20],
            [5, 15, 25],
            [2, 11, 20],
        ];
        let nb = Neighbours::new(&c, &planned);
        let mut seen = HashSet::new();
        for i in 0..planned.len() {
            for n in nb.of(i, 100, |_| true) {
                assert!(!planned.contains(&n), "{n:?} is planned");
                assert!(seen.insert(n), "{n:?} has two parents");
            }
        }
        // The thumb moves of attempts 1 and 2 all belong to attempt 0, the first with
        // (index, middle) = (10, 20).
        assert!(nb.of(1, 100, |_| true).iter().all(|n| n[0] == 3));
        assert!(nb.of(2, 100, |_| true).iter().all(|n| n[0] == 1));
        assert!(nb.of(0, 100, |_| true).contains(&[2, 10, 20]));
        // A neighbour one finger from two attempts belongs to the first.
        assert!(!nb.of(4, 100, |_| true).contains(&[2, 10, 20]));
        // The admit test is honoured.
        assert!(nb.of(3, 100, |n| n[0] == 5).iter().all(|n| n[0] == 5));
    }
}
