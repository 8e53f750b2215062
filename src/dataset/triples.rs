//! Enumeration of all C(N, 3) candidate triples and the cheap pruning stages before IK
//! (issue 5, stages 1–4), cheapest first.
//!
//! 1. **Distance**: every pair at least `min_pair_distance` apart (3 cm, as in the original
//!    code).
//! 2. **Friction cones**: a necessary condition for force balance. The finger forces lie in
//!    the cones Cᵢ of half-angle α = atan μ about the inward normals uᵢ = −n̂ᵢ, and they are
//!    nonzero (f_min > 0). If some direction d has uᵢ·d > sin α for every i, each cone lies
//!    in the open half-space d·f > 0 (the angle between any f ∈ Cᵢ and d is below
//!    ∠(uᵢ, d) + α < π/2), so Σ fᵢ = 0 is impossible and the triple is dropped. The witnesses
//!    tried are the normalised sums of every non-empty subset of {u₁, u₂, u₃}.
//! 3. **Hand span**: for each of the 6 assignments of the triple to (thumb, index, middle),
//!    each finger pair must be within the hand's span ([`HandSpan::admits`]); the triple
//!    survives with the assignments that pass.
//! 4. **Wrench QP**: J ≤ `j_max` (Eq. 5 at μ = `mu`, the exact cone, f_min = 1 N, torque
//!    length = the object's radius) by the dense solver. J does not depend on the assignment.
//!
//! The friction coefficient of stages 2 and 4 (0.4, the original code's dataset filter) is at
//! least the certificate's (0.3): any triple a stage drops could not certify either.
//!
//! Stages 1–3 cost nanoseconds per triple and run on all C(N, 3) triples, in parallel over the
//! first index with rayon, collected in index order. Stage 4 costs ~10 µs per triple, so
//! [`select_attempts`] runs it lazily over the survivors in the caller's (shuffled) order and
//! stops once a cap of IK attempts is filled. Triples whose candidate contacts already close
//! at the certificate's friction and ε go first, and within them the assignments whose thumb
//! opposes the fingers, since those certify far more often; the rest follow. Nothing here
//! depends on the number of threads.

use super::candidates::{HandSpan, SurfacePoints};
use crate::math::{Point3, Real, Vec3};
use crate::wrench::dense::DenseWrenchQp;
use crate::wrench::qp::WrenchStatus;
use crate::wrench::{Contact, WrenchConfig, WrenchError, WrenchSolver};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicUsize, Ordering};

/// The 6 assignments: `PERMUTATIONS[k][f]` is the position in the triple of finger f
/// (contact order: thumb, index, middle).
pub const PERMUTATIONS: [[usize; 3]; 6] = [
    [0, 1, 2],
    [0, 2, 1],
    [1, 0, 2],
    [1, 2, 0],
    [2, 0, 1],
    [2, 1, 0],
];

/// Parameters of stages 1–4.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PruneConfig {
    /// Stage 1: smallest distance between two contacts, metres.
    pub min_pair_distance: Real,
    /// Stages 2 and 4: friction coefficient μ (by default the certificate's, so pruning
    /// removes nothing the certificate would keep).
    pub mu: Real,
    /// Stage 4: largest J, N² (f_min = 1 N).
    pub j_max: Real,
    /// Stage 3: how far a contact may lie from its tip centre (the band's d_max), metres.
    pub tip_depth: Real,
}

impl Default for PruneConfig {
    fn default() -> Self {
        Self {
            min_pair_distance: 0.03,
            mu: crate::grasp::certify::DEFAULT_FRICTION,
            j_max: 1e-4,
            tip_depth: 0.9 * 0.012,
        }
    }
}

/// How many triples reached and passed each stage.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct PruneCounts {
    /// C(N, 3).
    pub enumerated: u64,
    /// Passed stage 1.
    pub distance: u64,
    /// Passed stage 2.
    pub friction: u64,
    /// Passed stage 3 (at least one assignment in span).
    pub span: u64,
    /// Given to stage 4 (all stage-3 survivors unless a cap stopped the selection early).
    pub qp_tested: u64,
    /// Passed stage 4.
    pub qp: u64,
    /// Of those, closing at the certificate's friction and ε on the candidate contacts.
    pub closing: u64,
}

impl PruneCounts {
    /// Adds `o` to `self`.
    pub fn add(&mut self, o: &PruneCounts) {
        self.enumerated += o.enumerated;
        self.distance += o.distance;
        self.friction += o.friction;
        self.span += o.span;
        self.qp_tested += o.qp_tested;
        self.qp += o.qp;
        self.closing += o.closing;
    }
}

/// A triple that passed stages 1–3: candidate indices `i < j < k` and the bit mask of the
/// [`PERMUTATIONS`] in span.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Survivor {
    /// Candidate indices, ascending.
    pub triple: [u32; 3],
    /// Bit `k` set when `PERMUTATIONS[k]` passed stage 3.
    pub assignments: u8,
}

impl Survivor {
    /// The assignments in span as (thumb, index, middle) candidate indices, in
    /// [`PERMUTATIONS`] order.
    pub fn ordered(&self) -> impl Iterator<Item = [u32; 3]> + '_ {
        PERMUTATIONS
            .iter()
            .enumerate()
            .filter(|(k, _)| self.assignments & (1 << k) != 0)
            .map(|(_, p)| [self.triple[p[0]], self.triple[p[1]], self.triple[p[2]]])
    }
}

/// Stage 2 (module docs): false when a witness direction shows the friction cones cannot
/// balance. `inward` are the unit inward normals −n̂ᵢ.
pub fn cones_may_balance(inward: &[Vec3; 3], mu: Real) -> bool {
    let s = mu / (1.0 + mu * mu).sqrt();
    for mask in 1u8..8 {
        let d: Vec3 = (0..3)
            .filter(|i| mask & (1 << i) != 0)
            .map(|i| inward[i])
            .sum();
        let n = d.norm();
        if n < 1e-12 {
            continue;
        }
        let d = d / n;
        if inward.iter().all(|u| u.dot(&d) > s) {
            return false;
        }
    }
    true
}

/// Stages 1–3 (module docs) for one assignment `a` (thumb, index, middle candidate indices):
/// what [`enumerate_triples`] keeps, for a triple made outside the enumeration.
pub fn assignment_survives(
    cands: &SurfacePoints,
    span: &HandSpan,
    cfg: &PruneConfig,
    a: [u32; 3],
) -> bool {
    let p = a.map(|m| cands.points[m as usize]);
    let d2 = cfg.min_pair_distance * cfg.min_pair_distance;
    let far = (0..3).all(|i| (p[i] - p[(i + 1) % 3]).norm_squared() >= d2);
    far && cones_may_balance(&a.map(|m| -cands.normals[m as usize]), cfg.mu)
        && span.admits(&p, cfg.tip_depth)
}

/// Stage 4's J (Eq. 5 by `qp`) at the candidate contacts of `triple` (any order: J does not
/// depend on the assignment); infinite when the solver fails.
pub fn candidate_j(
    qp: &mut DenseWrenchQp,
    cands: &SurfacePoints,
    triple: [u32; 3],
    com: &Point3,
) -> Real {
    let cs = triple.map(|m| Contact {
        point: cands.points[m as usize],
        normal: cands.normals[m as usize],
    });
    match qp.solve(&cs, com) {
        Ok(s) if !matches!(s.status, WrenchStatus::SolverFailed(_)) => s.j,
        _ => Real::INFINITY,
    }
}

/// Stages 1–3 over all triples of `cands` (module docs): the survivors in lexicographic
/// order and the counts. Runs on the current rayon pool.
pub fn enumerate_triples(
    cands: &SurfacePoints,
    span: &HandSpan,
    cfg: &PruneConfig,
) -> (Vec<Survivor>, PruneCounts) {
    enumerate_new_triples(cands, span, cfg, 0)
}

/// [`enumerate_triples`] over the triples of `cands` that hold at least one candidate of
/// index `first_new` or more: after candidates are appended to a set already enumerated,
/// only the triples not seen before (with `first_new` the old length).
pub fn enumerate_new_triples(
    cands: &SurfacePoints,
    span: &HandSpan,
    cfg: &PruneConfig,
    first_new: usize,
) -> (Vec<Survivor>, PruneCounts) {
    enumerate_below(cands, span, cfg, first_new, usize::MAX)
}

/// The survivors of [`enumerate_triples`] when fewer than `cap` triples pass stages 1–3;
/// `None`, without enumerating the rest, once `cap` have. Telling a large set from a small one
/// this way costs a few thousand triples instead of all of them.
pub fn enumerate_triples_below(
    cands: &SurfacePoints,
    span: &HandSpan,
    cfg: &PruneConfig,
    cap: usize,
) -> Option<Vec<Survivor>> {
    let (survivors, _) = enumerate_below(cands, span, cfg, 0, cap);
    (survivors.len() < cap).then_some(survivors)
}

/// [`enumerate_new_triples`], its workers stopping once `cap` triples have passed: then at
/// least `cap` are returned. Below `cap` none stops early, so the answer is the full one
/// whatever the threads.
fn enumerate_below(
    cands: &SurfacePoints,
    span: &HandSpan,
    cfg: &PruneConfig,
    first_new: usize,
    cap: usize,
) -> (Vec<Survivor>, PruneCounts) {
    let n = cands.len();
    let d2 = cfg.min_pair_distance * cfg.min_pair_distance;
    let p = &cands.points;
    let inward: Vec<Vec3> = cands.normals.iter().map(|n| -n).collect();
    let passed = AtomicUsize::new(0);
    let per_first: Vec<(Vec<Survivor>, PruneCounts)> = (0..n)
        .into_par_iter()
        .map(|i| {
            let mut out = Vec::new();
            let mut c = PruneCounts::default();
            for j in i + 1..n {
                if passed.load(Ordering::Relaxed) >= cap {
                    break;
                }
                let row_start = out.len();
                let far_ij = (p[i] - p[j]).norm_squared() >= d2;
                // Triples are ascending, so the last index is the largest.
                for k in (j + 1).max(first_new)..n {
                    c.enumerated += 1;
                    if !(far_ij
                        && (p[i] - p[k]).norm_squared() >= d2
                        && (p[j] - p[k]).norm_squared() >= d2)
                    {
                        continue;
                    }
                    c.distance += 1;
                    if !cones_may_balance(&[inward[i], inward[j], inward[k]], cfg.mu) {
                        continue;
                    }
                    c.friction += 1;
                    let t = [i, j, k];
                    let mut mask = 0u8;
                    for (b, perm) in PERMUTATIONS.iter().enumerate() {
                        let placed = [p[t[perm[0]]], p[t[perm[1]]], p[t[perm[2]]]];
                        if span.admits(&placed, cfg.tip_depth) {
                            mask |= 1 << b;
                        }
                    }
                    if mask == 0 {
                        continue;
                    }
                    c.span += 1;
                    out.push(Survivor {
                        triple: [i as u32, j as u32, k as u32],
                        assignments: mask,
                    });
                }
                // Every survivor kept is counted, so past the cap the survivors kept reach it.
                passed.fetch_add(out.len() - row_start, Ordering::Relaxed);
            }
            (out, c)
        })
        .collect();
    let mut counts = PruneCounts::default();
    let mut survivors = Vec::new();
    for (s, c) in per_first {
        counts.add(&c);
        survivors.extend(s);
    }
    (survivors, counts)
}

/// The wrench QPs of stage 4 and of the ordering: Eq. (5) at the prune's μ and at the
/// certificate's.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QpStage {
    /// Stage 4's QP (μ = the prune's friction).
    pub prune: WrenchConfig,
    /// Stage 4 keeps J ≤ this, N².
    pub j_max: Real,
    /// The certificate's QP (μ = 0.3 by default).
    pub certificate: WrenchConfig,
    /// The certificate's ε, N².
    pub certificate_j: Real,
}

/// Survivors examined per parallel batch of [`select_attempts`].
const QP_BATCH: usize = 256;

/// The thumb's normal points away from the fingers' mean normal by at least this cosine for
/// an assignment to count as opposing (ordering only).
pub const OPPOSITION_COSINE: Real = -0.25;

/// True when the thumb opposes the two fingers: n̂_thumb · (n̂_index + n̂_middle)/2 ≤
/// [`OPPOSITION_COSINE`] (outward normals in contact order). On the Allegro hand the
/// certified grasps of every object tried had this value at −0.42 or below, the others
/// mostly near 0; it orders the attempts and never drops one.
pub fn thumb_opposes(normals: &[Vec3; 3]) -> bool {
    normals[0].dot(&(normals[1] + normals[2])) / 2.0 <= OPPOSITION_COSINE
}

/// Stage 4 and the ordering (module docs) over `survivors` in the given order: IK attempts
/// (thumb, index, middle candidate indices), at most `cap`, and the stage-4 counts
/// (`qp_tested`, `qp`, `closing`).
///
/// The attempts come in four tiers, each in survivor order: closing triples with the thumb
/// opposing ([`thumb_opposes`]), closing triples otherwise, then the other stage-4 survivors
/// likewise. With a cap, the selection stops once the first tier holds `cap` attempts.
pub fn select_attempts(
    survivors: &[Survivor],
    cands: &SurfacePoints,
    com: &Point3,
    qps: &QpStage,
    cap: Option<usize>,
) -> Result<(Vec<[u32; 3]>, PruneCounts), WrenchError> {
    DenseWrenchQp::new(3, qps.prune)?;
    DenseWrenchQp::new(3, qps.certificate)?;
    let cap = cap.unwrap_or(usize::MAX);
    let mut counts = PruneCounts::default();
    let mut tiers: [Vec<[u32; 3]>; 4] = Default::default();
    'batches: for batch in survivors.chunks(QP_BATCH) {
        let verdicts: Vec<(bool, bool)> = batch
            .par_iter()
            .map_init(
                || {
                    (
                        DenseWrenchQp::new(3, qps.prune).expect("validated above"),
                        DenseWrenchQp::new(3, qps.certificate).expect("validated above"),
                    )
                },
                |(loose, tight), s| {
                    if candidate_j(loose, cands, s.triple, com) > qps.j_max {
                        return (false, false);
                    }
                    (
                        true,
                        candidate_j(tight, cands, s.triple, com) <= qps.certificate_j,
                    )
                },
            )
            .collect();
        for (s, (passed, closing)) in batch.iter().zip(verdicts) {
            counts.qp_tested += 1;
            if !passed {
                continue;
            }
            counts.qp += 1;
            counts.closing += closing as u64;
            for a in s.ordered() {
                let n = a.map(|m| cands.normals[m as usize]);
                let tier = 2 * (!closing) as usize + (!thumb_opposes(&n)) as usize;
                if tiers[tier].len() < cap {
                    tiers[tier].push(a);
                }
            }
            if tiers[0].len() >= cap {
                break 'batches;
            }
        }
    }
    let mut attempts: Vec<[u32; 3]> = tiers.into_iter().flatten().collect();
    attempts.truncate(cap);
    Ok((attempts, counts))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wrench::qp::solve_wrench;

    fn unit(x: Real, y: Real, z: Real) -> Vec3 {
        Vec3::new(x, y, z).normalize()
    }

    /// 40 points on a 4 cm sphere, and a span that admits some pairs and not others, so
    /// stage 3 drops triples too.
    fn sphere_points() -> (SurfacePoints, HandSpan) {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let mut all = SurfacePoints {
            points: Vec::new(),
            normals: Vec::new(),
        };
        for _ in 0..40 {
            let n = unit(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            );
            all.points.push(Point3::from(n * 0.04));
            all.normals.push(n);
        }
        let span = HandSpan {
            max: vec![
                vec![0.0, 0.06, 0.07],
                vec![0.06, 0.0, 0.05],
                vec![0.07, 0.05, 0.0],
            ],
        };
        (all, span)
    }

    #[test]
    fn the_new_triples_of_appended_candidates_are_those_not_enumerated_before() {
        // The first 25, then all 40.
        let (all, span) = sphere_points();
        let first = SurfacePoints {
            points: all.points[..25].to_vec(),
            normals: all.normals[..25].to_vec(),
        };
        let cfg = PruneConfig::default();
        let key = |s: &Survivor| (s.triple, s.assignments);
        let (whole, counts) = enumerate_triples(&all, &span, &cfg);
        let (old, _) = enumerate_triples(&first, &span, &cfg);
        let (new, new_counts) = enumerate_new_triples(&all, &span, &cfg, 25);
        assert!(!old.is_empty() && !new.is_empty() && whole.len() < counts.enumerated as usize);
        assert!(new.iter().all(|s| s.triple[2] >= 25));
        assert_eq!(new_counts.enumerated, 9880 - 2300, "C(40,3) - C(25,3)");
        let mut union: Vec<_> = old.iter().chain(&new).map(key).collect();
        union.sort_unstable();
        let mut expected: Vec<_> = whole.iter().map(key).collect();
        expected.sort_unstable();
        assert_eq!(union, expected);
    }

    #[test]
    fn a_capped_enumeration_is_the_whole_one_below_its_cap_and_none_from_it() {
        let (all, span) = sphere_points();
        let cfg = PruneConfig::default();
        let key = |s: &[Survivor]| {
            s.iter()
                .map(|s| (s.triple, s.assignments))
                .collect::<Vec<_>>()
        };
        let (whole, _) = enumerate_triples(&all, &span, &cfg);
        let n = whole.len();
        assert!(n > 10, "{n} survivors");
        for threads in [1, 2, 3] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                for cap in [n + 1, 10 * n] {
                    let below = enumerate_triples_below(&all, &span, &cfg, cap);
                    assert_eq!(below.as_deref().map(key), Some(key(&whole)), "cap {cap}");
                }
                for cap in [0, 1, n / 2, n] {
                    let below = enumerate_triples_below(&all, &span, &cfg, cap);
                    assert!(below.is_none(), "cap {cap}, {threads} threads");
                }
            });
        }
    }

    #[test]
    fn cone_test_matches_the_qp_on_clear_cases() {
        // Three fingers pressing down on a table-like top face can never balance.
        let down = unit(0.0, 0.0, -1.0);
        assert!(!cones_may_balance(&[down, down, down], 0.4));
        // Slightly tilted inward normals, all within 20° of straight down, still cannot.
        let t: Real = 0.35;
        let a = [
            unit(t.sin(), 0.0, -t.cos()),
            unit(-0.5 * t.sin(), 0.866 * t.sin(), -t.cos()),
            unit(-0.5 * t.sin(), -0.866 * t.sin(), -t.cos()),
        ];
        assert!(!cones_may_balance(&a, 0.4));
        // 120° around a cylinder's equator: balanced without friction.
        let e = [
            unit(1.0, 0.0, 0.0),
            unit(-0.5, 0.866, 0.0),
            unit(-0.5, -0.866, 0.0),
        ];
        assert!(cones_may_balance(&e, 0.4));
    }

    #[test]
    fn every_triple_the_cone_test_drops_has_no_closure() {
        // Random contacts on a sphere: whenever stage 2 drops a triple, the exact-cone QP
        // finds J > 0 (no balancing forces), so the stage never drops a feasible triple.
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let cfg = WrenchConfig::dataset(0.05);
        let (mut dropped, mut kept_closure) = (0, 0);
        for _ in 0..3000 {
            let cs: Vec<Contact> = (0..3)
                .map(|_| {
                    let n = unit(
                        rng.random_range(-1.0..1.0),
                        rng.random_range(-1.0..1.0),
                        rng.random_range(-1.0..1.0),
                    );
                    Contact {
                        point: Point3::from(n * 0.04),
                        normal: n,
                    }
                })
                .collect();
            let inward = [-cs[0].normal, -cs[1].normal, -cs[2].normal];
            let s = solve_wrench(&cs, &Point3::origin(), &cfg).unwrap();
            if !cones_may_balance(&inward, cfg.mu) {
                dropped += 1;
                assert!(s.j > 1e-4, "dropped a triple with J = {}", s.j);
            } else if s.j <= 1e-4 {
                kept_closure += 1;
            }
        }
        assert!(
            dropped > 500 && kept_closure > 20,
            "{dropped} {kept_closure}"
        );
    }
}
