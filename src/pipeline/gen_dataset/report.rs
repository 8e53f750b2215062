//! What a run reports: per-object counts at each stage, the unit totals, the timings, and
//! the table the binary prints.

use crate::dataset::triples::PruneCounts;
use crate::dataset::units::{Plan, PoseOutcome, UnitStats};
use crate::math::Real;
use std::path::PathBuf;

/// Per-object figures of a run.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ObjectSummary {
    /// Catalogue name.
    pub name: String,
    /// Rest poses used.
    pub poses: usize,
    /// Stage 1–4 counts over the poses.
    pub prune: PruneCounts,
    /// IK counts over the units the output uses (all owned units for a shard).
    pub ik: UnitStats,
    /// Grasps written.
    pub grasps: u64,
    /// Wall time: planning plus the units run by this process, seconds.
    pub seconds: Real,
}

/// The summary of [`super::run`] or [`super::merge`].
#[derive(Clone, Debug, Default)]
pub struct GenReport {
    /// Per object.
    pub objects: Vec<ObjectSummary>,
    /// The file written.
    pub out: PathBuf,
    /// Units in the plan (all shards).
    pub units_planned: usize,
    /// Units run by this process.
    pub units_run: usize,
    /// Units loaded from the journal.
    pub units_resumed: usize,
    /// Units skipped because their pose already held its cap of grasps.
    pub units_skipped: usize,
    /// Units that failed (a panic in the unit): nothing was written, the journal keeps the
    /// other units, and rerunning the same command runs only the missing ones.
    pub units_failed: Vec<UnitFailure>,
    /// Wall time of planning, seconds.
    pub plan_seconds: Real,
    /// Wall time of the units, seconds.
    pub unit_seconds: Real,
    /// Wall time in all, seconds.
    pub seconds: Real,
}

/// A unit that failed.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct UnitFailure {
    /// Catalogue name of the object.
    pub object: String,
    /// Rest pose index of the object.
    pub rest_pose: usize,
    /// The pose's cloud id in the dataset.
    pub cloud_id: u32,
    /// The unit's index within its pose.
    pub unit: u32,
    /// What went wrong.
    pub message: String,
}

impl std::fmt::Display for UnitFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "unit {} of {} rest pose {} (cloud {}) failed: {}",
            self.unit, self.object, self.rest_pose, self.cloud_id, self.message
        )
    }
}

/// Per-object sums over the poses of `plan`, their outcomes and wall times.
pub(super) fn summarise(
    plan: &Plan,
    outcomes: &[PoseOutcome],
    pose_seconds: &[Real],
) -> Vec<ObjectSummary> {
    let mut out: Vec<ObjectSummary> = Vec::new();
    for ((p, o), s) in plan.poses.iter().zip(outcomes).zip(pose_seconds) {
        let i = match out.iter().position(|x| x.name == p.object) {
            Some(i) => i,
            None => {
                out.push(ObjectSummary {
                    name: p.object.clone(),
                    ..Default::default()
                });
                out.len() - 1
            }
        };
        let e = &mut out[i];
        e.poses += 1;
        e.prune.add(&p.prune);
        e.ik.add(&o.stats);
        e.grasps += o.grasps;
        e.seconds += s;
    }
    out
}

/// The per-object table of a report: triples at each stage, IK, certified, the neighbours
/// tried and certified, grasps, time.
pub fn summary_table(report: &GenReport) -> String {
    let mut s = String::from(
        "object                 poses     triples    distance    friction        span   qp_tested     qp_pass     closing   screened   ik_tried  ik_passed  certified  nbr_tried   nbr_cert  grasps    time_s\n",
    );
    let mut total = ObjectSummary {
        name: "total".into(),
        ..Default::default()
    };
    for o in &report.objects {
        s.push_str(&row(o));
        total.poses += o.poses;
        total.prune.add(&o.prune);
        total.ik.add(&o.ik);
        total.grasps += o.grasps;
        total.seconds += o.seconds;
    }
    s.push_str(&row(&total));
    s
}

fn row(o: &ObjectSummary) -> String {
    format!(
        "{:<22} {:>5} {:>11} {:>11} {:>11} {:>11} {:>11} {:>11} {:>11} {:>10} {:>10} {:>10} {:>10} {:>10} {:>10} {:>7} {:>9.1}\n",
        o.name,
        o.poses,
        o.prune.enumerated,
        o.prune.distance,
        o.prune.friction,
        o.prune.span,
        o.prune.qp_tested,
        o.prune.qp,
        o.prune.closing,
        o.ik.screened,
        o.ik.attempts,
        o.ik.ik_passed,
        o.ik.certified,
        o.ik.neighbours,
        o.ik.neighbours_certified,
        o.grasps,
        o.seconds
    )
}

impl GenReport {
    /// The line after the table of a run: units planned, run, resumed and skipped, the
    /// timings, and where the output (a dataset, or a shard file with `shard`) went.
    pub fn run_line(&self, shard: bool) -> String {
        let what = if shard { "shard file" } else { "dataset" };
        if !self.units_failed.is_empty() {
            return format!(
                "{} units planned; {} run here, {} resumed from the journal, {} FAILED; \
                 nothing written to {}: the journal keeps the finished units, rerun the same command to run the rest",
                self.units_planned,
                self.units_run,
                self.units_resumed,
                self.units_failed.len(),
                self.out.display()
            );
        }
        format!(
            "{} units planned; {} run here, {} resumed from the journal, {} skipped (pose cap reached); \
             planning {:.1} s, IK {:.1} s, total {:.1} s; {what} written to {}",
            self.units_planned,
            self.units_run,
            self.units_resumed,
            self.units_skipped,
            self.plan_seconds,
            self.unit_seconds,
            self.seconds,
            self.out.display()
        )
    }
}
