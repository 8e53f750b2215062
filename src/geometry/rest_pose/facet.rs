//! Facets: hull triangles grouped by region growing, each with its plane, polygon and
//! stability (the "Facets" and "Stability" parts of the [`super`] module docs).

use super::hull::Hull;
use super::RestPoseConfig;
use crate::math::{Real, Vec3};
use nalgebra as na;

/// A facet: coplanar (within tolerance) hull triangles and their supporting plane.
pub(super) struct Facet {
    pub(super) tris: Vec<usize>,
    /// Outward unit normal n.
    pub(super) normal: Vec3,
    /// Height of the centre of mass above the supporting plane, d = h − n · c.
    pub(super) com_height: Real,
    /// Orthonormal in-plane basis with `e1 × e2 = n`.
    pub(super) basis: [Vec3; 2],
    /// Polygon corners, CCW about n, in `basis` coordinates about the foot of the COM.
    pub(super) polygon: Vec<na::Vector2<Real>>,
    pub(super) area: Real,
    pub(super) stable: bool,
}

/// Groups the hull triangles into facets and measures each one.
pub(super) fn build_facets(hull: &Hull, c: &Vec3, config: &RestPoseConfig) -> Vec<Facet> {
    let cos_tol = config.coplanar_angle.cos();
    let mut order: Vec<usize> = (0..hull.tris.len())
        .filter(|&t| hull.normal[t].is_some())
        .collect();
    order.sort_by(|&a, &b| hull.cross[b].norm().total_cmp(&hull.cross[a].norm()));
    let mut label: Vec<Option<usize>> = vec![None; hull.tris.len()];
    let mut facets = Vec::new();
    for &seed in &order {
        if label[seed].is_some() {
            continue;
        }
        let id = facets.len();
        label[seed] = Some(id);
        let mut sum = hull.cross[seed];
        let mut members = vec![seed];
        let mut next = 0;
        while next < members.len() {
            let t = members[next];
            next += 1;
            for &s in &hull.neighbours[t] {
                let Some(ns) = hull.normal[s] else { continue };
                if label[s].is_none() && ns.dot(&sum.normalize()) >= cos_tol {
                    label[s] = Some(id);
                    sum += hull.cross[s];
                    members.push(s);
                }
            }
        }
        facets.push(measure_facet(hull, members, sum.normalize(), c, config));
    }
    facets
}

pub(super) fn measure_facet(
    hull: &Hull,
    tris: Vec<usize>,
    normal: Vec3,
    c: &Vec3,
    config: &RestPoseConfig,
) -> Facet {
    let com_height = hull.support(&normal) - normal.dot(c);
    let e1 = normal
        .cross(&crate::math::least_aligned_axis(&normal))
        .normalize();
    let e2 = normal.cross(&e1);
    let mut corners: Vec<u32> = tris.iter().flat_map(|&t| hull.tris[t]).collect();
    corners.sort_unstable();
    corners.dedup();
    let projected: Vec<_> = corners
        .iter()
        .map(|&i| {
            let w = hull.points[i as usize] - c;
            na::Vector2::new(w.dot(&e1), w.dot(&e2))
        })
        .collect();
    let polygon = convex_polygon(projected);
    let area = polygon_area(&polygon);
    let depth = if polygon.len() >= 3 {
        (0..polygon.len())
            .map(|i| {
                let (a, b) = (polygon[i], polygon[(i + 1) % polygon.len()]);
                let e = b - a;
                e.perp(&(-a)) / e.norm()
            })
            .fold(Real::INFINITY, Real::min)
    } else {
        Real::NEG_INFINITY
    };
    let stable = area > 0.0 && depth > config.stability_margin * hull.diameter;
    Facet {
        tris,
        normal,
        com_height,
        basis: [e1, e2],
        polygon,
        area,
        stable,
    }
}

/// Convex hull of 2-D points, counter-clockwise, by Andrew's monotone chain.
pub(super) fn convex_polygon(mut pts: Vec<na::Vector2<Real>>) -> Vec<na::Vector2<Real>> {
    pts.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    pts.dedup();
    if pts.len() < 3 {
        return pts;
    }
    let turn = |o: &na::Vector2<Real>, a: &na::Vector2<Real>, b: &na::Vector2<Real>| {
        (a - o).perp(&(b - o))
    };
    let mut hull: Vec<na::Vector2<Real>> = Vec::with_capacity(2 * pts.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &na::Vector2<Real>>> = if pass == 0 {
            Box::new(pts.iter())
        } else {
            Box::new(pts.iter().rev())
        };
        for p in iter {
            while hull.len() >= start + 2
                && turn(&hull[hull.len() - 2], &hull[hull.len() - 1], p) <= 0.0
            {
                hull.pop();
            }
            hull.push(*p);
        }
        hull.pop();
    }
    hull
}

/// Shoelace area of a CCW polygon (0 below three corners).
pub(super) fn polygon_area(poly: &[na::Vector2<Real>]) -> Real {
    if poly.len() < 3 {
        return 0.0;
    }
    0.5 * (0..poly.len())
        .map(|i| poly[i].perp(&poly[(i + 1) % poly.len()]))
        .sum::<Real>()
}
