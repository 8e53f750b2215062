//! The shadow volume of a single camera view: the observed surface and the space hidden
//! behind it, as one closed, consistently oriented, 2-manifold triangle mesh.
//!
//! A camera at `o` sees the front of an object. Whatever it did not see may be object, so a
//! hand planned on the view must stay out of every point behind the observed surface along
//! the rays from `o`. [`shadow_mesh`] builds that region as a solid, so every collision
//! test, signed distance and certificate that works on a mesh keeps the hand out of it.
//!
//! # Construction
//! 1. **Depth image.** The camera looks at the cloud's centroid ([`look_at`]). A point with
//!    camera coordinates `(x, y, z)` falls in the pixel of `(x/z, y/z)` on a square grid of
//!    pitch `h = pitch_spacings · s / z̄` (`s` the median point spacing, `z̄` the median depth),
//!    so a pixel is about `pitch_spacings` point spacings wide at the object. Each pixel keeps
//!    the nearest depth `z` of its points.
//! 2. **Mask.** A morphological closing (dilation then erosion, a square of `2·closing + 1`
//!    pixels) fills the small holes of sparse sampling, which would otherwise be free tunnels
//!    through the object; a filled pixel takes the mean depth of the observed pixels in its
//!    window. Pixels with no 8-neighbour are dropped. Then every 2 × 2 block whose two
//!    occupied pixels touch only at a corner gets a third pixel, so no corner is a bow tie.
//! 3. **Front surface.** Each pixel is a square whose corners lie on the corner rays
//!    `d = R (a, b, 1)` at the mean depth of the pixels sharing the corner, then moved along
//!    the ray onto the cloud's implicit surface `f = 0` by Newton steps
//!    `z ← z − f(o + z d)/(∇f·d)` when given one (smoother normals than raw depths; a step
//!    that does not converge within one pitch keeps the raw depth). A corner on the
//!    silhouette (fewer than four occupied pixels around it) lies up to a pixel beyond the
//!    object's outline, and contacts at the outline are those that oppose each other; it is
//!    moved onto `f = 0` by gradient steps `x ← x − f ∇f/|∇f|²`, at most ¾ pitch (further
//!    folds the front over its neighbours).
//! 4. **Back surface.** Each front corner `o + z d` is pushed along its ray to the table plane
//!    `z_world = 0`, at most `max_thickness` and at least `min_thickness` behind the front.
//! 5. **Walls.** Every boundary edge of the front (silhouettes and holes) is joined to its
//!    back copy by two triangles along the rays.
//! 6. **Smooth outline.** The outline is a pixel staircase, and walls along it turn by 90° a
//!    pixel: a pad's patch on a smooth side seen edge-on, where the contacts that oppose each
//!    other lie, would span them and read as an edge (about 50° of variation where the can
//!    turns 5°). Each outline vertex is averaged with its two neighbours along the outline,
//!    `p ← (p₋ + 2p + p₊)/4`, `OUTLINE_PASSES` times, then moved back onto `f = 0` as in
//!    step 3. A vertex whose move turns one of its faces by more than 80° (a fold, which
//!    would flip the signed distance around it) goes halfway back, up to `UNFOLD_ROUNDS`
//!    times, then all the way.
//!
//! The front faces the camera, the back faces away, the walls outward. For a triangle of
//! three rays with front depths `tᵢ` and back depths `sᵢ > tᵢ`, a ray `r = Σμᵢdᵢ` inside
//! their cone meets the planes at `1/Σ(μᵢ/tᵢ) < 1/Σ(μᵢ/sᵢ)`: front and back never cross, so
//! the surface is embedded. Depth discontinuities are not split: the slope joining a near and
//! a far pixel closes the space between them, which may be free, so the volume errs on the
//! side of caution.
//!
//! # Camera estimate
//! Every normal of a view faces its camera, so [`estimate_camera`] puts the camera at
//! `c + ESTIMATED_CAMERA_DISTANCE · n̄/|n̄|` (`c` the centroid, `n̄` the mean unit normal)
//! and calls the cloud a single view when at least [`SINGLE_VIEW_FACING`] of the normals
//! face that point. A complete or fused cloud has normals facing every way and fails.

use super::normals::{pca_normals_like, FINE_NORMAL_NEIGHBOURS};
use super::{bounds, median_spacing, CloudError, CloudSurface, PointIndex};
use crate::geometry::camera::look_at;
use crate::geometry::mesh::Mesh;
use crate::math::{centroid, Point3, Real, Vec3};

/// How far from the centroid [`estimate_camera`] puts the camera, metres (the dataset's
/// views are 0.4–0.7 m away).
pub const ESTIMATED_CAMERA_DISTANCE: Real = 0.5;

/// The fraction of normals that must face the estimated camera for a cloud to be one view.
pub const SINGLE_VIEW_FACING: Real = 0.9;

/// The largest angle between the optical axis and the ray to a point, degrees: a camera
/// closer than this allows is inside or beside the cloud.
pub const MAX_RAY_ANGLE_DEG: Real = 60.0;

/// Most pixels of the depth image.
const MAX_PIXELS: usize = 4_000_000;

/// How a shadow volume is built (module docs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShadowConfig {
    /// Pixel pitch at the object in median point spacings.
    pub pitch_spacings: Real,
    /// Radius of the closing, pixels.
    pub closing: usize,
    /// Largest depth of the hidden space behind the front, metres, along the ray.
    pub max_thickness: Real,
    /// Smallest depth behind the front, metres: a front point on the table still bounds a
    /// solid.
    pub min_thickness: Real,
}

impl Default for ShadowConfig {
    /// 1.5 spacings a pixel, a 2-pixel closing, 0.3 m at most (more than any one-hand
    /// object) and 1 mm at least behind the front.
    fn default() -> Self {
        Self {
            pitch_spacings: 1.5,
            closing: 2,
            max_thickness: 0.3,
            min_thickness: 1e-3,
        }
    }
}

/// A camera position estimated from a cloud's normals ([`estimate_camera`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraEstimate {
    /// The estimated camera centre, world frame.
    pub eye: Point3,
    /// The fraction of normals `n̂ᵢ` with `n̂ᵢ·(eye − pᵢ) > 0`.
    pub facing: Real,
}

impl CameraEstimate {
    /// True when the cloud looks like one view: at least [`SINGLE_VIEW_FACING`] of its
    /// normals face `eye`.
    pub fn is_single_view(&self) -> bool {
        self.facing >= SINGLE_VIEW_FACING
    }
}

/// The camera of a view estimated from its outward normals (module docs); `None` for an
/// empty cloud or normals that cancel out.
pub fn estimate_camera(points: &[Point3], normals: &[Vec3]) -> Option<CameraEstimate> {
    if points.is_empty() || normals.len() != points.len() {
        return None;
    }
    let centroid = centroid(points);
    let mean: Vec3 = normals.iter().sum::<Vec3>() / normals.len() as Real;
    if mean.norm().is_nan() || mean.norm() <= 1e-6 {
        return None;
    }
    let eye = centroid + ESTIMATED_CAMERA_DISTANCE * mean.normalize();
    Some(CameraEstimate {
        eye,
        facing: facing_fraction(points, normals, &eye),
    })
}

/// The fraction of normals `n̂ᵢ` with `n̂ᵢ·(eye − pᵢ) > 0` (0 for no points).
pub fn facing_fraction(points: &[Point3], normals: &[Vec3], eye: &Point3) -> Real {
    let facing = points
        .iter()
        .zip(normals)
        .filter(|(p, n)| n.dot(&(eye - *p)) > 0.0)
        .count();
    facing as Real / points.len().max(1) as Real
}

/// Checks that `eye` can be the camera of `points`: finite, above the table (z > 0), and
/// seeing every point within [`MAX_RAY_ANGLE_DEG`] of its axis towards their centroid.
/// `what` names the flag or estimate in the message.
pub fn check_camera(eye: &Point3, points: &[Point3], what: &str) -> Result<(), CloudError> {
    let err = |m: String| CloudError::BadParameter(format!("{what}: {m}"));
    if !eye.coords.iter().all(|x| x.is_finite()) {
        return Err(err(format!(
            "camera ({}, {}, {}) is not finite; give \"x y z\" in metres",
            eye.x, eye.y, eye.z
        )));
    }
    if eye.z <= 0.0 {
        return Err(err(format!(
            "camera z = {:.3} m is not above the table top z = 0; give the camera position the view was taken from (world frame, metres)",
            eye.z
        )));
    }
    if points.is_empty() {
        return Err(err("the cloud has no points".into()));
    }
    let c = centroid(points);
    if (c - eye).norm() < 1e-6 {
        return Err(err(
            "camera at the cloud's centroid; give the position the view was taken from".into(),
        ));
    }
    let cam = look_at(eye, &c);
    let cos_max = MAX_RAY_ANGLE_DEG.to_radians().cos();
    for (i, p) in points.iter().enumerate() {
        let q = cam.inverse_transform_point(p);
        let cos = q.z / q.coords.norm();
        if cos.is_nan() || cos < cos_max {
            return Err(err(format!(
                "point {i} ({:.3}, {:.3}, {:.3}) is {:.0}° off the camera's axis to the cloud (at most {MAX_RAY_ANGLE_DEG}°): the camera ({:.3}, {:.3}, {:.3}) is inside, beside or behind the cloud; give the position the view was taken from, e.g. 0.5 m from the object",
                p.x,
                p.y,
                p.z,
                cos.clamp(-1.0, 1.0).acos().to_degrees(),
                eye.x,
                eye.y,
                eye.z
            )));
        }
    }
    Ok(())
}

/// The shadow volume of `points` seen from `eye` (module docs), world frame, table at
/// z = 0. `surface` (the cloud's implicit surface) smooths the front; `source` names the
/// cloud in errors and in the mesh. Checks `eye` with [`check_camera`] first.
pub fn shadow_mesh(
    points: &[Point3],
    eye: &Point3,
    surface: Option<&CloudSurface>,
    config: &ShadowConfig,
    source: &str,
) -> Result<Mesh, CloudError> {
    let bad = |m: String| CloudError::BadParameter(format!("{source}: shadow volume: {m}"));
    check_camera(eye, points, source)?;
    if !(config.pitch_spacings > 0.0
        && config.max_thickness > config.min_thickness
        && config.min_thickness > 0.0)
    {
        return Err(bad(format!("invalid settings {config:?}")));
    }
    let cam = look_at(eye, &centroid(points));
    let local: Vec<Point3> = points
        .iter()
        .map(|p| cam.inverse_transform_point(p))
        .collect();
    let mut depths: Vec<Real> = local.iter().map(|q| q.z).collect();
    depths.sort_by(|a, b| a.total_cmp(b));
    let z_med = depths[depths.len() / 2];
    let spacing = median_spacing(points);
    if spacing.is_nan() || spacing <= 0.0 {
        return Err(bad(
            "the points have no spacing (fewer than two distinct points)".into(),
        ));
    }
    let pitch_m = config.pitch_spacings * spacing;
    let h = pitch_m / z_med;
    let ab: Vec<(Real, Real)> = local.iter().map(|q| (q.x / q.z, q.y / q.z)).collect();
    let (lo, hi) = bounds(
        &ab.iter()
            .map(|&(a, b)| Point3::new(a, b, 0.0))
            .collect::<Vec<_>>(),
    );
    // A margin of closing + 2 pixels keeps every dilated pixel and corner inside the image.
    let margin = config.closing + 2;
    let (a0, b0) = (lo.x - margin as Real * h, lo.y - margin as Real * h);
    let w = ((hi.x - lo.x) / h).floor() as usize + 2 * margin + 1;
    let ht = ((hi.y - lo.y) / h).floor() as usize + 2 * margin + 1;
    if w.saturating_mul(ht) > MAX_PIXELS {
        return Err(bad(format!(
            "a {w} × {ht} depth image at {:.2} mm pitch is too large; thin the cloud or give a camera that sees it whole",
            1e3 * pitch_m
        )));
    }
    let mut img = DepthImage::new(w, ht);
    for (&(a, b), q) in ab.iter().zip(&local) {
        let i = ((a - a0) / h).floor() as usize;
        let j = ((b - b0) / h).floor() as usize;
        let d = img.at_mut(i, j);
        *d = d.min(q.z);
    }
    img.close(config.closing);
    img.drop_isolated();
    img.fix_bow_ties();

    // Corners (i, j), i in 0..=w, j in 0..=ht, at a = a0 + i h, b = b0 + j h.
    let (cw, ch) = (w + 1, ht + 1);
    let mut corner_index = vec![u32::MAX; cw * ch];
    let mut front = Vec::new();
    let mut back = Vec::new();
    for j in 0..ch {
        for i in 0..cw {
            let mut sum = 0.0;
            let mut n = 0usize;
            for (di, dj) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                if i >= di && j >= dj && i - di < w && j - dj < ht {
                    let d = img.at(i - di, j - dj);
                    if d.is_finite() {
                        sum += d;
                        n += 1;
                    }
                }
            }
            if n == 0 {
                continue;
            }
            let dir = cam.rotation * Vec3::new(a0 + i as Real * h, b0 + j as Real * h, 1.0);
            let mut z = sum / n as Real;
            let mut front_point = None;
            if let Some(s) = surface {
                z = onto_surface(s, eye, &dir, z, pitch_m / dir.norm());
                if n < 4 {
                    front_point = onto_silhouette(s, &(eye + dir * z), 0.75 * pitch_m);
                }
            }
            let t_table = if dir.z < 0.0 {
                -eye.z / dir.z
            } else {
                Real::INFINITY
            };
            let len = dir.norm();
            let zb = t_table
                .min(z + config.max_thickness / len)
                .max(z + config.min_thickness / len);
            corner_index[j * cw + i] = front.len() as u32;
            front.push(front_point.unwrap_or(eye + dir * z));
            back.push(eye + dir * zb);
        }
    }
    let nf = front.len() as u32;
    let mut vertices = front;
    vertices.extend(back);
    let mut faces = Vec::new();
    let mut outline = Vec::new();
    let c = |i: usize, j: usize| corner_index[j * cw + i];
    for j in 0..ht {
        for i in 0..w {
            if !img.at(i, j).is_finite() {
                continue;
            }
            let (p00, p10, p01, p11) = (c(i, j), c(i + 1, j), c(i, j + 1), c(i + 1, j + 1));
            // (a, b) image axes: (i,j) → (i,j+1) → (i+1,j) turns clockwise seen from the
            // camera, so the normal faces it.
            faces.push([p00, p01, p10]);
            faces.push([p10, p01, p11]);
            faces.push([p00 + nf, p10 + nf, p01 + nf]);
            faces.push([p10 + nf, p11 + nf, p01 + nf]);
            // The square's edges in its front winding, each with the pixel across it.
            let edges = [
                (p00, p01, i.checked_sub(1).map(|x| (x, j))),
                (p01, p11, Some((i, j + 1))),
                (p11, p10, Some((i + 1, j))),
                (p10, p00, j.checked_sub(1).map(|y| (i, y))),
            ];
            for (a, b, across) in edges {
                let open = across.is_none_or(|(x, y)| !img.get(x, y).is_finite());
                if open {
                    outline.push((a, b));
                    faces.push([b, a, a + nf]);
                    faces.push([b, a + nf, b + nf]);
                }
            }
        }
    }
    if faces.is_empty() {
        return Err(bad("no pixel of the depth image is occupied".into()));
    }
    smooth_outline(&mut vertices, &outline, &faces, surface, 0.75 * pitch_m);
    Ok(Mesh::new(format!("shadow of {source}"), vertices, faces))
}

/// How far a contact may lie from every observed point, in median point spacings: the
/// front surface runs between points, so a contact on it is within about one spacing of one;
/// 2.5 spacings admit the noise and reject the walls and the back.
pub const OBSERVED_TOLERANCE_SPACINGS: Real = 2.5;

/// How far the true surface may lie inside a view's front at a contact, metres: the front
/// is within 0.2 mm of the true surface where the camera sees it head-on, but up to about
/// 1.3 mm outside it on the outline (p90 0.5–1.3 mm on the real scans at 45°), where the
/// contacts that oppose each other lie. The solvers press this much deeper on a view and the
/// certificate's band ends this much lower, so the tips stay in the band on the true object.
pub const VIEW_SURFACE_ERROR: Real = 1.2e-3;

/// The most a contact's normal may turn from the mean observed normal within its patch
/// ([`ObservedView::mean_normal_turn`]), degrees. On the outline the front and the smoothed
/// wall behind it meet the observed normals within 5–11° on the real soup and potted meat
/// cans (judged on the true mesh within 0.8 mm and 9.4° of the surface); on the lying mustard
/// bottle's outline, where the true side turns away under the wall, contacts that turned
/// 15.6–18.7° lay 1.2–2.0 mm off the true surface with its normal 15–18° away.
pub const MAX_OBSERVED_NORMAL_TURN_DEG: Real = 12.0;

/// Added to [`MAX_OBSERVED_NORMAL_TURN_DEG`] when the view's normals were estimated from its
/// points (a depth camera's cloud, `x y z` alone), degrees. Those normals (k-NN PCA) tilt
/// towards the camera where it sees the surface at a grazing angle, where opposing contacts
/// lie: by a median 4.7–5.3° at 85–90° from the ray on rendered views of an ellipsoid and a
/// cylinder (0.5 mm depth noise). With the bound at 12°, contacts there failed it by 12.1–14.1°
/// (median 12.9°), and the potted meat can seen from 90° certified 4 grasps in 2,000 samples
/// against 10 in 938 with the renderer's normals.
pub const ESTIMATED_NORMAL_TURN_SLACK_DEG: Real = 4.0;

/// The most a contact may lie along its normal from the nearest observed point
/// ([`ObservedView::normal_offset`]), metres: the outside judge's tolerance for a contact
/// point off the true surface. On the real scans' views, 219 contacts of 73 grasps that held
/// in both judges lay at most 1.11 mm off; two on the soup can's lid, where the front closed
/// the recess under the rim (a camera estimated from the normals), lay 2.65 mm off, and the
/// pads did not touch.
pub const MAX_OBSERVED_NORMAL_OFFSET: Real = 1.5e-3;

/// How far a contact may lie along its normal from the mean of the observed points within
/// its patch ([`ViewContact::patch_offset`]), metres. One point's depth is noisy (on the real
/// scans' renders 0.34 mm rms, up to 1.1 mm), so the nearest point's offset
/// ([`MAX_OBSERVED_NORMAL_OFFSET`]) may pass a contact the true surface lies farther from;
/// the patch's mean (some 40 points) averages that away, and 1.25 mm leaves the outside
/// judge's 1.5 mm a quarter millimetre for the patch's curvature. On the lying mustard
/// bottle seen from 90° the two contacts that lay 1.50 and 1.60 mm off the true surface were
/// 1.33 and 1.42 mm off their patch's mean, while 658 contacts of 22 view runs that held
/// in both judges were at most 1.23 mm off theirs.
pub const MAX_PATCH_OFFSET: Real = 1.25e-3;

/// What a single view says of a contact ([`ObservedView::measure`]): the five measures the
/// certificate bounds, in metres and radians, NaN where no observed point is near enough to
/// tell (every test then fails).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ViewContact {
    /// Distance to the nearest observed point ([`ObservedView::distance`]).
    pub distance: Real,
    /// Offset from that point along the contact's normal ([`ObservedView::normal_offset`]).
    pub offset: Real,
    /// Largest turn of an observed normal in the patch ([`ObservedView::normal_spread`]).
    pub spread: Real,
    /// Turn of the patch's mean observed normal ([`ObservedView::mean_normal_turn`]).
    pub turn: Real,
    /// Offset along the contact's normal from the mean of the observed points in the patch,
    /// `|n·(p − ō)|` ([`MAX_PATCH_OFFSET`]).
    pub patch_offset: Real,
    /// The bound on `turn`, radians ([`ObservedView::turn_limit`]).
    pub turn_limit: Real,
    /// Turn of the patch's mean observed normal over the finer normals of a view whose
    /// normals were estimated ([`ObservedView::with_estimated_normals`]); `None` for normals
    /// given with the points.
    pub fine_turn: Option<Real>,
}

impl ViewContact {
    /// Within `tolerance` of an observed point ([`ObservedView::tolerance`]).
    pub fn near(&self, tolerance: Real) -> bool {
        self.distance <= tolerance
    }

    /// Within [`MAX_OBSERVED_NORMAL_OFFSET`] of that point along the normal.
    pub fn on_surface(&self) -> bool {
        self.offset <= MAX_OBSERVED_NORMAL_OFFSET
    }

    /// Within [`MAX_PATCH_OFFSET`] of the mean observed point of the patch along the normal.
    pub fn bounded(&self) -> bool {
        self.patch_offset <= MAX_PATCH_OFFSET
    }

    /// No observed normal in the patch turns more than `max_variation` from the contact's.
    pub fn steady(&self, max_variation: Real) -> bool {
        self.spread <= max_variation
    }

    /// The mean observed normal lies within [`ViewContact::turn_limit`] of the contact's,
    /// and so does the mean of the finer normals where there are any.
    pub fn agrees(&self) -> bool {
        self.turn <= self.turn_limit && self.fine_turn.is_none_or(|t| t <= self.turn_limit)
    }

    /// No observed point lies in the patch, so its three measures are NaN and none of
    /// [`ViewContact::bounded`], [`ViewContact::steady`] and [`ViewContact::agrees`] holds.
    pub fn patch_empty(&self) -> bool {
        self.spread.is_nan()
    }

    /// All five tests.
    pub fn holds(&self, tolerance: Real, max_variation: Real) -> bool {
        self.near(tolerance)
            && self.on_surface()
            && self.bounded()
            && self.steady(max_variation)
            && self.agrees()
    }
}

/// A single view's camera and the points it saw (world frame), for the contacts must lie on
/// what was seen.
#[derive(Debug)]
pub struct ObservedView {
    /// The camera centre.
    pub camera: Point3,
    /// The observed points.
    pub points: Vec<Point3>,
    /// Their unit normals, facing the camera.
    pub normals: Vec<Vec3>,
    /// Largest distance from a contact to the nearest observed point, metres.
    pub tolerance: Real,
    /// Most a contact's normal may turn from the mean observed normal of its patch, radians:
    /// [`MAX_OBSERVED_NORMAL_TURN_DEG`], plus [`ESTIMATED_NORMAL_TURN_SLACK_DEG`] for
    /// estimated normals ([`ObservedView::with_estimated_normals`]).
    pub turn_limit: Real,
    /// For estimated normals, a second estimate over [`FINE_NORMAL_NEIGHBOURS`] neighbours
    /// ([`ObservedView::with_estimated_normals`]).
    pub fine_normals: Option<Vec<Vec3>>,
    index: PointIndex,
}

impl ObservedView {
    /// The view of `points` (with `normals`) from `camera`; `None` when the points are empty
    /// or not finite, or the counts differ.
    pub fn new(
        camera: Point3,
        points: Vec<Point3>,
        normals: Vec<Vec3>,
        tolerance: Real,
    ) -> Option<Self> {
        if normals.len() != points.len() {
            return None;
        }
        let index = PointIndex::new(&points)?;
        Some(Self {
            camera,
            points,
            normals,
            tolerance,
            turn_limit: MAX_OBSERVED_NORMAL_TURN_DEG.to_radians(),
            fine_normals: None,
            index,
        })
    }

    /// This view with normals estimated from its points rather than measured: the bound on
    /// the mean normal's turn widens by [`ESTIMATED_NORMAL_TURN_SLACK_DEG`], and the mean
    /// of a second, finer estimate must keep within it too ([`ViewContact::fine_turn`]).
    ///
    /// The finer normals are k-NN PCA over [`FINE_NORMAL_NEIGHBOURS`] neighbours instead of
    /// [`crate::geometry::cloud::DEFAULT_NORMAL_NEIGHBOURS`], oriented as the view's own
    /// ([`pca_normals_like`]). Sixteen neighbours span about 2 mm on a camera's cloud, so
    /// their normals round a rim off: on the soup can seen from 120° at 30° elevation, depth
    /// alone, a contact 2 mm from the far lid's rim had its normal 8.8° from their mean and
    /// 26.6° from the finer normals' mean, and the outside judge put the true mesh's normal
    /// there 70° away (4 of 10 certified grasps failed it). One normal over 10 neighbours is
    /// noisier, but the mean over a pad's patch (10–40 points) averages that out: on the
    /// 885 contacts of the depth-only views' certified grasps that passed the judge (31
    /// views of the real scans, an ellipsoid and a cylinder), it turned at most 15.6°, within
    /// the bound, where the 16-neighbour mean turned at most 15.9°.
    pub fn with_estimated_normals(mut self) -> Self {
        self.turn_limit =
            (MAX_OBSERVED_NORMAL_TURN_DEG + ESTIMATED_NORMAL_TURN_SLACK_DEG).to_radians();
        self.fine_normals = pca_normals_like(
            &self.points,
            &self.index,
            FINE_NORMAL_NEIGHBOURS,
            &self.normals,
        );
        self
    }

    /// Distance from `p` to the nearest observed point, metres.
    pub fn distance(&self, p: &Point3) -> Real {
        self.index.nearest(p).1.sqrt()
    }

    /// The largest angle, radians, between the unit normal `n` and the normals of the observed
    /// points within `radius` of `p`; NaN when no point lies that close. A contact at an edge
    /// or a rim the view's surface rounds off (a silhouette seen at a grazing angle) has
    /// observed normals turning across its patch, though the smooth shadow surface does not.
    pub fn normal_spread(&self, p: &Point3, n: &Vec3, radius: Real) -> Real {
        self.spread_over(&self.index.within(p, radius), n)
    }

    /// The angle, radians, between the unit normal `n` and the mean of the observed normals
    /// within `radius` of `p`; NaN when no point lies that close. Where the shadow's wall
    /// runs on past the outline while the object turns away behind it, the wall's normal
    /// and the observed surface's disagree by about as much as the object's true normal does
    /// ([`MAX_OBSERVED_NORMAL_TURN_DEG`]).
    pub fn mean_normal_turn(&self, p: &Point3, n: &Vec3, radius: Real) -> Real {
        self.mean_turn_over(&self.index.within(p, radius), n)
    }

    /// How far `p` lies along the unit normal `n` from the nearest observed point, metres:
    /// `|n·(p − o)|`. A contact on the front lies in the tangent plane of the points about
    /// it, within their noise; one on a surface the front closes over (a recessed lid under
    /// its rim) lies above the points it covers by the recess's depth, however near they
    /// are ([`MAX_OBSERVED_NORMAL_OFFSET`]).
    pub fn normal_offset(&self, p: &Point3, n: &Vec3) -> Real {
        self.offset_from(self.index.nearest(p).0, p, n)
    }

    /// The four measures of a contact at `p` with unit normal `n` over a patch of `radius`,
    /// from one nearest-point and one radius query.
    pub fn measure(&self, p: &Point3, n: &Vec3, radius: Real) -> ViewContact {
        let (nearest, d2) = self.index.nearest(p);
        let near = self.index.within(p, radius);
        ViewContact {
            distance: d2.sqrt(),
            offset: self.offset_from(nearest, p, n),
            spread: self.spread_over(&near, n),
            turn: self.mean_turn_over(&near, n),
            patch_offset: super::mean_offset(near.iter().map(|&i| self.points[i]), p, n),
            turn_limit: self.turn_limit,
            fine_turn: self
                .fine_normals
                .as_ref()
                .map(|fine| super::mean_normal_turn(near.iter().map(|&i| fine[i]), n)),
        }
    }

    /// [`ObservedView::normal_spread`] over the observed points `near`.
    fn spread_over(&self, near: &[usize], n: &Vec3) -> Real {
        if near.is_empty() {
            return Real::NAN;
        }
        near.iter()
            .map(|&i| self.normals[i].dot(n).clamp(-1.0, 1.0).acos())
            .fold(0.0, Real::max)
    }

    /// [`ObservedView::mean_normal_turn`] over the observed points `near`.
    fn mean_turn_over(&self, near: &[usize], n: &Vec3) -> Real {
        super::mean_normal_turn(near.iter().map(|&i| self.normals[i]), n)
    }

    /// [`ObservedView::normal_offset`] from the observed point `nearest`.
    fn offset_from(&self, nearest: usize, p: &Point3, n: &Vec3) -> Real {
        n.dot(&(p - self.points[nearest])).abs()
    }

    /// True when `p` is within [`ObservedView::tolerance`] of an observed point.
    pub fn sees(&self, p: &Point3) -> bool {
        self.distance(p) <= self.tolerance
    }
}

/// Moves `o + z d` along `d` onto `f = 0` (module docs, step 3); keeps `z` when Newton's
/// method does not converge within `max_shift`.
fn onto_surface(s: &CloudSurface, eye: &Point3, d: &Vec3, z0: Real, max_shift: Real) -> Real {
    let mut z = z0;
    for _ in 0..6 {
        let Some(v) = s.implicit(&(eye + d * z)) else {
            return z0;
        };
        let slope = v.gradient.dot(d);
        if slope.is_nan() || slope.abs() <= 1e-9 {
            return z0;
        }
        let step = v.value / slope;
        z -= step;
        if !(z.is_finite() && (z - z0).abs() <= max_shift) {
            return z0;
        }
        if step.abs() * d.norm() < 1e-6 {
            return z;
        }
    }
    z0
}

/// A silhouette corner moved to the closest point of `f = 0` by steps
/// `x ← x − f ∇f/|∇f|²` (module docs, step 3); `None` when that is farther than `max_shift`
/// or the steps do not converge.
fn onto_silhouette(s: &CloudSurface, x0: &Point3, max_shift: Real) -> Option<Point3> {
    let mut x = *x0;
    for _ in 0..6 {
        let v = s.implicit(&x)?;
        let g2 = v.gradient.norm_squared();
        if g2.is_nan() || g2 <= 1e-12 {
            return None;
        }
        let step = v.gradient * (v.value / g2);
        x -= step;
        let moved = (x - x0).norm();
        if moved.is_nan() || moved > max_shift {
            return None;
        }
        if step.norm() < 1e-6 {
            return Some(x);
        }
    }
    None
}

/// Rounds in which [`smooth_outline`] halves the move of a vertex that folds a face before
/// it puts the vertex back.
const UNFOLD_ROUNDS: usize = 6;

/// Passes of the outline's moving average ([`smooth_outline`]).
const OUTLINE_PASSES: usize = 10;

/// Step 6 of the module docs: smooths the outline of the front, the vertices with one edge
/// of `edges` (the front's boundary edges, each once, in its winding) in and one out, and
/// unfolds what that folds among `faces` (indices into `vertices`).
fn smooth_outline(
    vertices: &mut [Point3],
    edges: &[(u32, u32)],
    faces: &[[u32; 3]],
    surface: Option<&CloudSurface>,
    max_shift: Real,
) {
    let n = vertices.len();
    let (mut next, mut prev) = (vec![u32::MAX; n], vec![u32::MAX; n]);
    let (mut outs, mut ins) = (vec![0u8; n], vec![0u8; n]);
    for &(a, b) in edges {
        next[a as usize] = b;
        prev[b as usize] = a;
        outs[a as usize] = outs[a as usize].saturating_add(1);
        ins[b as usize] = ins[b as usize].saturating_add(1);
    }
    let chain: Vec<usize> = (0..n).filter(|&v| outs[v] == 1 && ins[v] == 1).collect();
    if chain.is_empty() {
        return;
    }
    let original = vertices.to_vec();
    for _ in 0..OUTLINE_PASSES {
        let moved: Vec<Point3> = chain
            .iter()
            .map(|&v| {
                let (p, q) = (vertices[prev[v] as usize], vertices[next[v] as usize]);
                Point3::from((p.coords + 2.0 * vertices[v].coords + q.coords) / 4.0)
            })
            .collect();
        for (&v, p) in chain.iter().zip(moved) {
            vertices[v] = p;
        }
    }
    if let Some(s) = surface {
        for &v in &chain {
            if let Some(p) = onto_silhouette(s, &vertices[v], max_shift) {
                vertices[v] = p;
            }
        }
    }
    let mut in_chain = vec![false; n];
    for &v in &chain {
        in_chain[v] = true;
    }
    let touched: Vec<&[u32; 3]> = faces
        .iter()
        .filter(|f| f.iter().any(|&i| in_chain[i as usize]))
        .collect();
    let normal = |pos: &[Point3], f: &[u32; 3]| {
        let [a, b, c] = f.map(|i| pos[i as usize]);
        (b - a).cross(&(c - a))
    };
    let min_cos = 80f64.to_radians().cos();
    // A folded face's moved vertices go halfway back, and all the way after
    // [`UNFOLD_ROUNDS`] rounds; moving a vertex back can fold a face of a neighbour that
    // stays moved, so each round tests every face again. Each round moves at least one
    // vertex back and a vertex reaches its original place in finitely many, so this ends.
    let mut round = 0;
    loop {
        let mut folded = false;
        for f in &touched {
            let (before, after) = (normal(&original, f), normal(vertices, f));
            if after.dot(&before) > min_cos * after.norm() * before.norm() {
                continue;
            }
            for &i in f.iter() {
                let i = i as usize;
                if vertices[i] != original[i] {
                    vertices[i] = if round < UNFOLD_ROUNDS {
                        Point3::from((vertices[i].coords + original[i].coords) / 2.0)
                    } else {
                        original[i]
                    };
                    folded = true;
                }
            }
        }
        if !folded {
            break;
        }
        round += 1;
    }
}

/// Nearest depth per pixel, `+∞` where empty.
struct DepthImage {
    w: usize,
    h: usize,
    depth: Vec<Real>,
}

impl DepthImage {
    fn new(w: usize, h: usize) -> Self {
        Self {
            w,
            h,
            depth: vec![Real::INFINITY; w * h],
        }
    }

    fn at(&self, i: usize, j: usize) -> Real {
        self.depth[j * self.w + i]
    }

    fn at_mut(&mut self, i: usize, j: usize) -> &mut Real {
        &mut self.depth[j * self.w + i]
    }

    /// `+∞` outside the image.
    fn get(&self, i: usize, j: usize) -> Real {
        if i < self.w && j < self.h {
            self.at(i, j)
        } else {
            Real::INFINITY
        }
    }

    /// The occupied pixels within the `(2r+1)²` window of `(i, j)`: their count and mean depth.
    fn window(&self, i: usize, j: usize, r: usize) -> (usize, Real) {
        let (mut n, mut sum) = (0usize, 0.0);
        for y in j.saturating_sub(r)..=(j + r).min(self.h - 1) {
            for x in i.saturating_sub(r)..=(i + r).min(self.w - 1) {
                let d = self.at(x, y);
                if d.is_finite() {
                    n += 1;
                    sum += d;
                }
            }
        }
        (n, if n > 0 { sum / n as Real } else { Real::NAN })
    }

    /// Closing of radius `r` (module docs, step 2).
    fn close(&mut self, r: usize) {
        if r == 0 {
            return;
        }
        let (w, h) = (self.w, self.h);
        let dilated: Vec<bool> = (0..w * h)
            .map(|k| self.window(k % w, k / w, r).0 > 0)
            .collect();
        let inside = |x: usize, y: usize| x < w && y < h && dilated[y * w + x];
        let mut filled = self.depth.clone();
        for j in 0..h {
            for i in 0..w {
                if self.at(i, j).is_finite() || !dilated[j * w + i] {
                    continue;
                }
                let eroded = (j.saturating_sub(r)..=j + r)
                    .all(|y| (i.saturating_sub(r)..=i + r).all(|x| inside(x, y)))
                    && i >= r
                    && j >= r;
                if eroded {
                    filled[j * w + i] = self.window(i, j, r).1;
                }
            }
        }
        self.depth = filled;
    }

    /// Empties pixels with no occupied 8-neighbour.
    fn drop_isolated(&mut self) {
        let lone: Vec<usize> = (0..self.w * self.h)
            .filter(|&k| self.depth[k].is_finite() && self.window(k % self.w, k / self.w, 1).0 == 1)
            .collect();
        for k in lone {
            self.depth[k] = Real::INFINITY;
        }
    }

    /// Fills one empty pixel of every 2 × 2 block whose occupied pixels touch only at a
    /// corner, until there is none.
    fn fix_bow_ties(&mut self) {
        loop {
            let mut changed = false;
            for j in 0..self.h.saturating_sub(1) {
                for i in 0..self.w.saturating_sub(1) {
                    let d = [
                        self.at(i, j),
                        self.at(i + 1, j),
                        self.at(i, j + 1),
                        self.at(i + 1, j + 1),
                    ];
                    let occ = d.map(Real::is_finite);
                    let fill = match occ {
                        [true, false, false, true] => Some((i + 1, j, 0.5 * (d[0] + d[3]))),
                        [false, true, true, false] => Some((i, j, 0.5 * (d[1] + d[2]))),
                        _ => None,
                    };
                    if let Some((x, y, z)) = fill {
                        *self.at_mut(x, y) = z;
                        changed = true;
                    }
                }
            }
            if !changed {
                break;
            }
        }
    }
}
