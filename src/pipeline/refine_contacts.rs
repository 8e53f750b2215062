//! `infer --contacts`: refine given finger placements into certified grasps (paper §3.4).
//!
//! For each placement (thumb, index, middle, body frame): project onto the surface, IK, the
//! bilevel step of Eq. (6) (unless disabled), then [`certify`] from the final configuration
//! alone. Certified or not, every attempt is reported with its timing and, when it failed, the
//! constraints that failed; only finite results are written to the grasps file.

use crate::grasp::certify::{certify, CertifyConfig, Check, CheckCounts};
use crate::grasp::json::{write_grasps_file, GraspRecord, GraspsFile};
use crate::grasp::Scene;
use crate::math::{Iso3, Point3, Real};
use crate::optimisation::{refine, RefineConfig};
use std::path::PathBuf;
use std::time::Instant;

/// What to refine and where to write it.
#[derive(Clone, Debug)]
pub struct RefineContactsConfig {
    /// Placements in the object's body frame, each in contact order (thumb, index, middle).
    pub placements: Vec<Vec<Point3>>,
    /// Body frame → world (a rest pose on the table, or a given object pose).
    pub body_to_world: Iso3,
    /// Run the bilevel step (false: the paper's "CVAE + kinematics" ablation).
    pub bilevel: bool,
    /// Optimiser settings.
    pub refine: RefineConfig,
    /// Output `grasps.json`.
    pub out: PathBuf,
}

/// One placement's outcome.
#[derive(Clone, Debug)]
pub struct Attempt {
    /// Placement index in the input.
    pub index: usize,
    /// True when the final configuration certified.
    pub certified: bool,
    /// Why it did not certify (or why refinement failed).
    pub failures: Vec<String>,
    /// The constraints its final configuration failed, each once, in [`Check::ALL`] order.
    pub failed_checks: Vec<Check>,
    /// IK time, seconds.
    pub ik_seconds: Real,
    /// IK solver runs over all wrist seeds.
    pub ik_solves: usize,
    /// IK residual evaluations over all wrist seeds.
    pub ik_evaluations: usize,
    /// Bilevel solver runs (0 when skipped).
    pub bilevel_solves: usize,
    /// Bilevel residual evaluations (0 when skipped).
    pub bilevel_evaluations: usize,
    /// Bilevel time, seconds (0 when skipped).
    pub bilevel_seconds: Real,
    /// Certification time, seconds.
    pub certify_seconds: Real,
    /// Total time, seconds.
    pub seconds: Real,
}

/// The summary of a run.
#[derive(Clone, Debug)]
pub struct RefineContactsReport {
    /// Every attempt, in input order.
    pub attempts: Vec<Attempt>,
    /// The grasps written to the file (finite results, certified or not), in input order.
    pub records: Vec<GraspRecord>,
    /// How many certified final configurations failed each check.
    pub rejections: CheckCounts,
}

impl RefineContactsReport {
    /// Number of certified grasps.
    pub fn certified(&self) -> usize {
        self.attempts.iter().filter(|a| a.certified).count()
    }
}

/// Refines every placement, certifies it, and writes the grasps file atomically.
/// `progress` is called after each placement with (done, total).
pub fn run(
    scene: &Scene,
    config: &RefineContactsConfig,
    mut progress: impl FnMut(usize, usize),
) -> crate::Result<RefineContactsReport> {
    let cert_cfg = CertifyConfig::for_scene(scene).with_options(&config.refine.certificate);
    let mut attempts = Vec::with_capacity(config.placements.len());
    let mut records = Vec::new();
    let mut counts = CheckCounts::default();
    for (index, placement) in config.placements.iter().enumerate() {
        let start = Instant::now();
        let world: Vec<Point3> = placement.iter().map(|p| config.body_to_world * p).collect();
        let mut attempt = Attempt {
            index,
            certified: false,
            failures: Vec::new(),
            failed_checks: Vec::new(),
            ik_seconds: 0.0,
            ik_solves: 0,
            ik_evaluations: 0,
            bilevel_solves: 0,
            bilevel_evaluations: 0,
            bilevel_seconds: 0.0,
            certify_seconds: 0.0,
            seconds: 0.0,
        };
        match refine(scene, &world, &config.refine, config.bilevel) {
            Ok(outcome) => {
                attempt.ik_seconds = outcome.ik.seconds();
                attempt.ik_solves = outcome.ik.solves();
                attempt.ik_evaluations = outcome.ik.evaluations();
                if let Some(b) = &outcome.bilevel {
                    attempt.bilevel_seconds = b.stats.seconds;
                    attempt.bilevel_solves = b.stats.solves;
                    attempt.bilevel_evaluations = b.stats.evaluations;
                }
                let q = outcome.config().clone();
                let t = Instant::now();
                // A placement that cannot be certified fails alone; the others go on.
                let cert = match certify(scene, &q, &cert_cfg) {
                    Ok(cert) => cert,
                    Err(e) => {
                        attempt.certify_seconds = t.elapsed().as_secs_f64();
                        attempt.failures.push(format!("certification failed: {e}"));
                        attempt.seconds = start.elapsed().as_secs_f64();
                        attempts.push(attempt);
                        progress(index + 1, config.placements.len());
                        continue;
                    }
                };
                attempt.certify_seconds = t.elapsed().as_secs_f64();
                attempt.certified = cert.certified;
                attempt.failures = cert.failures.iter().map(|f| f.to_string()).collect();
                attempt.failed_checks = Check::ALL.into_iter().filter(|c| cert.fails(*c)).collect();
                counts.add(&cert);
                attempt.seconds = start.elapsed().as_secs_f64();
                let record = GraspRecord::from_certificate(scene, &q, &cert, attempt.seconds);
                // JSON has no NaN: a grasp whose QP could not even be set up is reported only.
                if cert.forces.iter().all(|f| f.iter().all(|x| x.is_finite())) {
                    records.push(record);
                }
            }
            Err(e) => {
                attempt.failures.push(format!("refinement failed: {e}"));
                attempt.seconds = start.elapsed().as_secs_f64();
            }
        }
        attempts.push(attempt);
        progress(index + 1, config.placements.len());
    }
    let mut file = GraspsFile::new(scene, cert_cfg.wrench.mu, records);
    file.grip_force = Some(cert_cfg.grip_force);
    write_grasps_file(scene, &config.out, file.clone())?;
    Ok(RefineContactsReport {
        attempts,
        records: file.grasps,
        rejections: counts,
    })
}
