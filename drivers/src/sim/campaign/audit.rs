//! What the perceived plant costs in candidates: every grasp and cut check the harvester
//! publishes ([`Event::Candidates`]) is repeated in a collision world that holds the simulator's
//! true stems and branches in place of what the harvester believes (its perceived plant and
//! the branch it assumes at a peduncle), with the same rig, wall, arm configurations and
//! candidates. A candidate the harvester ruled out that the true plant allows is one lost to
//! its plant model; one it took that the true plant blocks is a stem the model missed.
//!
//! A measuring aid, like the campaign's judging: it reads the simulator's truth, which the
//! harvester never does. Only the harvester's verdicts it knows are counted: with the first
//! feasible selection, the candidates from the first checked up to the chosen one (all of them
//! when none was chosen).

use nalgebra::Isometry3;
use parry3d_f64::shape::SharedShape;
use serde::{Deserialize, Serialize};
use vader_core::collision::CollisionWorld;
use vader_core::grasp::{GraspOptions, ToolRole, choose};
use vader_core::harvest::{Event, PlantObstacle};
use vader_core::robot::{IkOptions, Rig};

/// Candidates counted over a trial or a campaign.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct CandidateTally {
    /// Candidates whose verdict the harvester settled.
    pub checked: usize,
    /// Of those, the ones the true plant allows.
    pub truly_free: usize,
    /// Of those the true plant allows, the ones the harvester ruled out.
    pub ruled_out: usize,
    /// Candidates the harvester took that the true plant blocks.
    pub missed: usize,
}

impl CandidateTally {
    /// Both tallies together.
    pub fn add(&mut self, other: &CandidateTally) {
        self.checked += other.checked;
        self.truly_free += other.truly_free;
        self.ruled_out += other.ruled_out;
        self.missed += other.missed;
    }

    /// The share of the candidates the true plant allows that the harvester ruled out.
    pub fn ruled_out_share(&self) -> f64 {
        self.ruled_out as f64 / self.truly_free.max(1) as f64
    }
}

/// Repeats a trial's candidate checks against its true plant.
pub struct CandidateAudit {
    rig: Rig,
    grasp: GraspOptions,
    ik: IkOptions,
    tally: CandidateTally,
}

impl CandidateAudit {
    /// An audit of checks made on `rig` with the harvester's `grasp` and `ik` options.
    pub fn new(rig: Rig, grasp: GraspOptions, ik: IkOptions) -> Self {
        CandidateAudit {
            rig,
            grasp,
            ik,
            tally: CandidateTally::default(),
        }
    }

    /// What was counted so far.
    pub fn tally(&self) -> CandidateTally {
        self.tally
    }

    /// Counts `event` when it is a candidate check, `plant` being the true plant at the time.
    pub fn observe(&mut self, event: &Event, plant: &[PlantObstacle]) {
        let Event::Candidates {
            role,
            candidates,
            first,
            from,
            wall,
            chosen,
            ..
        } = event
        else {
            return;
        };
        let tool = match role {
            ToolRole::Gripper => "gripper",
            ToolRole::Cutter => "cutter",
        };
        let Some(arm) = self.rig.arms.iter().position(|a| a.model.tool() == tool) else {
            return;
        };
        let last = chosen.unwrap_or(candidates.len().saturating_sub(1));
        let settled = candidates.get(*first..=last).unwrap_or_default();
        if settled.is_empty() {
            return;
        }
        let mut truth = CollisionWorld::new(&self.rig);
        for (i, o) in plant.iter().enumerate() {
            let shape = SharedShape::capsule(o.from, o.to, o.radius);
            truth.add_obstacle(format!("true plant {i}"), shape, Isometry3::identity());
        }
        truth.set_wall(*wall);
        for (offset, candidate) in settled.iter().enumerate() {
            let taken = *chosen == Some(first + offset);
            let free = choose(
                &self.rig,
                &truth,
                arm,
                from,
                std::slice::from_ref(candidate),
                &self.grasp,
                &self.ik,
            )
            .is_ok();
            self.tally.checked += 1;
            self.tally.truly_free += free as usize;
            self.tally.ruled_out += (free && !taken) as usize;
            self.tally.missed += (taken && !free) as usize;
        }
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::{Point3, Vector3};
    use vader_core::grasp::candidates;
    use vader_core::perception::pose::PepperEstimate;

    use super::*;

    use vader_testkit::rig;

    /// The gripper's candidate check for a pepper in easy reach, as the harvester publishes it
    /// from home with the wall at the pepper, and `chosen` as its verdict.
    fn check(rig: &Rig, chosen: Option<usize>) -> Event {
        let centre = Point3::new(0.93, 0.25, 0.45);
        let e = PepperEstimate::exact(
            centre,
            Vector3::z_axis(),
            Some(centre + Vector3::z() * 0.06),
        );
        Event::Candidates {
            at: 0.0,
            role: ToolRole::Gripper,
            candidates: candidates(&e, ToolRole::Gripper, &GraspOptions::default()).unwrap(),
            first: 0,
            from: rig.homes(),
            wall: Some(centre.y),
            chosen,
        }
    }

    fn audit(rig: &Rig) -> CandidateAudit {
        CandidateAudit::new(rig.clone(), GraspOptions::default(), IkOptions::default())
    }

    #[test]
    fn candidates_a_bare_plant_allows_but_the_harvester_refused_count_as_ruled_out() {
        let rig = rig();
        let mut audit = audit(&rig);
        audit.observe(&check(&rig, None), &[]);
        let t = audit.tally();
        assert_eq!(
            t.checked, 5,
            "every candidate was refused, so all are settled"
        );
        assert!(t.truly_free >= 3, "an open pepper is reachable: {t:?}");
        assert_eq!(t.ruled_out, t.truly_free);
        assert_eq!(t.missed, 0);
        // Only the candidates up to the chosen one are settled; the chosen one is not lost.
        let mut audit = self::audit(&rig);
        audit.observe(&check(&rig, Some(1)), &[]);
        let t = audit.tally();
        assert_eq!(t.checked, 2);
        assert_eq!(t.ruled_out, t.truly_free - 1, "{t:?}");
    }

    #[test]
    fn a_candidate_taken_through_a_true_stem_counts_as_missed() {
        let rig = rig();
        let mut audit = audit(&rig);
        // A thick stem through the fruit: no tool reaches the centre.
        let stem = PlantObstacle {
            from: Point3::new(0.93, 0.25, 0.2),
            to: Point3::new(0.93, 0.25, 0.8),
            radius: 0.03,
        };
        audit.observe(&check(&rig, Some(0)), &[stem]);
        let t = audit.tally();
        assert_eq!(
            t,
            CandidateTally {
                checked: 1,
                truly_free: 0,
                ruled_out: 0,
                missed: 1
            }
        );
        // Other events are not checks.
        audit.observe(
            &Event::Finished {
                at: 0.0,
                reason: "done".into(),
            },
            &[stem],
        );
        assert_eq!(audit.tally().checked, 1);
    }
}
