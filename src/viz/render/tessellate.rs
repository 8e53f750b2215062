//! Tessellation: the scene's shapes (boxes, spheres, arrows, the table, meshes) as world-space
//! triangles for the rasteriser.

use super::raster::Triangle;
use crate::geometry::mesh::Mesh;
use crate::hand::model::CollisionGeometry;
use crate::math::{Iso3, Point3, Real, Vec3};
use crate::viz::foxglove::{rotation_from_x, Rgba, SceneStyle};
use crate::viz::scene::{GraspFrame, Table};

fn rgb(c: &Rgba) -> [f32; 3] {
    [c[0], c[1], c[2]]
}

/// The 12 triangles of a box of half extents `h` posed by `pose`.
pub fn box_triangles(pose: &Iso3, h: &Vec3, color: [f32; 3]) -> Vec<Triangle> {
    let corner = |i: usize| {
        pose * Point3::new(
            if i & 1 == 0 { -h.x } else { h.x },
            if i & 2 == 0 { -h.y } else { h.y },
            if i & 4 == 0 { -h.z } else { h.z },
        )
    };
    // Faces as corner-index quads (bit 0 = x, bit 1 = y, bit 2 = z), counter-clockwise seen
    // from outside.
    const QUADS: [[usize; 4]; 6] = [
        [0, 4, 6, 2],
        [1, 3, 7, 5],
        [0, 1, 5, 4],
        [2, 6, 7, 3],
        [0, 2, 3, 1],
        [4, 5, 7, 6],
    ];
    QUADS
        .iter()
        .flat_map(|q| {
            let [a, b, c, d] = q.map(corner);
            [
                Triangle {
                    vertices: [a, b, c],
                    color,
                },
                Triangle {
                    vertices: [a, c, d],
                    color,
                },
            ]
        })
        .collect()
}

/// A UV sphere of `segments` slices and `segments / 2` stacks.
pub fn sphere_triangles(
    center: &Point3,
    radius: Real,
    segments: usize,
    color: [f32; 3],
) -> Vec<Triangle> {
    let stacks = (segments / 2).max(2);
    let at = |i: usize, j: usize| {
        let theta = std::f64::consts::PI * i as Real / stacks as Real;
        let phi = std::f64::consts::TAU * j as Real / segments as Real;
        center
            + radius
                * Vec3::new(
                    theta.sin() * phi.cos(),
                    theta.sin() * phi.sin(),
                    theta.cos(),
                )
    };
    let mut out = Vec::with_capacity(2 * stacks * segments);
    for i in 0..stacks {
        for j in 0..segments {
            let (a, b, c, d) = (at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
            if i > 0 {
                out.push(Triangle {
                    vertices: [a, b, d],
                    color,
                });
            }
            if i + 1 < stacks {
                out.push(Triangle {
                    vertices: [b, c, d],
                    color,
                });
            }
        }
    }
    out
}

/// A closed circular frustum from `base` along unit `axis` for `length`, radii `r0` at the base
/// and `r1` at the top (`r1 = 0`: a cone), counter-clockwise seen from outside.
fn frustum_triangles(
    base: &Point3,
    axis: &Vec3,
    length: Real,
    r0: Real,
    r1: Real,
    segments: usize,
    color: [f32; 3],
) -> Vec<Triangle> {
    let rot = rotation_from_x(axis);
    let (e1, e2) = (rot * Vec3::y(), rot * Vec3::z());
    let top = base + axis * length;
    let ring = |c: &Point3, r: Real, j: usize| {
        let phi = std::f64::consts::TAU * j as Real / segments as Real;
        c + r * (phi.cos() * e1 + phi.sin() * e2)
    };
    let mut out = Vec::with_capacity(4 * segments);
    for j in 0..segments {
        let (a0, a1) = (ring(base, r0, j), ring(base, r0, j + 1));
        let (b0, b1) = (ring(&top, r1, j), ring(&top, r1, j + 1));
        out.push(Triangle {
            vertices: [a0, a1, b1],
            color,
        });
        if r1 > 0.0 {
            out.push(Triangle {
                vertices: [a0, b1, b0],
                color,
            });
            out.push(Triangle {
                vertices: [top, b0, b1],
                color,
            });
        }
        out.push(Triangle {
            vertices: [*base, a1, a0],
            color,
        });
    }
    out
}

/// An arrow from `tail` along unit `dir`: a cylinder shaft then a cone head.
#[allow(clippy::too_many_arguments)]
pub fn arrow_triangles(
    tail: &Point3,
    dir: &Vec3,
    shaft_length: Real,
    shaft_diameter: Real,
    head_length: Real,
    head_diameter: Real,
    segments: usize,
    color: [f32; 3],
) -> Vec<Triangle> {
    let mut out = frustum_triangles(
        tail,
        dir,
        shaft_length,
        0.5 * shaft_diameter,
        0.5 * shaft_diameter,
        segments,
        color,
    );
    out.extend(frustum_triangles(
        &(tail + dir * shaft_length),
        dir,
        head_length,
        0.5 * head_diameter,
        0.0,
        segments,
        color,
    ));
    out
}

/// The table square as a checkerboard of two greys (about 2 cm tiles), at its height.
pub fn table_triangles(table: &Table, color: [f32; 3]) -> Vec<Triangle> {
    let side = 2.0 * table.half_size;
    let n = ((side / 0.02).round() as usize).clamp(2, 64);
    let tile = side / n as Real;
    let origin = table.center - Vec3::new(table.half_size, table.half_size, 0.0);
    let dark = color.map(|c| 0.85 * c);
    let mut out = Vec::with_capacity(2 * n * n);
    for i in 0..n {
        for j in 0..n {
            let p = |di: usize, dj: usize| {
                origin + Vec3::new((i + di) as Real * tile, (j + dj) as Real * tile, 0.0)
            };
            let c = if (i + j) % 2 == 0 { color } else { dark };
            out.push(Triangle {
                vertices: [p(0, 0), p(1, 0), p(1, 1)],
                color: c,
            });
            out.push(Triangle {
                vertices: [p(0, 0), p(1, 1), p(0, 1)],
                color: c,
            });
        }
    }
    out
}

/// The triangles of `mesh` mapped by `pose`.
pub fn mesh_triangles(mesh: &Mesh, pose: &Iso3, color: [f32; 3]) -> Vec<Triangle> {
    let world: Vec<Point3> = mesh.vertices.iter().map(|v| pose * v).collect();
    mesh.faces
        .iter()
        .map(|f| Triangle {
            vertices: f.map(|i| world[i as usize]),
            color,
        })
        .collect()
}

/// The triangles of a frame, by part.
#[derive(Clone, Debug, Default)]
pub struct FrameParts {
    /// The object mesh.
    pub object: Vec<Triangle>,
    /// The table checkerboard.
    pub table: Vec<Triangle>,
    /// Every hand box and sphere.
    pub hand: Vec<Triangle>,
    /// A small sphere at each contact point.
    pub contacts: Vec<Triangle>,
    /// One arrow per contact force.
    pub arrows: Vec<Triangle>,
}

impl FrameParts {
    /// Tessellates `frame`: spheres and arrows with `segments` segments around.
    pub fn new(frame: &GraspFrame, style: &SceneStyle, segments: usize) -> Self {
        let mut parts = Self {
            object: mesh_triangles(frame.mesh, &frame.body_to_world, rgb(&style.object)),
            table: table_triangles(&frame.table(), rgb(&style.table)),
            ..Self::default()
        };
        for part in &frame.hand {
            let color = rgb(&part
                .fingertip
                .as_deref()
                .map_or(style.hand, |f| style.finger_color(f)));
            match part.geometry {
                CollisionGeometry::Box { half_extents } => {
                    parts
                        .hand
                        .extend(box_triangles(&part.pose, &half_extents, color))
                }
                // A mesh hull is drawn as its bounding sphere: the scene carries no hull vertices.
                CollisionGeometry::Sphere { radius }
                | CollisionGeometry::Convex { bound: radius, .. } => {
                    parts.hand.extend(sphere_triangles(
                        &Point3::from(part.pose.translation.vector),
                        radius,
                        segments,
                        color,
                    ))
                }
                CollisionGeometry::Capsule {
                    half_length,
                    radius,
                } => {
                    for c in
                        crate::viz::scene::capsule_ball_centres(&part.pose, half_length, radius)
                    {
                        parts
                            .hand
                            .extend(sphere_triangles(&c, radius, segments, color));
                    }
                }
            }
        }
        let scale = style.metres_per_newton(frame);
        for c in &frame.contacts {
            parts.contacts.extend(sphere_triangles(
                &c.point,
                style.contact_radius,
                segments,
                rgb(&style.contact),
            ));
            if let Some((tail, dir, shaft, head, head_d)) = style.force_arrow(c, scale) {
                parts.arrows.extend(arrow_triangles(
                    &tail,
                    &dir,
                    shaft,
                    style.shaft_diameter,
                    head,
                    head_d,
                    segments,
                    rgb(&style.finger_color(&c.finger)),
                ));
            }
        }
        parts
    }

    /// Everything but the arrows, in one list.
    pub fn solid(&self) -> Vec<Triangle> {
        [&self.object, &self.table, &self.hand, &self.contacts]
            .into_iter()
            .flatten()
            .copied()
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tessellations_are_closed_where_they_should_be() {
        // A closed surface has zero total vector area: Σ (b − a) × (c − a) = 0.
        let total = |tris: &[Triangle]| {
            tris.iter()
                .map(|t| (t.vertices[1] - t.vertices[0]).cross(&(t.vertices[2] - t.vertices[0])))
                .sum::<Vec3>()
                .norm()
        };
        let c = [1.0; 3];
        assert!(total(&sphere_triangles(&Point3::new(1.0, 2.0, 3.0), 0.5, 16, c)) < 1e-12);
        let pose = Iso3::new(Vec3::new(0.1, 0.2, 0.3), Vec3::new(0.3, 0.2, 0.1));
        let cube = box_triangles(&pose, &Vec3::new(0.1, 0.2, 0.3), c);
        assert_eq!(cube.len(), 12);
        assert!(total(&cube) < 1e-12);
        // Outward orientation: the divergence theorem gives the box volume 8·hx·hy·hz.
        let volume: Real = cube
            .iter()
            .map(|t| {
                let [a, b, c] = t.vertices;
                a.coords.dot(&b.coords.cross(&c.coords)) / 6.0
            })
            .sum();
        assert!((volume - 8.0 * 0.1 * 0.2 * 0.3).abs() < 1e-12, "{volume}");
        let arrow = arrow_triangles(&Point3::origin(), &Vec3::y(), 0.1, 0.01, 0.02, 0.02, 12, c);
        assert!(total(&arrow) < 1e-12);
        let tip = arrow
            .iter()
            .flat_map(|t| t.vertices)
            .map(|v| v.y)
            .fold(Real::NEG_INFINITY, Real::max);
        assert!((tip - 0.12).abs() < 1e-12, "{tip}");
    }
}
