//! The one interface of the two solvers of Eq. (5): clarabel ([`WrenchQp`], the reference,
//! used by the certificate) and the dense interior-point method ([`DenseWrenchQp`], about 3×
//! faster, for the optimiser's inner loop). Both return the same [`WrenchSolution`].
//!
//! [`WrenchQp`]: crate::wrench::qp::WrenchQp
//! [`DenseWrenchQp`]: crate::wrench::dense::DenseWrenchQp

use crate::math::{Point3, Vec3};
use crate::wrench::qp::WrenchSolution;
use crate::wrench::{Contact, WrenchConfig, WrenchError};

/// A reusable solver of Eq. (5), built once for a contact count and a [`WrenchConfig`], then
/// solved for new contacts. Object-safe, so `&mut dyn WrenchSolver` takes either backend.
pub trait WrenchSolver {
    /// The configuration in use.
    fn config(&self) -> &WrenchConfig;

    /// The number of contacts this solver takes.
    fn contact_count(&self) -> usize;

    /// Replaces the configuration from the next solve on; the contact count and the solver
    /// settings stay. An invalid `config` is an error and leaves the solver unchanged. A new
    /// friction model changes the problem's rows, so the solver is rebuilt for it (clarabel is
    /// re-equilibrated on its reference grasp); a new μ, f_min or L alone keeps the workspace.
    fn set_config(&mut self, config: WrenchConfig) -> Result<(), WrenchError>;

    /// Solves Eq. (5) for `contacts` about the centre of mass `com`; pyramids take each
    /// reference axis from [`crate::wrench::cone::reference_axis`].
    fn solve(&mut self, contacts: &[Contact], com: &Point3) -> Result<WrenchSolution, WrenchError>;

    /// [`WrenchSolver::solve`] with a given reference axis per contact (pyramids; ignored by
    /// the circular cone). Keeps a pyramid's orientation fixed across an optimiser's
    /// iterations.
    fn solve_with_axes(
        &mut self,
        contacts: &[Contact],
        com: &Point3,
        axes: &[Vec3],
    ) -> Result<WrenchSolution, WrenchError>;
}
