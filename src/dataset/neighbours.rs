//! Neighbouring triples: the warm-started extra IK attempts of `gen_dataset --neighbours`.
//!
//! A certified attempt a = (a₀, a₁, a₂) (thumb, index, middle candidate indices) has
//! neighbours that move one finger f to a candidate c near its own, within
//! [`NEIGHBOUR_RADIUS`]: a with a_f replaced by c. A neighbour's IK starts from the
//! certified configuration ([`crate::optimisation::reach_from`]), one seed instead of the
//! planned attempt's screen of wrist seeds, so it costs a fraction of one.
//!
//! # Flood
//! From a certified planned attempt the neighbours are tried breadth first: each that
//! certifies has its own neighbours tried in turn, warm-started from *its* configuration,
//! so the search walks one finger at a time across the connected region of certified
//! assignments around the planned one, until `k` attempts have been made.
//!
//! # Order
//! Breadth first over certified assignments; around each, by rank, then finger: every
//! finger's nearest candidate (thumb, index, middle), then every finger's second nearest,
//! and so on, keeping those the caller's test admits (the pruning stages 1–4,
//! [`super::triples`]).
//!
//! # Uniqueness
//! A neighbour n is never a planned attempt, and it belongs to one planned attempt only: its
//! *owner*, the planned attempt p nearest to it by Σ_f ‖x(n_f) − x(p_f)‖ (the three contact
//! positions; ties by plan order). A flood tries only the assignments its planned attempt
//! owns, and each at most once. So no two units, shards or floods make the same
//! assignment, and no unit needs to know what another found.

use super::candidates::SurfacePoints;
use crate::math::Real;
use std::collections::{HashSet, VecDeque};
use std::ops::ControlFlow;

/// How far a neighbour's moved contact may be from the one it replaces, metres: about two
/// candidate spacings on the scans (256 candidates), so the certified configuration is a
/// near warm start.
pub const NEIGHBOUR_RADIUS: Real = 0.025;

/// The neighbours of a pose's planned attempts (module docs).
#[derive(Clone, Debug)]
pub struct Neighbours<'a> {
    cands: &'a SurfacePoints,
    planned: &'a [[u32; 3]],
    /// Per candidate, the other candidates within [`NEIGHBOUR_RADIUS`], nearest first (ties
    /// by index).
    near: Vec<Vec<u32>>,
    set: HashSet<[u32; 3]>,
}

impl<'a> Neighbours<'a> {
    /// The index of `planned` (a pose's attempts, plan order) over `cands`.
    pub fn new(cands: &'a SurfacePoints, planned: &'a [[u32; 3]]) -> Self {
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
        Self {
            cands,
            planned,
            near,
            set: planned.iter().copied().collect(),
        }
    }

    /// Σ_f ‖x(a_f) − x(b_f)‖, metres.
    fn distance(&self, a: &[u32; 3], b: &[u32; 3]) -> Real {
        let p = &self.cands.points;
        (0..3)
            .map(|f| (p[a[f] as usize] - p[b[f] as usize]).norm())
            .sum()
    }

    /// The planned attempt that owns `n` (module docs, uniqueness).
    fn owner(&self, n: &[u32; 3]) -> Option<usize> {
        self.planned
            .iter()
            .enumerate()
            .map(|(k, p)| (self.distance(n, p), k))
            .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)))
            .map(|(_, k)| k)
    }

    /// The one-finger moves of `a` in the module's order.
    fn moves(&self, a: [u32; 3]) -> impl Iterator<Item = [u32; 3]> + '_ {
        let deepest = a
            .iter()
            .map(|&c| self.near[c as usize].len())
            .max()
            .unwrap_or(0);
        (0..deepest).flat_map(move |rank| {
            (0..3).filter_map(move |f| {
                let &c = self.near[a[f] as usize].get(rank)?;
                if a.contains(&c) {
                    return None;
                }
                let mut n = a;
                n[f] = c;
                Some(n)
            })
        })
    }

    /// The flood from planned attempt `index`, certified as `root` (module docs): up to `k`
    /// calls of `attempt(n, from)`, each for an assignment `n` that `index` owns and `admit`
    /// passes, with `from` the certified result of the assignment it was reached from.
    /// `attempt` continues with `n`'s own result when it certifies (else `None`), or breaks
    /// to end the flood. Returns the attempts made.
    pub fn flood<Q>(
        &self,
        index: usize,
        root: Q,
        k: usize,
        mut admit: impl FnMut([u32; 3]) -> bool,
        mut attempt: impl FnMut([u32; 3], &Q) -> ControlFlow<(), Option<Q>>,
    ) -> usize {
        let start = self.planned[index];
        let mut seen = HashSet::from([start]);
        let mut queue = VecDeque::from([(start, root)]);
        let mut made = 0;
        while let Some((a, from)) = queue.pop_front() {
            for n in self.moves(a) {
                if made >= k {
                    return made;
                }
                if !seen.insert(n)
                    || self.set.contains(&n)
                    || self.owner(&n) != Some(index)
                    || !admit(n)
                {
                    continue;
                }
                made += 1;
                match attempt(n, &from) {
                    ControlFlow::Continue(Some(q)) => queue.push_back((n, q)),
                    ControlFlow::Continue(None) => {}
                    ControlFlow::Break(()) => return made,
                }
            }
        }
        made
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

    /// The assignments a flood tries, with `certifies` deciding which it expands.
    fn tried(
        nb: &Neighbours,
        index: usize,
        k: usize,
        certifies: impl Fn(&[u32; 3]) -> bool,
    ) -> Vec<[u32; 3]> {
        let mut got = Vec::new();
        let made = nb.flood(
            index,
            (),
            k,
            |_| true,
            |n, _| {
                got.push(n);
                ControlFlow::Continue(certifies(&n).then_some(()))
            },
        );
        assert_eq!(made, got.len());
        got
    }

    #[test]
    fn neighbours_move_one_finger_nearest_first() {
        let c = line(20);
        let planned = [[0, 10, 19]];
        let nb = Neighbours::new(&c, &planned);
        assert_eq!(
            tried(&nb, 0, 6, |_| false),
            vec![
                [1, 10, 19],
                [0, 9, 19],
                [0, 10, 18],
                [2, 10, 19],
                [0, 11, 19],
                [0, 10, 17]
            ]
        );
        // Nothing certifies, so only one finger moves, within the radius only: candidate 0
        // has 3 others within 2.5 cm.
        let all = tried(&nb, 0, 100, |_| false);
        assert_eq!(all.iter().filter(|n| n[1] == 10 && n[2] == 19).count(), 3);
        assert_eq!(all.len(), 3 + 6 + 3);
        assert!(all
            .iter()
            .all(|n| (0..3).filter(|&f| n[f] != planned[0][f]).count() == 1));
    }

    #[test]
    fn a_flood_walks_the_certified_region_one_finger_at_a_time() {
        let c = line(12);
        let planned = [[0, 5, 11]];
        let nb = Neighbours::new(&c, &planned);
        // Everything certifies: every ordered triple of distinct candidates is reached once.
        let all = tried(&nb, 0, usize::MAX, |_| true);
        assert_eq!(all.len(), 12 * 11 * 10 - 1);
        assert_eq!(all.iter().collect::<HashSet<_>>().len(), all.len());
        // The budget stops it.
        assert_eq!(tried(&nb, 0, 40, |_| true), all[..40]);
        // Only certified assignments are expanded: with the thumb's moves failing, the thumb
        // never leaves candidate 0.
        let held = tried(&nb, 0, usize::MAX, |n| n[0] == 0);
        let mut expanded = vec![planned[0]];
        for n in &held {
            assert!(
                expanded
                    .iter()
                    .any(|e| (0..3).filter(|&f| n[f] != e[f]).count() == 1),
                "{n:?} is not one finger from a certified assignment"
            );
            if n[0] == 0 {
                expanded.push(*n);
            }
        }
        assert!(held.iter().any(|n| n[0] != 0));
        assert!(held.iter().all(|n| n[0] <= 3));
    }

    #[test]
    fn each_assignment_has_one_owner_and_is_never_planned() {
        let c = line(30);
        let planned = [
            [0, 10, 20],
            [3, 10, 20],
            [1, 10, 20],
            [5, 15, 25],
            [2, 11, 20],
        ];
        let nb = Neighbours::new(&c, &planned);
        // The owner by brute force: nearest by Σ |x_a − x_b| on the line, ties by order.
        let owner = |n: &[u32; 3]| {
            (0..planned.len())
                .min_by_key(|&k| {
                    let d: i64 = (0..3)
                        .map(|f| (n[f] as i64 - planned[k][f] as i64).abs())
                        .sum();
                    (d, k)
                })
                .unwrap()
        };
        let mut seen = HashSet::new();
        for i in 0..planned.len() {
            let got = tried(&nb, i, 2000, |_| true);
            assert!(!got.is_empty());
            for n in got {
                assert!(!planned.contains(&n), "{n:?} is planned");
                assert!(seen.insert(n), "{n:?} tried twice");
                assert_eq!(owner(&n), i, "{n:?} tried by {i}");
            }
        }
        // The admit test is honoured.
        let mut admitted = Vec::new();
        nb.flood(
            3,
            (),
            100,
            |n| n[0] == 5,
            |n, _| {
                admitted.push(n);
                ControlFlow::Continue(Some(()))
            },
        );
        assert!(!admitted.is_empty() && admitted.iter().all(|n| n[0] == 5));
        // A break ends the flood at once.
        let mut made = Vec::new();
        let n = nb.flood(
            0,
            (),
            100,
            |_| true,
            |a, _| {
                made.push(a);
                if made.len() == 3 {
                    ControlFlow::Break(())
                } else {
                    ControlFlow::Continue(Some(()))
                }
            },
        );
        assert_eq!((n, made.len()), (3, 3));
    }
}
