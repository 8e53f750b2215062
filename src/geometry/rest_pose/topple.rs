//! Quasi-static landing probabilities and the toppling chains that carry an unstable facet's
//! probability to a stable one (the "Probabilities" part of the [`super`] module docs).

use super::facet::Facet;
use super::hull::{dot3, Hull};
use crate::math::{Real, Vec3};
use nalgebra as na;
use std::f64::consts::PI;

/// The facet an unstable facet `f` topples onto, if any facet lies lower.
pub(super) fn topple_target(
    hull: &Hull,
    facets: &[Facet],
    normals: &[[Real; 3]],
    f: usize,
    c: &Vec3,
) -> Option<usize> {
    let facet = &facets[f];
    let poly = &facet.polygon;
    let [e1, e2] = facet.basis;
    let lift = |v: na::Vector2<Real>| e1 * v.x + e2 * v.y;
    // Pivot line through `a2` with outward in-plane direction `u2`, in polygon coordinates.
    let (a2, u2) = if poly.len() >= 3 && facet.area > 0.0 {
        let foot = na::Vector2::zeros();
        let mut best: Option<(Real, Real, usize)> = None;
        for i in 0..poly.len() {
            let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
            let e = b - a;
            let t = ((foot - a).dot(&e) / e.norm_squared()).clamp(0.0, 1.0);
            let dist = (a + e * t - foot).norm();
            let outside = -e.perp(&(foot - a)) / e.norm();
            let better = match best {
                None => true,
                Some((d, o, _)) => dist < d - 1e-12 * hull.diameter || (dist <= d && outside > o),
            };
            if better {
                best = Some((dist, outside, i));
            }
        }
        let i = best.map_or(0, |b| b.2);
        let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
        let e = (b - a).normalize();
        (a, na::Vector2::new(e.y, -e.x))
    } else {
        let centroid = poly.iter().sum::<na::Vector2<Real>>() / poly.len().max(1) as Real;
        let away = -centroid;
        let u = if away.norm() > 1e-12 * hull.diameter {
            away.normalize()
        } else {
            na::Vector2::x()
        };
        (centroid, u)
    };
    let n = facet.normal;
    let a = c + lift(a2) + n * facet.com_height;
    let u = lift(u2);
    let on_line = 1e-9 * hull.diameter;
    let (n3, u3) = ([n.x, n.y, n.z], [u.x, u.y, u.z]);
    let (an, au) = (n.dot(&a), u.dot(&a));
    let phi = hull
        .flat
        .iter()
        .filter_map(|v| {
            let (x, y) = (dot3(v, &n3) - an, dot3(v, &u3) - au);
            (x.hypot(y) > on_line).then(|| (-x).atan2(y).clamp(0.0, PI))
        })
        .fold(PI, Real::min);
    let down = n * phi.cos() + u * phi.sin();
    let down = [down.x, down.y, down.z];
    let lower = facet.com_height - 1e-12 * hull.diameter;
    (0..facets.len())
        .filter(|&g| g != f && facets[g].com_height < lower)
        .map(|g| (g, dot3(&normals[g], &down)))
        .max_by(|x, y| x.1.total_cmp(&y.1))
        .map(|(g, _)| g)
}

/// Each facet's own probability: the solid angle of every facet toppling into it over 4π.
/// Unstable facets get 0; mass without a stable sink is lost (renormalised later).
pub(super) fn flow_probabilities(hull: &Hull, facets: &[Facet], c: &Vec3) -> Vec<Real> {
    let normals: Vec<[Real; 3]> = facets
        .iter()
        .map(|f| [f.normal.x, f.normal.y, f.normal.z])
        .collect();
    let next: Vec<Option<usize>> = (0..facets.len())
        .map(|f| {
            if facets[f].stable {
                Some(f)
            } else {
                topple_target(hull, facets, &normals, f, c)
            }
        })
        .collect();
    let mut own = vec![0.0; facets.len()];
    for (f, facet) in facets.iter().enumerate() {
        let omega: Real = facet.tris.iter().map(|&t| hull.solid_angle(t, c)).sum();
        let mut at = f;
        // Heights strictly decrease along a chain, so it ends within `facets.len()` steps.
        for _ in 0..=facets.len() {
            match next[at] {
                Some(g) if g == at => {
                    own[at] += omega / (4.0 * PI);
                    break;
                }
                Some(g) => at = g,
                None => break,
            }
        }
    }
    own
}
