//! Signed distances between the hand's collision shapes and the object or the table, with
//! witness points and gradients with respect to q.
//!
//! # What is computed
//! For each hand shape `S` (URDF boxes, spheres and mesh hulls) and obstacle `O` the clearance
//! φ(q) = signed distance between `S(q)` and `O`: positive when apart, negative when they
//! overlap. Its gradient is with respect to the increment δ of [`super::config`].
//!
//! - **Table** (`z ≤ table_height`): exact. A box's clearance is its lowest corner's height, a
//!   sphere's is its centre's height minus its radius.
//! - **Sphere vs object**: exact given the object's signed distance field: φ = D(c) − r.
//! - **Box vs object**: two one-sided tests whose minimum is taken.
//!   1. *Object into box*: the analytic box signed distance at dense object-surface samples
//!      (held in a [`PointGrid`]). Whenever a box overlaps a solid without lying wholly
//!      inside it, the solid's surface crosses the box, so some surface point lies inside.
//!   2. *Box into object*: the object's field D at probe points on the box's corners and edges
//!      (a convex box first enters a smooth surface with a corner or an edge). A box wholly
//!      inside the object shows here too, since its corners are inside.
//!
//! - **Capsule (fingertip pad) vs object**: D at points 1 mm apart along the axis, minus the
//!   radius (D is 1-Lipschitz, so the answer is within 0.5 mm of the exact one, and exact where
//!   the deepest point is a sample). Against the table: the lower end's height minus the radius.
//! - **Exact box and hull distances**: where the object is a mesh ([`ObjectCollider::new`]
//!   with a mesh field), the sampled answer of a box or hull within [`EXACT_REACH`] is replaced by
//!   parry's exact shape–mesh contact whenever that is lower, so a clearance is never
//!   over-stated by the sampling. The solvers' grid collider keeps the sampled test.
//! - **Convex mesh hull vs object**: the box's two tests with the hull in the box's place:
//!   the field at probes along the hull's edges, and the exact signed distance to the hull
//!   (parry's point projection) at the object's surface samples. Against the table a hull's
//!   clearance is its lowest vertex's height (exact).
//!
//! - **Screen** ([`ObjectCollider::with_screen`]): with a grid of the exact field, a probe or pad
//!   point is queried only when the grid's rigorous lower bound ([`SdfGrid::lower_bound`]) is
//!   below the best distance so far (and the margin). Below the margin the answer is the same
//!   minimum; certification uses it for meshes without boundary.
//!
//!   The sampled minimum can miss an overlap thinner than about half the sample spacing;
//!   `ClearanceConfig` sets both spacings. Beyond `margin` from the object a box is not
//!   refined: the answer D(centre) − (bounding radius) is then a lower bound that is itself
//!   ≥ margin, so no constraint near zero is affected.
//!
//! # Gradients
//! For a witness pair (`h` on the hand, `o` on the obstacle) with unit normal `n` pointing from
//! the obstacle towards the hand, φ changes to first order by `nᵀ · J_h · δ`, where `J_h` is
//! the point Jacobian of the hand's material point at `h` ([`Kinematics::point_jacobian`]).
//! This is exact wherever the witness pair is unique (the envelope theorem).

use super::kinematics::Kinematics;
use super::model::{CollisionGeometry, ConvexHull, HandModel, JointKind};
use super::shape_distance::{box_corners, box_edges};
pub use super::shape_distance::{box_signed_distance, fingertip_pad_cut, hull_signed_distance};
use crate::geometry::field::SignedDistanceField;
use crate::geometry::point_grid::PointGrid;
use crate::geometry::sdf_grid::SdfGrid;
use crate::math::{point_from_glam, Iso3, Mat3, Point3, Real, Vec3};
use nalgebra::DVector;
use std::sync::Arc;

/// Sampled box and hull clearances below this are refined by parry's exact shape–mesh
/// contact, metres.
pub const EXACT_REACH: Real = 0.003;

/// Sampling and refinement settings of the box-vs-object test.
#[derive(Clone, Copy, Debug)]
pub struct ClearanceConfig {
    /// Spacing of the probe points along box edges, metres.
    pub probe_spacing: Real,
    /// Distance beyond which a box is not refined, metres.
    pub margin: Real,
    /// Height of the table top (world z).
    pub table_height: Real,
    /// Whether clearances carry their gradients. Without them every gradient is empty and
    /// no Jacobian is computed: the values alone, for scoring configurations.
    pub gradients: bool,
}

impl Default for ClearanceConfig {
    fn default() -> Self {
        Self {
            probe_spacing: 0.003,
            margin: 0.02,
            table_height: 0.0,
            gradients: true,
        }
    }
}

/// A witness pair and the signed distance between its points.
#[derive(Clone, Copy, Debug)]
struct Witness {
    distance: Real,
    on_hand: Point3,
    on_obstacle: Point3,
    /// Unit normal from the obstacle towards the hand.
    normal: Vec3,
}

/// One collision primitive of the hand, with what the tests need precomputed.
#[derive(Clone, Debug)]
pub struct HandShape {
    /// The link carrying it.
    pub link: usize,
    /// Its frame in the link frame.
    pub origin: Iso3,
    /// The primitive.
    pub geometry: CollisionGeometry,
    /// `Some(i)` when this sphere is planner fingertip `i` (an index into
    /// `HandModel::fingertips`): such a tip is meant to touch the object, so only its table
    /// clearance counts.
    pub planner_tip: Option<usize>,
    /// `Some(i)` for every shape of fingertip `i`'s tip link (its sphere and its pad), planner
    /// finger or not: these are the "tip" shapes, outside `min_link_clearance`.
    pub fingertip: Option<usize>,
    /// `Some(i)` when this capsule is planner fingertip `i`'s pad: it may press into the
    /// object as deep as the tip sphere's band allows.
    pub pad_of: Option<usize>,
    /// The box's 12 edges or the hull's edges in the shape frame, walked by the probes
    /// (empty for spheres).
    probe_edges: Vec<[Point3; 2]>,
    /// The hull of a [`CollisionGeometry::Convex`] shape.
    pub hull: Option<ConvexHull>,
    /// The same primitive as parry's shape, built once for the exact and self-collision
    /// queries.
    parry: parry3d_f64::shape::SharedShape,
}

impl HandShape {
    /// The radius of a ball about the shape frame's origin that holds the shape.
    pub fn bounding_radius(&self) -> Real {
        match self.geometry {
            CollisionGeometry::Sphere { radius } => radius,
            CollisionGeometry::Box { half_extents } => half_extents.norm(),
            CollisionGeometry::Capsule {
                half_length,
                radius,
            } => half_length + radius,
            CollisionGeometry::Convex { bound, .. } => bound,
        }
    }

    /// The shape as parry sees it, in its own frame.
    pub fn parry_shape(&self) -> &parry3d_f64::shape::SharedShape {
        &self.parry
    }
}

/// parry's shape of `geometry` (with its hull, for a convex mesh shape).
fn to_parry(
    geometry: CollisionGeometry,
    hull: Option<&ConvexHull>,
) -> parry3d_f64::shape::SharedShape {
    use parry3d_f64::shape::SharedShape;
    match (geometry, hull) {
        (CollisionGeometry::Sphere { radius }, _) => SharedShape::ball(radius),
        (CollisionGeometry::Box { half_extents }, _) => {
            SharedShape::cuboid(half_extents.x, half_extents.y, half_extents.z)
        }
        (
            CollisionGeometry::Capsule {
                half_length,
                radius,
            },
            _,
        ) => SharedShape::capsule_z(half_length, radius),
        (CollisionGeometry::Convex { .. }, Some(h)) => SharedShape(h.shape.clone()),
        (CollisionGeometry::Convex { bound, .. }, None) => SharedShape::ball(bound),
    }
}

/// The obstacle a clearance was measured against.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Obstacle {
    /// The grasped object.
    Object,
    /// The table top.
    Table,
}

/// The clearance of one hand shape to one obstacle.
#[derive(Clone, Debug)]
pub struct ShapeClearance {
    /// Index into [`HandCollider::shapes`].
    pub shape: usize,
    /// What it was measured against.
    pub obstacle: Obstacle,
    /// Signed distance, metres (negative: overlap depth).
    pub distance: Real,
    /// Witness point on the hand (world).
    pub on_hand: Point3,
    /// Witness point on the obstacle (world).
    pub on_obstacle: Point3,
    /// Unit normal from the obstacle towards the hand.
    pub normal: Vec3,
    /// ∂φ/∂δ, length 6 + n (empty without [`ClearanceConfig::gradients`]).
    pub gradient: DVector<Real>,
}

/// The field of an [`ObjectCollider`]: borrowed, or shared (e.g. a grid built for it).
#[derive(Clone)]
enum FieldRef<'a> {
    Borrowed(&'a dyn SignedDistanceField),
    Shared(Arc<dyn SignedDistanceField>),
}

/// An object placed in the world for collision tests: its field (body frame), its pose and
/// dense surface samples.
#[derive(Clone)]
pub struct ObjectCollider<'a> {
    field: FieldRef<'a>,
    body_to_world: Iso3,
    /// `body_to_world`'s rotation as a matrix: a probe's three frame changes cost a third of
    /// the quaternion's arithmetic.
    rotation: Mat3,
    samples: Arc<PointGrid>,
    /// The object's triangle mesh (body frame) for exact box and hull distances.
    mesh: Option<&'a parry3d_f64::shape::TriMesh>,
    /// A grid of `field` whose [`SdfGrid::lower_bound`] lets the tests skip queries that
    /// cannot change their answer ([`ObjectCollider::with_screen`]).
    screen: Option<Arc<SdfGrid>>,
}

impl<'a> ObjectCollider<'a> {
    /// `surface_points` are in the body frame; use a spacing of 1–2 mm (for example the
    /// mesh vertices plus Poisson-disk samples).
    pub fn new(
        field: &'a dyn SignedDistanceField,
        body_to_world: Iso3,
        surface_points: &[Point3],
    ) -> Self {
        let world: Vec<Point3> = surface_points.iter().map(|p| body_to_world * p).collect();
        Self {
            field: FieldRef::Borrowed(field),
            body_to_world,
            rotation: body_to_world.rotation.to_rotation_matrix().into_inner(),
            samples: Arc::new(PointGrid::new(world, 0.01)),
            mesh: None,
            screen: None,
        }
    }

    /// The same collider with `grid`, a sampled grid of its own field (body frame), as a
    /// screen: a probe or pad point whose grid lower bound already reaches the best distance
    /// so far is not queried on the field, since it could not lower it. The answer below
    /// `ClearanceConfig::margin` is unchanged, exact queries get fewer; beyond the margin it
    /// stays a lower bound at least the margin. Sound only when the field is 1-Lipschitz (a
    /// surface without boundary): [`SdfGrid::lower_bound`].
    pub fn with_screen(&self, grid: Arc<SdfGrid>) -> ObjectCollider<'a> {
        Self {
            screen: Some(grid),
            ..self.clone()
        }
    }

    /// The screen's lower bound of the field at a world point, when there is a screen.
    #[inline]
    fn lower_bound_world(&self, p: &Point3) -> Option<Real> {
        let grid = self.screen.as_ref()?;
        Some(grid.lower_bound(&self.to_body(p)))
    }

    /// The same collider with the object's triangle mesh (body frame), so that box and hull
    /// clearances near the object are exact (module docs).
    pub fn with_mesh(mut self, mesh: Option<&'a parry3d_f64::shape::TriMesh>) -> Self {
        self.mesh = mesh;
        self
    }

    /// The same object, pose and surface samples answered through another field (body frame),
    /// e.g. a sampled grid of the same object for an optimiser.
    pub fn with_field(&self, field: Arc<dyn SignedDistanceField>) -> ObjectCollider<'a> {
        Self {
            field: FieldRef::Shared(field),
            body_to_world: self.body_to_world,
            rotation: self.rotation,
            samples: Arc::clone(&self.samples),
            mesh: None,
            screen: None,
        }
    }

    /// The same collider with its surface samples thinned to at most one per cube of side
    /// `spacing` (the first in input order; deterministic). Coarser samples miss an overlap
    /// only where the object's surface enters a box by less than about `spacing`²/(4R)
    /// (R its radius of curvature) or at a corner by less than `spacing`/2.
    pub fn thinned(&self, spacing: Real) -> ObjectCollider<'a> {
        let mut seen = std::collections::HashSet::new();
        let kept: Vec<Point3> = self
            .samples
            .points()
            .iter()
            .filter(|p| seen.insert(p.coords.map(|x| (x / spacing).floor() as i64)))
            .copied()
            .collect();
        Self {
            field: self.field.clone(),
            body_to_world: self.body_to_world,
            rotation: self.rotation,
            samples: Arc::new(PointGrid::new(kept, 0.01)),
            mesh: self.mesh,
            screen: self.screen.clone(),
        }
    }

    /// Number of surface samples.
    pub fn sample_count(&self) -> usize {
        self.samples.points().len()
    }

    /// A world point in the body frame.
    #[inline]
    fn to_body(&self, p: &Point3) -> Point3 {
        Point3::from(
            self.rotation
                .tr_mul(&(p.coords - self.body_to_world.translation.vector)),
        )
    }

    /// The field's signed distance at a world point: `query_world(p).0`, for less.
    #[inline]
    fn distance_world(&self, p: &Point3) -> Real {
        let local = self.to_body(p);
        match &self.field {
            FieldRef::Borrowed(f) => f.distance(&local),
            FieldRef::Shared(f) => f.distance(&local),
        }
    }

    /// The field queried at a world point, answered in the world frame.
    pub fn query_world(&self, p: &Point3) -> (Real, Point3, Vec3) {
        let local = self.to_body(p);
        let t = &self.body_to_world.translation.vector;
        let q = match &self.field {
            FieldRef::Borrowed(f) => f.query(&local),
            FieldRef::Shared(f) => f.query(&local),
        };
        (
            q.distance,
            Point3::from(self.rotation * q.closest.coords + t),
            self.rotation * q.normal,
        )
    }
}

/// The hand's collision shapes and the clearance tests over them.
#[derive(Clone, Debug)]
pub struct HandCollider {
    /// Every collision primitive of the hand.
    pub shapes: Vec<HandShape>,
    /// Test settings.
    pub config: ClearanceConfig,
}

impl HandCollider {
    /// Collects every link's collision shapes. A sphere on a planner fingertip's link is
    /// marked as that tip; the boxes of a link carrying a fingertip are cut to end the spec's
    /// `distal_box_end` before the tip centre ([`fingertip_pad_cut`]), and each fingertip's
    /// pad capsule, when the spec gives one, is added on its tip link.
    pub fn new(model: &HandModel, config: ClearanceConfig) -> Self {
        let mut shapes = Vec::new();
        let is_planner = |t: usize| model.planner_fingers.contains(&t);
        for (l, link) in model.links.iter().enumerate() {
            // The tip centres carried rigidly by this link, in its frame, with where its
            // boxes end before them.
            let cuts: Vec<(Point3, Real)> = model
                .fingertips
                .iter()
                .filter_map(|tip| {
                    let tip_link = &model.links[tip.link];
                    (tip_link.parent == Some(l) && tip_link.joint == JointKind::Fixed)
                        .then(|| (tip_link.origin * tip.offset, tip.distal_box_end))
                })
                .collect();
            let on_tip = model.fingertips.iter().position(|t| t.link == l);
            'shapes: for c in &link.collision {
                let mut c = *c;
                for &(center, end) in &cuts {
                    match fingertip_pad_cut(&c, &center, end) {
                        Some(cut) => c = cut,
                        None => continue 'shapes,
                    }
                }
                let planner_tip = match c.geometry {
                    CollisionGeometry::Sphere { .. } => on_tip.filter(|&t| is_planner(t)),
                    _ => None,
                };
                let hull = match c.geometry {
                    CollisionGeometry::Convex { hull, .. } => {
                        Some(model.convex_hulls[hull].clone())
                    }
                    _ => None,
                };
                let probe_edges = match (c.geometry, &hull) {
                    (CollisionGeometry::Box { half_extents }, _) => box_edges(&half_extents),
                    (CollisionGeometry::Convex { .. }, Some(h)) => h
                        .edges
                        .iter()
                        .map(|e| e.map(|v| h.vertices[v as usize]))
                        .collect(),
                    _ => Vec::new(),
                };
                shapes.push(HandShape {
                    link: l,
                    origin: c.origin,
                    geometry: c.geometry,
                    planner_tip,
                    fingertip: on_tip,
                    pad_of: None,
                    probe_edges,
                    parry: to_parry(c.geometry, hull.as_ref()),
                    hull,
                });
            }
            for (t, tip) in model.fingertips.iter().enumerate() {
                if let (true, Some(pad)) = (tip.link == l, tip.pad) {
                    shapes.push(HandShape {
                        link: l,
                        origin: pad.origin,
                        geometry: pad.geometry,
                        planner_tip: None,
                        fingertip: Some(t),
                        pad_of: is_planner(t).then_some(t),
                        probe_edges: Vec::new(),
                        hull: None,
                        parry: to_parry(pad.geometry, None),
                    });
                }
            }
        }
        Self { shapes, config }
    }

    /// World pose of shape `s`.
    #[inline]
    pub fn shape_pose(&self, kin: &Kinematics, s: usize) -> Iso3 {
        kin.link_pose(self.shapes[s].link) * self.shapes[s].origin
    }

    /// Turns a witness pair into a clearance, with its gradient `nᵀ J_h` when `gradient`.
    #[allow(clippy::too_many_arguments)]
    fn clearance(
        &self,
        model: &HandModel,
        kin: &Kinematics,
        s: usize,
        obstacle: Obstacle,
        w: Witness,
        gradient: bool,
    ) -> ShapeClearance {
        let mut c = ShapeClearance {
            shape: s,
            obstacle,
            distance: w.distance,
            on_hand: w.on_hand,
            on_obstacle: w.on_obstacle,
            normal: w.normal,
            gradient: DVector::zeros(0),
        };
        if gradient {
            c.gradient = self.clearance_gradient(model, kin, &c);
        }
        c
    }

    /// ∂φ/∂δ = nᵀ J_h(on_hand) of a clearance, the gradient it carries under
    /// [`ClearanceConfig::gradients`]; for a solver that needs it only where a hinge is active.
    pub fn clearance_gradient(
        &self,
        model: &HandModel,
        kin: &Kinematics,
        c: &ShapeClearance,
    ) -> DVector<Real> {
        let jac = kin.point_jacobian(model, self.shapes[c.shape].link, &c.on_hand);
        DVector::from_iterator(jac.ncols(), jac.column_iter().map(|col| c.normal.dot(&col)))
    }

    /// Clearance of shape `s` to the table (exact).
    pub fn table_clearance(&self, model: &HandModel, kin: &Kinematics, s: usize) -> ShapeClearance {
        self.table_clearance_with(model, kin, s, self.config.gradients)
    }

    /// [`HandCollider::table_clearance`], with its gradient only when `gradient`.
    pub(crate) fn table_clearance_with(
        &self,
        model: &HandModel,
        kin: &Kinematics,
        s: usize,
        gradient: bool,
    ) -> ShapeClearance {
        self.table_clearance_at(model, kin, s, &self.shape_pose(kin, s), gradient)
    }

    /// [`HandCollider::table_clearance_with`] with shape `s` at `pose`
    /// ([`HandCollider::shape_pose`]).
    pub(crate) fn table_clearance_at(
        &self,
        model: &HandModel,
        kin: &Kinematics,
        s: usize,
        pose: &Iso3,
        gradient: bool,
    ) -> ShapeClearance {
        let pose = *pose;
        let h = self.config.table_height;
        let (low, reach) = match self.shapes[s].geometry {
            CollisionGeometry::Sphere { radius } => (Point3::from(pose.translation.vector), radius),
            CollisionGeometry::Capsule {
                half_length,
                radius,
            } => {
                let ends = [-half_length, half_length].map(|z| pose * Point3::new(0.0, 0.0, z));
                (
                    if ends[0].z <= ends[1].z {
                        ends[0]
                    } else {
                        ends[1]
                    },
                    radius,
                )
            }
            CollisionGeometry::Box { half_extents } => {
                let lowest = box_corners(&half_extents)
                    .map(|c| pose * c)
                    .into_iter()
                    .min_by(|a, b| a.z.total_cmp(&b.z))
                    .expect("a box has corners");
                (lowest, 0.0)
            }
            CollisionGeometry::Convex { .. } => {
                let hull = self.shapes[s]
                    .hull
                    .as_ref()
                    .expect("a convex shape has its hull");
                let lowest = hull
                    .vertices
                    .iter()
                    .map(|v| pose * v)
                    .min_by(|a, b| a.z.total_cmp(&b.z))
                    .expect("a hull has vertices");
                (lowest, 0.0)
            }
        };
        let on_hand = low - Vec3::z() * reach;
        let on_table = Point3::new(on_hand.x, on_hand.y, h);
        self.clearance(
            model,
            kin,
            s,
            Obstacle::Table,
            Witness {
                distance: on_hand.z - h,
                on_hand,
                on_obstacle: on_table,
                normal: Vec3::z(),
            },
            gradient,
        )
    }

    /// Clearance of shape `s` to the object; `None` for a planner fingertip.
    pub fn object_clearance(
        &self,
        model: &HandModel,
        kin: &Kinematics,
        object: &ObjectCollider,
        s: usize,
    ) -> Option<ShapeClearance> {
        self.object_clearance_with(model, kin, object, s, self.config.gradients)
    }

    /// [`HandCollider::object_clearance`], with its gradient only when `gradient`.
    pub(crate) fn object_clearance_with(
        &self,
        model: &HandModel,
        kin: &Kinematics,
        object: &ObjectCollider,
        s: usize,
        gradient: bool,
    ) -> Option<ShapeClearance> {
        self.object_clearance_at(model, kin, object, s, &self.shape_pose(kin, s), gradient)
    }

    /// [`HandCollider::object_clearance_with`] with shape `s` at `pose`
    /// ([`HandCollider::shape_pose`]).
    pub(crate) fn object_clearance_at(
        &self,
        model: &HandModel,
        kin: &Kinematics,
        object: &ObjectCollider,
        s: usize,
        pose: &Iso3,
        gradient: bool,
    ) -> Option<ShapeClearance> {
        let shape = &self.shapes[s];
        if shape.planner_tip.is_some() {
            return None;
        }
        let pose = *pose;
        let center = Point3::from(pose.translation.vector);
        let half_extents = match shape.geometry {
            CollisionGeometry::Sphere { radius } => {
                let (d_center, closest, n_center) = object.query_world(&center);
                let on_hand = center - n_center * radius;
                return Some(self.clearance(
                    model,
                    kin,
                    s,
                    Obstacle::Object,
                    Witness {
                        distance: d_center - radius,
                        on_hand,
                        on_obstacle: closest,
                        normal: n_center,
                    },
                    gradient,
                ));
            }
            CollisionGeometry::Capsule {
                half_length,
                radius,
            } => {
                return Some(self.clearance(
                    model,
                    kin,
                    s,
                    Obstacle::Object,
                    capsule_witness(object, &pose, half_length, radius, self.config.margin),
                    gradient,
                ));
            }
            CollisionGeometry::Box { half_extents } => half_extents,
            CollisionGeometry::Convex { bound, .. } => Vec3::repeat(bound),
        };
        // A hull's `half_extents` is the cube about its bounding sphere, so `bound` is the
        // sphere's radius itself, not the cube's diagonal.
        let hull = shape.hull.as_ref();
        let bound = match shape.geometry {
            CollisionGeometry::Convex { bound, .. } => bound,
            _ => half_extents.norm(),
        };
        let margin = self.config.margin;
        let far = |(d_center, closest, n_center): (Real, Point3, Vec3)| Witness {
            distance: d_center - bound,
            on_hand: center - n_center * bound,
            on_obstacle: closest,
            normal: n_center,
        };
        // With a screen the centre is queried only when its bound says the shape is far.
        let center_query = match object.lower_bound_world(&center) {
            Some(lb) if lb - bound < margin => None,
            _ => Some(object.query_world(&center)),
        };
        if let Some(q) = center_query {
            if q.0 - bound >= margin {
                return Some(self.clearance(model, kin, s, Obstacle::Object, far(q), gradient));
            }
        }

        let mut best = Witness {
            distance: Real::INFINITY,
            on_hand: center,
            on_obstacle: center_query.map_or(center, |q| q.1),
            normal: center_query.map_or(Vec3::z(), |q| q.2),
        };

        // 1. Box probes against the object's field, walking each edge. D is 1-Lipschitz, so
        //    after a probe at distance d every probe within d − t of it (t the lower of the best
        //    so far and the margin) is at least t away and cannot improve the answer. A probe
        //    whose screen bound already reaches t is stepped over the same way on the bound.
        // The screened probe with the lowest bound, queried if no probe was.
        let mut lowest_screened: Option<(Real, Point3)> = None;
        // Probes read the distance alone; the deepest one's closest point and normal are
        // queried once the walk is done (the same answer as querying each in full).
        let mut probe_best = false;
        for [a, b] in &shape.probe_edges {
            let (a, b) = (pose * a, pose * b);
            let n = ((b - a).norm() / self.config.probe_spacing).ceil().max(1.0) as usize;
            let step = (b - a).norm() / n as Real;
            let mut k = 0;
            while k <= n {
                let y = a + (b - a) * (k as Real / n as Real);
                let threshold = best.distance.min(margin);
                let d = match object.lower_bound_world(&y) {
                    Some(lb) if lb >= threshold => {
                        if lowest_screened.is_none_or(|(l, _)| lb < l) {
                            lowest_screened = Some((lb, y));
                        }
                        lb
                    }
                    _ => {
                        let d = object.distance_world(&y);
                        if d < best.distance {
                            best.distance = d;
                            best.on_hand = y;
                            probe_best = true;
                        }
                        d
                    }
                };
                let threshold = best.distance.min(margin);
                // Non-negative, so truncation is the floor.
                k += 1 + ((d - threshold).max(0.0) / step) as usize;
            }
        }
        if probe_best {
            let (d, on_obj, normal) = object.query_world(&best.on_hand);
            best = Witness {
                distance: d,
                on_hand: best.on_hand,
                on_obstacle: on_obj,
                normal,
            };
        }
        if let (Real::INFINITY, Some((_, y))) = (best.distance, lowest_screened) {
            // Every probe screened at or beyond the margin: the probes' answer is at least the
            // margin, as it is unscreened; the lowest-bound probe gives it a real witness.
            let (d, on_obj, normal) = object.query_world(&y);
            best = Witness {
                distance: d,
                on_hand: y,
                on_obstacle: on_obj,
                normal,
            };
        }

        // 2. Object surface samples against the analytic box: only those within the best
        //    distance so far of the box can improve it.
        let inflate = best.distance.clamp(0.0, margin);
        let world_half = match hull {
            // The bounding sphere's cube is the same in every orientation.
            Some(_) => half_extents + Vec3::repeat(inflate),
            None => {
                pose.rotation.to_rotation_matrix().matrix().abs() * half_extents
                    + Vec3::repeat(inflate)
            }
        };
        // d ≥ the largest per-axis excess (a hull: the distance beyond its bounding sphere),
        // which is 1-Lipschitz in the sample's position.
        let excess = |local: &Point3| match hull {
            Some(_) => local.coords.norm() - bound,
            None => (local.coords.abs() - half_extents).max(),
        };
        object.samples.for_each_near_pruned(
            &(center - world_half),
            &(center + world_half),
            &mut best,
            // A cell all of whose samples have an excess at or above the best is skipped, as
            // the per-sample test below would skip each of them; the slack covers the
            // bound's own rounding.
            |best, centre, radius| {
                excess(&pose.inverse_transform_point(centre)) - radius - 1e-12 < best.distance
            },
            |best, _, x| {
                let local = pose.inverse_transform_point(x);
                // Such a sample cannot improve the best.
                if excess(&local) >= best.distance {
                    return;
                }
                let (d, on_box, n_local) = match hull {
                    Some(h) => hull_signed_distance(h, &local),
                    None => box_signed_distance(&half_extents, &local),
                };
                if d < best.distance {
                    *best = Witness {
                        distance: d,
                        on_hand: pose * on_box,
                        on_obstacle: *x,
                        normal: -(pose.rotation * n_local),
                    };
                }
            },
        );
        // Only near contact is the sampling error (about a millimetre) worth parry's exact
        // query, which visits every triangle within reach.
        if best.distance < EXACT_REACH {
            if let Some(exact) = object.exact_contact(&pose, shape.parry_shape(), EXACT_REACH) {
                if exact.distance < best.distance {
                    best = exact;
                }
            }
        }
        Some(self.clearance(model, kin, s, Obstacle::Object, best, gradient))
    }

    /// Every shape's clearance to the object (when given) and to the table (when `table`).
    pub fn evaluate(
        &self,
        model: &HandModel,
        kin: &Kinematics,
        object: Option<&ObjectCollider>,
        table: bool,
    ) -> Vec<ShapeClearance> {
        let mut out = Vec::with_capacity(2 * self.shapes.len());
        for s in 0..self.shapes.len() {
            if let Some(obj) = object {
                out.extend(self.object_clearance(model, kin, obj, s));
            }
            if table {
                out.push(self.table_clearance(model, kin, s));
            }
        }
        out
    }
}

/// The deepest point of a capsule of half length `h` and radius `r` (axis on its frame's z)
/// against the object: D at points at most 1 mm apart along the axis, minus `r`. Beyond
/// `margin` (judged from the centre) the centre's bound is returned.
fn capsule_witness(
    object: &ObjectCollider,
    pose: &Iso3,
    h: Real,
    r: Real,
    margin: Real,
) -> Witness {
    let center = Point3::from(pose.translation.vector);
    // With a screen the centre is queried only when its bound says the capsule is far.
    let center_query = match object.lower_bound_world(&center) {
        Some(lb) if lb - h - r < margin => None,
        _ => Some(object.query_world(&center)),
    };
    if let Some((d_center, closest, n_center)) = center_query {
        if d_center - h - r >= margin {
            return Witness {
                distance: d_center - h - r,
                on_hand: center - n_center * (h + r),
                on_obstacle: closest,
                normal: n_center,
            };
        }
    }
    let n = ((2.0 * h) / 1e-3).ceil().max(1.0) as usize;
    let mut best = Witness {
        distance: Real::INFINITY,
        on_hand: center,
        on_obstacle: center_query.map_or(center, |q| q.1),
        normal: center_query.map_or(Vec3::z(), |q| q.2),
    };
    let mut deepest = None;
    for k in 0..=n {
        let z = -h + 2.0 * h * (k as Real / n as Real);
        let x = pose * Point3::new(0.0, 0.0, z);
        // A point whose screen bound cannot beat the best is not queried.
        if object
            .lower_bound_world(&x)
            .is_some_and(|lb| lb - r >= best.distance)
        {
            continue;
        }
        let d = object.distance_world(&x);
        if d - r < best.distance {
            best.distance = d - r;
            deepest = Some(x);
        }
    }
    // The deepest axis point's closest point and normal, queried once (as each in full).
    if let Some(x) = deepest {
        let (d, on_obj, normal) = object.query_world(&x);
        best = Witness {
            distance: d - r,
            on_hand: x - normal * r,
            on_obstacle: on_obj,
            normal,
        };
    }
    best
}

impl ObjectCollider<'_> {
    /// parry's exact contact between a convex hand shape at `pose` (world) and the object's
    /// mesh, when the collider has one and they are within `margin`: the distance (negative:
    /// the depth past the deepest triangle), witness points and the normal from the object
    /// towards the hand.
    fn exact_contact(
        &self,
        pose: &Iso3,
        shape: &parry3d_f64::shape::SharedShape,
        margin: Real,
    ) -> Option<Witness> {
        let mesh = self.mesh?;
        let c = parry3d_f64::query::contact(
            &crate::math::iso_to_parry(pose),
            shape.as_ref(),
            &crate::math::iso_to_parry(&self.body_to_world),
            mesh,
            margin,
        )
        .ok()??;
        Some(Witness {
            distance: c.dist,
            on_hand: point_from_glam(c.point1),
            on_obstacle: point_from_glam(c.point2),
            normal: -crate::math::vec_from_glam(c.normal1),
        })
    }
}

/// The smallest clearance of a set, if any.
pub fn min_clearance(entries: &[ShapeClearance]) -> Option<&ShapeClearance> {
    entries
        .iter()
        .min_by(|a, b| a.distance.total_cmp(&b.distance))
}
