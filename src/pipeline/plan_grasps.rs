//! `infer --model`: N diverse certified grasps from proposed finger placements (paper Fig. 2).
//!
//! A [`PlacementProposer`] (the CVAE decoder D(P | Ô, z) with z ~ N(0, I), or any other source)
//! draws placements in batches. Each placement is projected onto the surface, solved by IK,
//! refined by the bilevel step of Eq. (6) and certified from its final configuration alone; a
//! placement whose IK does not satisfy its constraints is rejected before the bilevel step
//! (the paper's reject-and-resample loop). Certified grasps whose placement lies within
//! [`PlanConfig::min_separation`] of an accepted one are kept aside as spares and only used when
//! the budget ends before N distinct grasps were found.
//!
//! For every accepted grasp the report gives its repeats, counted since the previous accepted
//! grasp: latent samples drawn, IK solves and bilevel solves (the paper's medians are 2 each).

use crate::grasp::certify::{certify, CertifyConfig};
use crate::grasp::json::GraspRecord;
use crate::grasp::Scene;
use crate::math::{Point3, Real};
use crate::optimisation::{project_placement, solve_bilevel, solve_ik, RefineConfig};
use std::time::Instant;

/// A source of finger placements (world frame, order thumb, index, middle).
pub trait PlacementProposer {
    /// `count` placements for batch seed `seed`; the same seed gives the same placements.
    fn propose(&mut self, count: usize, seed: u64) -> crate::Result<Vec<[Point3; 3]>>;
}

/// How many grasps to find, with what effort.
#[derive(Clone, Debug)]
pub struct PlanConfig {
    /// N: certified grasps wanted.
    pub grasps: usize,
    /// Placements drawn per proposer call.
    pub batch: usize,
    /// Stop after this many seconds even with fewer than N grasps.
    pub budget_seconds: Real,
    /// Stop after this many placements even with fewer than N grasps.
    pub max_samples: usize,
    /// Seed of the whole run; batch `b` uses a seed derived from it and `b`.
    pub seed: u64,
    /// Run the bilevel step (false: the paper's "CVAE + kinematics" ablation).
    pub bilevel: bool,
    /// Two grasps are distinct when the RMS distance between their contact points (same
    /// finger) exceeds this, metres.
    pub min_separation: Real,
    /// Optimiser settings.
    pub refine: RefineConfig,
}

impl Default for PlanConfig {
    fn default() -> Self {
        Self {
            grasps: 10,
            batch: 16,
            budget_seconds: 60.0,
            max_samples: 2000,
            seed: 0,
            bilevel: true,
            min_separation: 0.01,
            refine: RefineConfig::default(),
        }
    }
}

/// One accepted grasp.
#[derive(Clone, Debug)]
pub struct PlannedGrasp {
    /// The grasp as written to `grasps.json` (certified).
    pub record: GraspRecord,
    /// Latent samples drawn since the previous accepted grasp, this one included.
    pub z_samples: usize,
    /// IK solves since the previous accepted grasp.
    pub ik_solves: usize,
    /// Bilevel solves since the previous accepted grasp.
    pub bilevel_solves: usize,
    /// Wall time since the previous accepted grasp, seconds.
    pub seconds: Real,
    /// Used only to fill up: within `min_separation` of an earlier grasp.
    pub spare: bool,
}

/// Why a placement was rejected, counted over the run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Rejections {
    /// Projection or IK returned an error (e.g. a non-finite proposal).
    pub errors: usize,
    /// IK ended with a violated band, clearance or limit.
    pub ik: usize,
    /// Certification failed after the last step.
    pub certify: usize,
    /// Certified, but too close to an accepted grasp.
    pub duplicate: usize,
}

/// The outcome of a run.
#[derive(Clone, Debug)]
pub struct PlanReport {
    /// Accepted grasps, in the order found (distinct first, then spares used to fill up).
    pub grasps: Vec<PlannedGrasp>,
    /// Placements drawn in all.
    pub z_samples: usize,
    /// Certified grasps found in all (duplicates included).
    pub certified: usize,
    /// Rejection counts.
    pub rejections: Rejections,
    /// Wall time of the run, seconds.
    pub seconds: Real,
    /// True when the time or sample budget ended the run before N grasps.
    pub budget_exhausted: bool,
}

/// Seed of batch `b` of a run with seed `seed` (SplitMix64 of the pair, so batches differ).
fn batch_seed(seed: u64, b: u64) -> u64 {
    let mut z = seed
        .wrapping_add(0x9e37_79b9_7f4a_7c15)
        .wrapping_add(b.wrapping_mul(0xbf58_476d_1ce4_e5b9));
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// RMS over fingers of the distance between two grasps' contact points.
fn placement_distance(a: &GraspRecord, b: &GraspRecord) -> Real {
    let n = a.contacts.len().min(b.contacts.len()).max(1);
    let sum: Real = a
        .contacts
        .iter()
        .zip(&b.contacts)
        .map(|(x, y)| {
            (0..3)
                .map(|k| (x.point[k] - y.point[k]).powi(2))
                .sum::<Real>()
        })
        .sum();
    (sum / n as Real).sqrt()
}

/// Draws, refines and certifies placements until `config.grasps` distinct certified grasps or
/// the budget. `progress` gets (accepted, samples drawn) after every placement.
pub fn plan(
    scene: &Scene,
    proposer: &mut dyn PlacementProposer,
    config: &PlanConfig,
    mut progress: impl FnMut(usize, usize),
) -> crate::Result<PlanReport> {
    config.refine.validate()?;
    let cert_cfg = CertifyConfig::for_scene(scene);
    let start = Instant::now();
    let mut grasps: Vec<PlannedGrasp> = Vec::new();
    let mut spares: Vec<PlannedGrasp> = Vec::new();
    let mut rejections = Rejections::default();
    let (mut z_samples, mut certified) = (0usize, 0usize);
    // Repeats since the last accepted grasp.
    let (mut z_run, mut ik_run, mut bl_run) = (0usize, 0usize, 0usize);
    let mut last_accept = Instant::now();
    let mut batch_index = 0u64;
    let out_of_budget = |z: usize| {
        z >= config.max_samples || start.elapsed().as_secs_f64() >= config.budget_seconds
    };
    'outer: while grasps.len() < config.grasps && !out_of_budget(z_samples) {
        let seed = batch_seed(config.seed, batch_index);
        batch_index += 1;
        let batch = proposer.propose(config.batch.max(1), seed)?;
        for placement in batch {
            if grasps.len() >= config.grasps || out_of_budget(z_samples) {
                break 'outer;
            }
            z_samples += 1;
            z_run += 1;
            let attempt_start = Instant::now();
            let outcome = project_placement(scene, &placement)
                .and_then(|projected| solve_ik(scene, &projected, &config.refine));
            ik_run += 1;
            let ik = match outcome {
                Ok(ik) => ik,
                Err(_) => {
                    rejections.errors += 1;
                    progress(grasps.len(), z_samples);
                    continue;
                }
            };
            if !ik.constraints_hold {
                rejections.ik += 1;
                progress(grasps.len(), z_samples);
                continue;
            }
            let q = if config.bilevel {
                bl_run += 1;
                match solve_bilevel(scene, &ik.config, &ik.targets, &config.refine) {
                    Ok(b) => b.config,
                    Err(_) => {
                        rejections.errors += 1;
                        progress(grasps.len(), z_samples);
                        continue;
                    }
                }
            } else {
                ik.config
            };
            let cert = certify(scene, &q, &cert_cfg)?;
            if !cert.certified {
                rejections.certify += 1;
                progress(grasps.len(), z_samples);
                continue;
            }
            certified += 1;
            let record = GraspRecord::from_certificate(
                scene,
                &q,
                &cert,
                attempt_start.elapsed().as_secs_f64(),
            );
            let duplicate = grasps
                .iter()
                .any(|g| placement_distance(&g.record, &record) <= config.min_separation);
            let planned = PlannedGrasp {
                record,
                z_samples: z_run,
                ik_solves: ik_run,
                bilevel_solves: bl_run,
                seconds: last_accept.elapsed().as_secs_f64(),
                spare: duplicate,
            };
            if duplicate {
                rejections.duplicate += 1;
                spares.push(planned);
            } else {
                grasps.push(planned);
                (z_run, ik_run, bl_run) = (0, 0, 0);
                last_accept = Instant::now();
            }
            progress(grasps.len(), z_samples);
        }
    }
    let budget_exhausted = grasps.len() < config.grasps;
    let missing = config.grasps.saturating_sub(grasps.len());
    grasps.extend(spares.into_iter().take(missing));
    Ok(PlanReport {
        grasps,
        z_samples,
        certified,
        rejections,
        seconds: start.elapsed().as_secs_f64(),
        budget_exhausted,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn batch_seeds_differ_and_repeat() {
        assert_eq!(batch_seed(7, 3), batch_seed(7, 3));
        assert_ne!(batch_seed(7, 3), batch_seed(7, 4));
        assert_ne!(batch_seed(7, 0), batch_seed(8, 0));
    }
}
