//! Exact distances to the hand's own primitives, and the fingertip cut of the distal boxes.
//!
//! Box and hull signed distances answer "how far is this object point from the shape" for the
//! clearance tests of [`super::collision`]; [`fingertip_pad_cut`] shapes the distal boxes
//! that carry a fingertip.

use super::model::{CollisionGeometry, CollisionShape, ConvexHull};
use crate::math::{point_from_glam, to_glam, Iso3, Point3, Real, Vec3};
use parry3d_f64::query::PointQuery;

/// The fingertip pad: a box of the distal link that reaches the tip centre `center` (link
/// frame) is cut back along its long axis (the axis on which the tip centre lies farthest
/// out) to end `r` before the tip centre (the spec's `distal_box_end`; by default the tip
/// radius).
///
/// The tip sphere is the contact model: it is pressed 0.1 r–0.4 r into the surface (the
/// band), which stands for the soft pad deforming. The URDF's distal box is a coarse hull of
/// the same finger segment, wider than the sphere (Allegro: 13.75 mm half-width against
/// r = 12 mm) and reaching the tip centre, so it would overlap the surface whenever the tip
/// is in the band, and no grasp could certify. Within one radius of the tip centre along the
/// finger the fingertip is the pad, which the sphere already represents; behind that the cut
/// box still must clear the object. A box that does not reach the tip region is unchanged
/// (`Some` of it); a box wholly inside it is dropped (`None`).
pub fn fingertip_pad_cut(
    shape: &CollisionShape,
    center: &Point3,
    r: Real,
) -> Option<CollisionShape> {
    let CollisionGeometry::Box { half_extents: h } = shape.geometry else {
        return Some(*shape);
    };
    let local = shape.origin.inverse_transform_point(center);
    let axis = local.coords.iamax();
    let sign = local[axis].signum();
    let far = (sign * local[axis] - r).min(h[axis]);
    if far >= h[axis] {
        return Some(*shape);
    }
    if far <= -h[axis] {
        return None;
    }
    let mut half = h;
    half[axis] = 0.5 * (far + h[axis]);
    let mut shift = Vec3::zeros();
    shift[axis] = sign * 0.5 * (far - h[axis]);
    Some(CollisionShape {
        origin: shape.origin * Iso3::translation(shift.x, shift.y, shift.z),
        geometry: CollisionGeometry::Box { half_extents: half },
    })
}

/// The eight corners of the box with half-extents `h`.
pub(crate) fn box_corners(h: &Vec3) -> [Point3; 8] {
    std::array::from_fn(|i| {
        Point3::new(
            if i & 1 == 0 { -h.x } else { h.x },
            if i & 2 == 0 { -h.y } else { h.y },
            if i & 4 == 0 { -h.z } else { h.z },
        )
    })
}

/// The 12 edges of the box as corner pairs.
pub(crate) fn box_edges(h: &Vec3) -> Vec<[Point3; 2]> {
    let corners = box_corners(h);
    let mut edges = Vec::with_capacity(12);
    for (i, a) in corners.iter().enumerate() {
        for axis in 0..3 {
            let j = i | (1 << axis);
            if j != i {
                edges.push([*a, corners[j]]);
            }
        }
    }
    edges
}

/// Signed distance from `p` (box frame) to the box with half-extents `h`: the distance, the
/// closest point on the box surface, and the unit outward normal (the field's gradient).
pub fn box_signed_distance(h: &Vec3, p: &Point3) -> (Real, Point3, Vec3) {
    let q = p.coords.abs() - h;
    if q.iter().any(|&c| c > 0.0) {
        let on = Point3::from(p.coords.zip_zip_map(h, &-h, |x, hi, lo| x.clamp(lo, hi)));
        let v = p - on;
        let d = v.norm();
        (d, on, v / d)
    } else {
        let axis = q.imax();
        let sign = if p[axis] >= 0.0 { 1.0 } else { -1.0 };
        let mut on = *p;
        on[axis] = sign * h[axis];
        let mut n = Vec3::zeros();
        n[axis] = sign;
        (q[axis], on, n)
    }
}

/// Signed distance from `p` (shape frame) to a convex hull: the distance (negative inside),
/// the closest point on the hull's surface, and the unit outward normal there.
pub fn hull_signed_distance(hull: &ConvexHull, p: &Point3) -> (Real, Point3, Vec3) {
    let proj = hull.shape.project_local_point(to_glam(p), false);
    let on = point_from_glam(proj.point);
    let v = p - on;
    let d = v.norm();
    let sign = if proj.is_inside { -1.0 } else { 1.0 };
    let n = if d > 0.0 {
        v * (sign / d)
    } else {
        // On the surface: the outward normal of the face whose plane is nearest.
        let mut best = (Real::INFINITY, Vec3::z());
        for f in &hull.faces {
            let [a, b, c] = f.map(|i| hull.vertices[i as usize]);
            let n = (b - a).cross(&(c - a));
            if let Some(n) = n.try_normalize(0.0) {
                let gap = n.dot(&(p - a)).abs();
                if gap < best.0 {
                    best = (gap, n);
                }
            }
        }
        best.1
    };
    (sign * d, on, n)
}
