//! Merging stable facets that give the same posed object up to yaw and symmetry (the
//! "Merging and output" part of the [`super`] module docs).

use super::facet::Facet;
use super::hull::Hull;
use super::RestPoseConfig;
use crate::math::{Mat3, Real, Vec3};

/// Yaw- and height-mirror-invariant description of the object posed on a facet (see the
/// [`super`] module docs), all in metres.
pub(super) struct Signature([Real; 6]);

/// Area-weighted first and second moments of the hull surface about `c`: the mean of x − c
/// and of (x − c)(x − c)ᵀ over the surface. Each triangle contributes exactly
/// ∫ x dA = A s / 3 and ∫ x xᵀ dA = A (a aᵀ + b bᵀ + d dᵀ + s sᵀ) / 12 with s = a + b + d,
/// so the moments do not depend on how the hull is triangulated.
pub(super) fn surface_moments(hull: &Hull, c: &Vec3) -> (Vec3, Mat3) {
    let (mut area, mut first, mut second) = (0.0, Vec3::zeros(), Mat3::zeros());
    for (t, x) in hull.tris.iter().zip(&hull.cross) {
        let [a, b, d] = t.map(|i| hull.points[i as usize] - c);
        let s = a + b + d;
        let da = 0.5 * x.norm();
        area += da;
        first += s * (da / 3.0);
        second += (a * a.transpose() + b * b.transpose() + d * d.transpose() + s * s.transpose())
            * (da / 12.0);
    }
    (first / area, second / area)
}

/// The posed object's COM height, total height, largest vertex distance from the vertical
/// through the COM, and the surface's vertical spread, RMS distance from that vertical and
/// centroid offset from it.
pub(super) fn signature(hull: &Hull, facet: &Facet, c: &Vec3, moments: &(Vec3, Mat3)) -> Signature {
    let n = facet.normal;
    let (mut zmax, mut rmax): (Real, Real) = (0.0, 0.0);
    for p in &hull.points {
        let w = p - c;
        let along = w.dot(&n);
        zmax = zmax.max(facet.com_height - along);
        rmax = rmax.max((w - n * along).norm());
    }
    let (mean, second) = moments;
    let vertical = n.dot(&(second * n));
    let along = n.dot(mean);
    Signature([
        facet.com_height,
        zmax,
        rmax,
        (vertical - along * along).max(0.0).sqrt(),
        (second.trace() - vertical).max(0.0).sqrt(),
        (mean - n * along).norm(),
    ])
}

impl Signature {
    pub(super) fn matches(&self, other: &Self, tol: Real) -> bool {
        self.0
            .iter()
            .zip(&other.0)
            .all(|(a, b)| (a - b).abs() <= tol)
    }
}

/// Groups the stable facets into distinct poses: `(representative, summed probability)`.
pub(super) fn merge_symmetric(
    hull: &Hull,
    facets: &[Facet],
    own: &[Real],
    c: &Vec3,
    config: &RestPoseConfig,
) -> Vec<(usize, Real)> {
    let mut stable: Vec<usize> = (0..facets.len())
        .filter(|&f| facets[f].stable && own[f] > 0.0)
        .collect();
    stable.sort_by(|&a, &b| own[b].total_cmp(&own[a]));
    let length_tol = config.merge_tolerance * hull.diameter;
    let moments = surface_moments(hull, c);
    let mut groups: Vec<(usize, Signature, Real)> = Vec::new();
    for f in stable {
        let sig = signature(hull, &facets[f], c, &moments);
        match groups
            .iter_mut()
            .find(|(_, s, _)| s.matches(&sig, length_tol))
        {
            Some(group) => group.2 += own[f],
            None => groups.push((f, sig, own[f])),
        }
    }
    groups.into_iter().map(|(f, _, p)| (f, p)).collect()
}
