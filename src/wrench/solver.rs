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
///
/// # Example
/// Both backends on three contacts on one side of a cylinder, which cannot balance: the same
/// J > 0 to the solvers' tolerance.
/// ```
/// use dexgrasp::math::{Point3, Vec3};
/// use dexgrasp::wrench::dense::DenseWrenchQp;
/// use dexgrasp::wrench::qp::WrenchQp;
/// use dexgrasp::wrench::{Contact, WrenchConfig, WrenchSolver};
///
/// let contacts: Vec<Contact> = [0.0_f64, 30.0, 60.0]
///     .iter()
///     .map(|d| {
///         let n = Vec3::new(d.to_radians().cos(), d.to_radians().sin(), 0.0);
///         Contact { point: Point3::from(n * 0.03), normal: n }
///     })
///     .collect();
/// let config = WrenchConfig::refinement(0.03);
/// let mut solvers: [Box<dyn WrenchSolver>; 2] = [
///     Box::new(WrenchQp::new(3, config)?),
///     Box::new(DenseWrenchQp::new(3, config)?),
/// ];
/// let j: Vec<f64> = solvers
///     .iter_mut()
///     .map(|s| s.solve(&contacts, &Point3::origin()).map(|sol| sol.j))
///     .collect::<Result<_, _>>()?;
/// assert!(j[0] > 1.0 && (j[0] - j[1]).abs() < 1e-6 * j[0]);
///
/// // A larger f_min scales every force, so J grows with its square.
/// let qp = &mut solvers[1];
/// qp.set_config(WrenchConfig { f_min: 2.0, ..config })?;
/// let j2 = qp.solve(&contacts, &Point3::origin())?.j;
/// assert!((j2 - 4.0 * j[1]).abs() < 1e-6 * j2);
/// assert_eq!(qp.contact_count(), 3);
/// # Ok::<(), dexgrasp::wrench::WrenchError>(())
/// ```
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
