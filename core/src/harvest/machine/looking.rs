//! The harvester's looks: perception with both palm cameras, the scan from home and the survey
//! views, and the fine estimate from the pre-grasp views.

use std::time::Instant;

use crate::harvest::event::{Event, Failure, Phase};
use crate::harvest::motion::Move;
use crate::harvest::perceive::Stage;
use crate::harvest::scan::{SurveyViews, survey_for};
use crate::perception::pose::PepperEstimate;
use crate::robot::Joints;

use super::{Harvester, Stop};

impl Harvester {
    /// The survey views, solved now if not yet.
    pub(super) fn survey_views(&mut self) -> SurveyViews {
        self.survey
            .get_or_insert_with(|| survey_for(&self.rig, &self.options))
            .clone()
    }

    pub(super) fn perceive(&mut self, stage: Stage) -> Result<Vec<PepperEstimate>, Stop> {
        self.poll()?;
        let started = Instant::now();
        let result = self.perceiver.perceive(stage);
        let compute = started.elapsed();
        self.compute += compute;
        let perception = result.map_err(|e| Stop::Failed(Failure::Device, e.to_string()))?;
        self.plant_reported = perception.obstacles.is_some();
        // Only the close look places the plant well enough to plan around: centimetres of
        // error would shut the tools out of the peduncle's own branch (whole: the cutter aims
        // lower down the peduncle where the branch is in its way).
        if let (Stage::Fine, Some(obstacles)) = (stage, &perception.obstacles) {
            self.forget_plant();
            for (i, o) in obstacles.iter().enumerate() {
                self.add_plant(format!("plant {i}"), o);
            }
        }
        let at = self.now();
        (self.publish)(&Event::Perceived {
            at,
            stage,
            estimates: perception.estimates.clone(),
            views: perception.views.clone(),
            compute,
        });
        if perception.obstacles.is_none() {
            self.perceive_plant(&perception)?;
        }
        Ok(perception.estimates)
    }

    /// Looks from home, then (when `survey`) from each survey view and back home; a pepper
    /// seen twice (within `same_pepper`) keeps its first estimate. A survey view that cannot be
    /// planned is left out. Without a survey, the last survey's estimates are added to what home
    /// sees.
    pub(super) fn scan(&mut self, survey: bool) -> Result<Vec<PepperEstimate>, Stop> {
        let mut estimates = self.perceive(Stage::Scan)?;
        let add = |estimates: &mut Vec<PepperEstimate>, more: Vec<PepperEstimate>, same| {
            for e in more {
                if !estimates
                    .iter()
                    .any(|k| (k.centre - e.centre).norm() < same)
                {
                    estimates.push(e);
                }
            }
        };
        let same = self.options.same_pepper;
        if !survey {
            add(&mut estimates, self.remembered.clone(), same);
            return Ok(estimates);
        }
        let views = self.survey_views();
        for view in views.iter() {
            if self.visit(view)? {
                let more = self.perceive(Stage::Scan)?;
                add(&mut estimates, more, same);
            }
        }
        self.remembered = estimates.clone();
        self.enter(Phase::Home, "survey done");
        // Back the way it came: each step between views is a proven straight move.
        for view in views.iter().rev().skip(1) {
            self.visit(view)?;
        }
        self.go_home()?;
        self.enter(Phase::Scan, "back home");
        Ok(estimates)
    }

    /// Both arms to a survey view; `Ok(false)` when it cannot be planned (the view is left out).
    pub(super) fn visit(&mut self, view: &[(usize, Joints)]) -> Result<bool, Stop> {
        let motion = Move::Free {
            goals: view.to_vec(),
            wall: None,
        };
        match self.execute("survey view", &motion, false, Failure::PlanningTimeout) {
            Ok(()) => Ok(true),
            Err(Stop::Failed(..)) => Ok(false),
            Err(stop) => Err(stop),
        }
    }

    /// The fine estimate from the pre-grasp views: the estimate nearest the coarse one, kept
    /// when inside the workspace and within `max_fine_shift` of it; looked at twice before
    /// giving up. Perception slower than `fine_timeout` keeps the coarse estimate.
    pub(super) fn fine_estimate(
        &mut self,
        coarse: &PepperEstimate,
    ) -> Result<PepperEstimate, Stop> {
        let mut why = (Failure::PoseOutOfWorkspace, String::new());
        for _ in 0..2 {
            let started = Instant::now();
            let estimates = self.perceive(Stage::Fine)?;
            if started.elapsed() > self.options.fine_timeout {
                return Ok(coarse.clone());
            }
            let nearest = estimates.into_iter().min_by(|a, b| {
                let d = |e: &PepperEstimate| (e.centre - coarse.centre).norm();
                d(a).total_cmp(&d(b))
            });
            let Some(fine) = nearest else {
                why = (
                    Failure::PoseOutOfWorkspace,
                    "the pre-grasp views found no pepper".into(),
                );
                continue;
            };
            let shift = (fine.centre - coarse.centre).norm();
            if shift > self.options.max_fine_shift {
                why = (
                    Failure::PoseOutOfWorkspace,
                    format!(
                        "the fine estimate is {:.0} mm from the coarse one",
                        shift * 1e3
                    ),
                );
            } else if !self.rig.config.workspace.contains(&fine.centre) {
                why = (
                    Failure::PoseOutOfWorkspace,
                    "the fine estimate lies outside the workspace".into(),
                );
            } else if fine.cut_point.is_none() {
                if coarse.cut_point.is_some() {
                    return Ok(coarse.clone());
                }
                why = (
                    Failure::PeduncleNotFound,
                    "no peduncle in the pre-grasp views".into(),
                );
                if let (Some(above), Some((shape, _))) =
                    (self.options.blind_cut_height, &fine.fitted)
                {
                    let mut blind = fine.clone();
                    blind.cut_point =
                        Some(fine.centre + fine.axis.into_inner() * (shape.c + above));
                    return Ok(blind);
                }
            } else {
                return Ok(fine);
            }
        }
        Err(Stop::Failed(why.0, why.1))
    }
}
