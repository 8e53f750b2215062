//! Forward kinematics of every link, fingertip centres K_i(q), and analytic Jacobians.
//!
//! # Math
//! Link k's world pose is `T_k = T_parent(k) · O_k · M_k(θ)`, with `O_k` the URDF joint origin
//! and `M_k` the joint motion (rotation about, or translation along, the unit axis `a_k` of
//! the child frame). The root's pose is the wrist pose of q.
//!
//! For a point `x` fixed to link k, the Jacobian with respect to the increment
//! δ = (δp, δω, δθ) of [`super::config`] is
//!
//! ```text
//!   ∂x/∂δp = I,   ∂x/∂δω = −[x − p]×,   ∂x/∂δθ_j = â_j × (x − o_j)   (revolute)
//!                                        ∂x/∂δθ_j = â_j               (prismatic)
//! ```
//!
//! for every joint j on the chain from the root to link k, where `p` is the wrist position,
//! `â_j` the joint's world axis and `o_j` its world origin. Columns of joints not on the chain
//! are zero. The angular velocity Jacobian has columns `I` for δω and `â_j` for revolute joints.

use super::config::HandConfig;
use super::model::{HandModel, JointKind};
use crate::math::{skew, Iso3, Point3, UnitQuat, Vec3};
use nalgebra::{Matrix3xX, Translation3};

/// World poses of every link for one configuration.
#[derive(Clone, Debug)]
pub struct Kinematics {
    /// World pose of each link, indexed like `HandModel::links`.
    pub link_poses: Vec<Iso3>,
    /// Wrist position `p` (the root link origin).
    wrist_position: Point3,
}

impl Kinematics {
    /// Forward kinematics of `config`. The joint count must match the model (see
    /// [`HandConfig::check`]).
    ///
    /// # Example
    /// The built-in Allegro hand at q = 0 with the wrist at the origin: the middle finger
    /// points straight up the palm's z axis, its tip centre 231.2 mm from the wrist.
    /// ```
    /// use dexgrasp::hand::{HandConfig, HandModel, Kinematics};
    /// use dexgrasp::math::{Iso3, Point3, Vec3};
    ///
    /// let model = HandModel::allegro_right();
    /// assert_eq!(model.dof(), 22); // wrist δp, δω and 16 joints
    /// let q = HandConfig { wrist: Iso3::identity(), joints: vec![0.0; 16] };
    /// let kin = Kinematics::new(&model, &q);
    /// assert_eq!(kin.link_poses.len(), model.links.len());
    /// let middle = kin.fingertip_center(&model, model.planner_fingers[2]);
    /// assert!((middle - Point3::new(0.0, 0.0, 0.2312)).norm() < 1e-9);
    ///
    /// // Moving the wrist moves every tip with it.
    /// let moved = HandConfig { wrist: Iso3::translation(0.1, 0.0, 0.0), ..q };
    /// let kin = Kinematics::new(&model, &moved);
    /// let tip = kin.fingertip_center(&model, model.planner_fingers[2]);
    /// assert!((tip - (middle + Vec3::new(0.1, 0.0, 0.0))).norm() < 1e-12);
    /// ```
    pub fn new(model: &HandModel, config: &HandConfig) -> Self {
        let mut k = Self {
            link_poses: Vec::with_capacity(model.links.len()),
            wrist_position: Point3::origin(),
        };
        k.update(model, config);
        k
    }

    /// Recomputes the poses in place (no allocation after the first call).
    pub fn update(&mut self, model: &HandModel, config: &HandConfig) {
        self.link_poses.clear();
        self.wrist_position = Point3::from(config.wrist.translation.vector);
        for link in &model.links {
            let parent = match link.parent {
                Some(p) => self.link_poses[p],
                None => {
                    self.link_poses.push(config.wrist);
                    continue;
                }
            };
            let motion = match link.joint {
                JointKind::Fixed => Iso3::identity(),
                JointKind::Revolute { axis, index } => Iso3::from_parts(
                    Translation3::identity(),
                    UnitQuat::from_scaled_axis(axis * config.joints[index]),
                ),
                JointKind::Prismatic { axis, index } => Iso3::from_parts(
                    Translation3::from(axis * config.joints[index]),
                    UnitQuat::identity(),
                ),
            };
            self.link_poses.push(parent * link.origin * motion);
        }
    }

    /// World pose of link `link`.
    #[inline]
    pub fn link_pose(&self, link: usize) -> &Iso3 {
        &self.link_poses[link]
    }

    /// K_i(q): the world centre of fingertip `tip` (an index into `HandModel::fingertips`).
    pub fn fingertip_center(&self, model: &HandModel, tip: usize) -> Point3 {
        let t = &model.fingertips[tip];
        self.link_poses[t.link] * t.offset
    }

    /// The planner fingers' tip centres, in contact order (thumb, index, middle for Allegro).
    pub fn planner_tip_centers(&self, model: &HandModel) -> Vec<Point3> {
        model
            .planner_fingers
            .iter()
            .map(|&t| self.fingertip_center(model, t))
            .collect()
    }

    /// ∂x/∂δ (3 × (6+n)) for the world point `x` moving rigidly with link `link`.
    pub fn point_jacobian(&self, model: &HandModel, link: usize, x: &Point3) -> Matrix3xX<f64> {
        let mut jac = Matrix3xX::zeros(model.dof());
        self.point_jacobian_into(model, link, x, &mut jac);
        jac
    }

    /// [`Self::point_jacobian`] into a caller-owned 3 × (6+n) matrix (overwritten).
    pub fn point_jacobian_into(
        &self,
        model: &HandModel,
        link: usize,
        x: &Point3,
        jac: &mut Matrix3xX<f64>,
    ) {
        jac.fill(0.0);
        jac.fixed_view_mut::<3, 3>(0, 0).fill_with_identity();
        jac.fixed_view_mut::<3, 3>(0, 3)
            .copy_from(&(-skew(&(x - self.wrist_position))));
        let mut k = link;
        while let Some(parent) = model.links[k].parent {
            let pose = &self.link_poses[k];
            match model.links[k].joint {
                JointKind::Fixed => {}
                JointKind::Revolute { axis, index } => {
                    let a = pose.rotation * axis;
                    let o = Point3::from(pose.translation.vector);
                    jac.set_column(6 + index, &a.cross(&(x - o)));
                }
                JointKind::Prismatic { axis, index } => {
                    jac.set_column(6 + index, &(pose.rotation * axis));
                }
            }
            k = parent;
        }
    }

    /// ∂ω/∂δ (3 × (6+n)): the angular-velocity Jacobian of link `link`.
    pub fn angular_jacobian(&self, model: &HandModel, link: usize) -> Matrix3xX<f64> {
        let mut jac = Matrix3xX::zeros(model.dof());
        jac.fixed_view_mut::<3, 3>(0, 3).fill_with_identity();
        let mut k = link;
        while let Some(parent) = model.links[k].parent {
            if let JointKind::Revolute { axis, index } = model.links[k].joint {
                let a: Vec3 = self.link_poses[k].rotation * axis;
                jac.set_column(6 + index, &a);
            }
            k = parent;
        }
        jac
    }
}
