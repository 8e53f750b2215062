//! The generalized winding number by a tree of triangle clusters (Barill et al., 2018, "Fast
//! winding numbers for soups and clouds"), for the sign fallback of [`super::mesh`].
//!
//! # Math
//! Triangle `(a, b, c)` subtends from `q` the solid angle Ω with
//! `tan(Ω/2) = a·(b×c) / (|a||b||c| + (a·b)|c| + (a·c)|b| + (b·c)|a|)` (`a, b, c` relative to
//! `q`; Van Oosterom & Strackee), and `w(q) = ΣΩ / 4π`. A cluster of triangles with vector
//! area `N = ½ Σ (b − a)×(c − a)` and area-weighted centroid `p̄`, seen from farther than
//! `β` times its radius `r` about `p̄`, subtends `Ω ≈ N·(p̄ − q) / |p̄ − q|³` (its dipole
//! term); nearer, its children are visited, and a leaf's triangles are summed exactly. The
//! approximation's error falls as `(r / |p̄ − q|)²`; [`BETA`] keeps `w` within 0.02 of the
//! exact sum on the scans and views tested, far from the ½ it is compared with except on the
//! surface itself.

use crate::math::{GVec, Real};

/// A cluster is approximated from farther than this many times its radius.
pub(super) const BETA: Real = 4.0;

/// Triangles per leaf at most.
const LEAF: usize = 8;

/// Entries of [`WindingTree::winding_number`]'s stack, above the tree's depth for any `u32`
/// triangle count.
const STACK: usize = 64;

#[derive(Clone, Debug)]
struct Node {
    /// Area-weighted centroid of the cluster's triangles.
    centre: GVec,
    /// Farthest corner of a cluster triangle from `centre`.
    radius: Real,
    /// Vector area `½ Σ (b − a)×(c − a)`.
    area: GVec,
    /// `order[start..end]` are the cluster's triangles.
    start: u32,
    end: u32,
    /// Children, `u32::MAX` for a leaf.
    left: u32,
    right: u32,
}

/// The cluster tree of a triangle set.
#[derive(Clone, Debug, Default)]
pub(super) struct WindingTree {
    nodes: Vec<Node>,
    order: Vec<u32>,
}

impl WindingTree {
    /// Clusters `triangles` by median splits along the longest axis of their centroids.
    pub(super) fn new(triangles: &[[GVec; 3]]) -> Self {
        let mut tree = Self {
            nodes: Vec::new(),
            order: (0..triangles.len() as u32).collect(),
        };
        if !triangles.is_empty() {
            tree.build(triangles, 0, triangles.len());
        }
        tree
    }

    fn build(&mut self, tris: &[[GVec; 3]], start: usize, end: usize) -> u32 {
        let mut area = GVec::ZERO;
        let mut weighted = GVec::ZERO;
        let mut weight = 0.0;
        let (mut lo, mut hi) = (GVec::splat(Real::INFINITY), GVec::splat(Real::NEG_INFINITY));
        for &t in &self.order[start..end] {
            let [a, b, c] = tris[t as usize];
            let n = 0.5 * (b - a).cross(c - a);
            let centroid = (a + b + c) / 3.0;
            area += n;
            weighted += n.length() * centroid;
            weight += n.length();
            lo = lo.min(centroid);
            hi = hi.max(centroid);
        }
        let centre = if weight > 0.0 {
            weighted / weight
        } else {
            (lo + hi) / 2.0
        };
        let radius = self.order[start..end]
            .iter()
            .flat_map(|&t| tris[t as usize])
            .map(|p| (p - centre).length())
            .fold(0.0, Real::max);
        let id = self.nodes.len() as u32;
        self.nodes.push(Node {
            centre,
            radius,
            area,
            start: start as u32,
            end: end as u32,
            left: u32::MAX,
            right: u32::MAX,
        });
        if end - start > LEAF {
            let extent = hi - lo;
            let axis = if extent.x >= extent.y && extent.x >= extent.z {
                0
            } else if extent.y >= extent.z {
                1
            } else {
                2
            };
            let key = |t: &u32| {
                let [a, b, c] = tris[*t as usize];
                (a + b + c)[axis]
            };
            let mid = (start + end) / 2;
            self.order[start..end]
                .select_nth_unstable_by(mid - start, |x, y| key(x).total_cmp(&key(y)));
            let left = self.build(tris, start, mid);
            let right = self.build(tris, mid, end);
            self.nodes[id as usize].left = left;
            self.nodes[id as usize].right = right;
        }
        id
    }

    /// `w(q)` (module docs) over `tris`, the triangles the tree was built on.
    pub(super) fn winding_number(&self, tris: &[[GVec; 3]], q: GVec) -> Real {
        if self.nodes.is_empty() {
            return 0.0;
        }
        // Σ Ω/2, depth first on a fixed stack, so that a query allocates nothing (as every
        // query of `MeshSdf`): median splits of at most 2³² triangles make a tree at most 30
        // deep, and visiting it keeps at most one entry per level plus one.
        let mut half_angle = 0.0;
        let mut stack = [0u32; STACK];
        let mut len = 1;
        while len > 0 {
            len -= 1;
            let node = &self.nodes[stack[len] as usize];
            let d = node.centre - q;
            let dist = d.length();
            if dist > BETA * node.radius {
                half_angle += 0.5 * node.area.dot(d) / (dist * dist * dist);
            } else if node.left == u32::MAX {
                for &t in &self.order[node.start as usize..node.end as usize] {
                    half_angle += exact_half_angle(&tris[t as usize], q);
                }
            } else {
                stack[len] = node.left;
                stack[len + 1] = node.right;
                len += 2;
            }
        }
        half_angle / std::f64::consts::TAU
    }
}

/// Half the solid angle triangle `t` subtends from `q` (module docs).
pub(super) fn exact_half_angle(t: &[GVec; 3], q: GVec) -> Real {
    let (a, b, c) = (t[0] - q, t[1] - q, t[2] - q);
    let (la, lb, lc) = (a.length(), b.length(), c.length());
    let num = a.dot(b.cross(c));
    let den = la * lb * lc + a.dot(b) * lc + a.dot(c) * lb + b.dot(c) * la;
    num.atan2(den)
}
