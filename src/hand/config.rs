//! The hand configuration q ∈ R^(6+n): wrist pose plus joint values (R²² for Allegro).
//!
//! # Parametrisation
//! The wrist pose of the root link is stored as a position `p` and a unit quaternion `R` (no
//! Euler angles, so no gimbal lock). Optimisers and Jacobians work in the 6+n-dimensional
//! *tangent* space: an increment δ = (δp, δω, δθ) acts by the retraction
//!
//! ```text
//!   p' = p + δp,   R' = exp([δω]×) · R,   θ' = θ + δθ,
//! ```
//!
//! i.e. δω is a rotation vector in the **world** frame applied on the left. The chart is
//! singularity-free for |δω| < π, and every Jacobian of [`super::kinematics`] is the
//! derivative with respect to δ at δ = 0, column order `[δp (3), δω (3), δθ (n)]`.

use super::model::HandModel;
use super::HandError;
use crate::math::{Iso3, Real, UnitQuat, Vec3};
use nalgebra::Translation3;

/// A hand configuration: wrist pose (root link in the world) and actuated joint values.
#[derive(Clone, Debug, PartialEq)]
pub struct HandConfig {
    /// Pose of the root link in the world frame.
    pub wrist: Iso3,
    /// Joint values in the model's joint order.
    pub joints: Vec<Real>,
}

impl HandConfig {
    /// A configuration with the given wrist pose and the model's neutral joints.
    pub fn neutral(model: &HandModel, wrist: Iso3) -> Self {
        Self {
            wrist,
            joints: model.neutral_joints(),
        }
    }

    /// Checks that the joint count fits `model` and every value is finite.
    pub fn check(&self, model: &HandModel) -> Result<(), HandError> {
        if self.joints.len() != model.joints.len() {
            return Err(HandError::Config(format!(
                "{} joint values for a hand with {} joints",
                self.joints.len(),
                model.joints.len()
            )));
        }
        let w = &self.wrist;
        if !(w
            .translation
            .vector
            .iter()
            .chain(w.rotation.coords.iter())
            .all(|x| x.is_finite()))
        {
            return Err(HandError::Config("the wrist pose is not finite".into()));
        }
        if let Some((j, v)) = self.joints.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(HandError::Config(format!(
                "joint {} = {v} is not finite",
                model.joints[j].name
            )));
        }
        Ok(())
    }

    /// The retraction q ⊕ δ (see the module docs).
    ///
    /// # Panics
    /// When `delta.len()` is not 6 + n: a programming error, not bad data.
    pub fn retract(&self, delta: &[Real]) -> Self {
        assert_eq!(
            delta.len(),
            6 + self.joints.len(),
            "increment has the wrong dimension"
        );
        let dp = Vec3::new(delta[0], delta[1], delta[2]);
        let dw = Vec3::new(delta[3], delta[4], delta[5]);
        let rotation = UnitQuat::from_scaled_axis(dw) * self.wrist.rotation;
        let translation = Translation3::from(self.wrist.translation.vector + dp);
        let joints = self
            .joints
            .iter()
            .zip(&delta[6..])
            .map(|(q, d)| q + d)
            .collect();
        Self {
            wrist: Iso3::from_parts(translation, rotation),
            joints,
        }
    }

    /// The increment δ with `base ⊕ δ = self` (the inverse of [`Self::retract`]).
    pub fn local_difference(&self, base: &Self) -> Vec<Real> {
        let dp = self.wrist.translation.vector - base.wrist.translation.vector;
        let dw = (self.wrist.rotation * base.wrist.rotation.inverse()).scaled_axis();
        let mut d = vec![dp.x, dp.y, dp.z, dw.x, dw.y, dw.z];
        d.extend(self.joints.iter().zip(&base.joints).map(|(a, b)| a - b));
        d
    }

    /// The largest violation of the model's joint limits (0 when all hold), and its joint.
    pub fn limit_violation(&self, model: &HandModel) -> (Real, Option<usize>) {
        let mut worst = (0.0, None);
        for (j, (v, jt)) in self.joints.iter().zip(&model.joints).enumerate() {
            let over = (jt.lower - v).max(v - jt.upper);
            if over > worst.0 {
                worst = (over, Some(j));
            }
        }
        worst
    }

    /// Clamps every joint into its limits.
    pub fn clamp_to_limits(&mut self, model: &HandModel) {
        for (v, jt) in self.joints.iter_mut().zip(&model.joints) {
            *v = v.clamp(jt.lower, jt.upper);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn retract_and_difference_are_inverse() {
        let model = HandModel::allegro_right();
        let base = HandConfig::neutral(
            &model,
            Iso3::new(Vec3::new(0.1, -0.2, 0.3), Vec3::new(0.4, -1.0, 2.0)),
        );
        let delta: Vec<Real> = (0..model.dof()).map(|i| 0.01 * (i as Real - 7.0)).collect();
        let moved = base.retract(&delta);
        let back = moved.local_difference(&base);
        for (a, b) in delta.iter().zip(&back) {
            assert!((a - b).abs() < 1e-12, "{a} vs {b}");
        }
    }

    #[test]
    fn limit_violation_names_the_joint() {
        let model = HandModel::allegro_right();
        let mut q = HandConfig::neutral(&model, Iso3::identity());
        assert_eq!(q.limit_violation(&model).0, 0.0);
        let j = model.joint_index("joint_12").unwrap();
        q.joints[j] = 0.0; // below the thumb's lower limit 0.263
        let (v, which) = q.limit_violation(&model);
        assert!((v - 0.263).abs() < 1e-12);
        assert_eq!(which, Some(j));
        q.clamp_to_limits(&model);
        assert_eq!(q.limit_violation(&model).0, 0.0);
    }
}
