//! The harvester's looks: perception with both palm cameras, the scan from home and the survey
//! views, the fine estimate from the pre-grasp views (looking again from other viewpoints when
//! one look is not enough), and the cutter's look from its pre-cut pose that aims the cut.

use std::time::Instant;

use nalgebra::{Translation3, UnitQuaternion};

use crate::grasp::{Candidate, ToolRole};
use crate::harvest::event::{Event, Failure};
use crate::harvest::motion::Move;
use crate::harvest::perceive::Stage;
use crate::harvest::phase::Phase;
use crate::harvest::scan::SurveyViews;
use crate::perception::pose::{EstimateSource, PepperEstimate};
use crate::robot::Joints;

use super::execution::Unplanned;
use super::{Harvester, Look, PlanGate, PreGrasp, Stop};

impl Harvester {
    /// The survey views, solved now if not yet.
    pub(super) fn survey_views(&mut self) -> SurveyViews {
        self.survey
            .get_or_insert_with(|| self.options.survey_views(&self.rig))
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

    /// Looks from home, then (for [`Look::Survey`]) from each survey view and back home; a pepper
    /// seen twice (within `same_pepper`) keeps its first estimate (and the other's peduncle). A survey view that cannot be
    /// planned is left out. Without a survey, the last survey's estimates are added to what home
    /// sees.
    pub(super) fn scan(&mut self, look: Look) -> Result<Vec<PepperEstimate>, Stop> {
        let mut estimates = self.perceive(Stage::Scan)?;
        // A pepper seen twice keeps its first estimate, with the peduncle of the second when
        // only that one saw it.
        let add = |estimates: &mut Vec<PepperEstimate>, more: Vec<PepperEstimate>, same| {
            for e in more {
                match estimates
                    .iter_mut()
                    .find(|k| (k.centre - e.centre).norm() < same)
                {
                    Some(kept) => {
                        kept.borrow_peduncle(&e);
                    }
                    None => estimates.push(e),
                }
            }
        };
        let same = self.options.same_pepper;
        if look == Look::FromHome {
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
        match self.execute("survey view", &motion, PlanGate::Open, Unplanned::ByCause) {
            Ok(()) => Ok(true),
            Err(Stop::Failed(..)) => Ok(false),
            Err(stop) => Err(stop),
        }
    }

    /// Both arms to `view`'s pre-grasp poses with the wall raised at the target.
    pub(super) fn move_to_view(
        &mut self,
        target: &PepperEstimate,
        view: &PreGrasp,
        what: &str,
    ) -> Result<(), Stop> {
        self.used(ToolRole::Gripper, &view.gripper.candidate);
        self.used(ToolRole::Cutter, &view.cutter.candidate);
        let motion = Move::Free {
            goals: vec![
                (self.gripper, view.gripper.pre_grasp),
                (self.cutter, view.cutter.pre_grasp),
            ],
            wall: Some(target.centre.y),
        };
        self.execute(what, &motion, PlanGate::Operator, Unplanned::ByCause)
    }

    /// The fine estimate, from up to [`HarvestOptions::looks`] looks: the first from where
    /// the arms stand (the pre-grasp views), each later one from the next feasible pre-grasp
    /// views around the stem axis after `next` (higher when the peduncle is what is missing),
    /// fused with the ones before. With [`HarvestOptions::look_again_on_refused_fit`], a look
    /// whose fruit fit was refused as no pepper's shape looks again: another viewpoint is what
    /// a one-sided view lacks, and the fused views fit with the weaker two-view prior. Its
    /// estimate is kept for when no later look does better. When no look saw the peduncle, a
    /// fitted fruit is cut on its axis only where blind cuts are allowed.
    ///
    /// [`HarvestOptions::look_again_on_refused_fit`]: crate::harvest::HarvestOptions::look_again_on_refused_fit
    /// [`HarvestOptions::looks`]: crate::harvest::HarvestOptions::looks
    pub(super) fn look_closely(
        &mut self,
        coarse: &PepperEstimate,
        mut next: [usize; 2],
    ) -> Result<PepperEstimate, Stop> {
        let looks = self.options.looks.max(1);
        // Every pass looks once and sets it, so this first value is never reported.
        let mut why = (Failure::LostOnCloseLook, String::new());
        let mut fitted = None;
        let mut refused = None;
        for look in 1..=looks {
            if look > 1 {
                self.enter(Phase::Look, &format!("look {look} of {looks}: {}", why.1));
                let raise = if why.0 == Failure::PeduncleNotFound {
                    LOOK_RAISE
                } else {
                    0.0
                };
                let current = self.joints()?;
                let started = Instant::now();
                // The next views around the stem axis; failing those, the first ones again,
                // from higher up.
                let view = self.pre_grasp(coarse, &current, next, raise).or_else(|e| {
                    if raise > 0.0 {
                        Err(e)
                    } else {
                        self.pre_grasp(coarse, &current, [0, 0], LOOK_RAISE)
                    }
                });
                self.compute += started.elapsed();
                let view = match view {
                    Ok(view) => view,
                    Err(e) => {
                        why.1 = format!("{}; no other view: {e}", why.1);
                        break;
                    }
                };
                next = view.next;
                match self.move_to_view(coarse, &view, "both arms to another view") {
                    Ok(()) => {}
                    Err(Stop::Failed(_, e)) => {
                        why.1 = format!("{}; no way to another view: {e}", why.1);
                        break;
                    }
                    Err(stop) => return Err(stop),
                }
            }
            if let Some(a) = &mut self.attempt {
                a.looks += 1;
            }
            match self.look_once(coarse)? {
                Looked::Good(fine) => return Ok(fine),
                Looked::Refused { usable, detail } => {
                    why = (Failure::EstimateStrayed, detail);
                    refused = Some(usable);
                }
                Looked::Missed(Miss {
                    failure,
                    detail,
                    fitted: fit,
                }) => {
                    why = (failure, detail);
                    fitted = fit.or(fitted);
                }
            }
        }
        // A look whose fit was refused, when no later one did better: its estimate, as before
        // looking again (the coarse centre with the peduncle it saw).
        if let Some(usable) = refused {
            return Ok(usable);
        }
        // No look saw the peduncle: where the settings allow blind cuts, cut on the fitted
        // axis; else, with the closed loop, aim there only for the cutter's close look, which
        // must find the peduncle before anything is cut.
        let above = match (self.options.blind_cut_height, self.options.closed_loop_cut) {
            (Some(above), _) => Some(above),
            (None, true) => Some(PROVISIONAL_ABOVE),
            (None, false) => None,
        };
        if let (Failure::PeduncleNotFound, Some(above), Some(fine)) = (why.0, above, fitted)
            && let Some((shape, _)) = &fine.fitted
        {
            let mut aimed = fine.clone();
            aimed.cut_point = Some(fine.centre + fine.axis.into_inner() * (shape.c + above));
            if self.options.blind_cut_height.is_none()
                && let Some(a) = &mut self.attempt
            {
                a.unseen_peduncle = true;
            }
            return Ok(aimed);
        }
        Err(Stop::Failed(why.0, why.1))
    }

    /// One look from where the cameras stand: the estimate nearest the coarse one, kept when
    /// inside the workspace and within `max_fine_shift` of it and with its peduncle seen (else
    /// the coarse estimate, when that saw it); [`Looked::Refused`] when that estimate's fit was
    /// refused as no pepper's shape. Perception slower than `fine_timeout` keeps the coarse estimate.
    fn look_once(&mut self, coarse: &PepperEstimate) -> Result<Looked, Stop> {
        let started = Instant::now();
        let estimates = self.perceive(Stage::Fine)?;
        if started.elapsed() > self.options.fine_timeout {
            return Ok(Looked::Good(coarse.clone()));
        }
        let nearest = estimates.into_iter().min_by(|a, b| {
            let d = |e: &PepperEstimate| (e.centre - coarse.centre).norm();
            d(a).total_cmp(&d(b))
        });
        let miss = |failure, detail: String| {
            Ok(Looked::Missed(Miss {
                failure,
                detail,
                fitted: None,
            }))
        };
        let Some(fine) = nearest else {
            return miss(
                Failure::LostOnCloseLook,
                "the pre-grasp views found no pepper".into(),
            );
        };
        let shift = (fine.centre - coarse.centre).norm();
        if shift > self.options.max_fine_shift {
            return miss(
                Failure::EstimateStrayed,
                format!(
                    "the fine estimate is {:.0} mm from the coarse one",
                    shift * 1e3
                ),
            );
        }
        if !self.rig.config.workspace.contains(&fine.centre) {
            return miss(
                Failure::PoseOutOfWorkspace,
                "the fine estimate lies outside the workspace".into(),
            );
        }
        // Only a shape no pepper has: the other fallbacks to the coarse centre (a fit moved
        // too far, or none) are what another view of the same fruit gives again.
        let refusal = match fine.source {
            EstimateSource::Implausible(why) if self.options.look_again_on_refused_fit => {
                Some(format!("the fit is no pepper's: {why:?}"))
            }
            _ => None,
        };
        // The coarse estimate whole, not its peduncle moved onto the fine fruit: measured on
        // the full campaign, the borrowed cut aimed the cutter's mount into the branch (3
        // collisions in 200 trials, none with the coarse estimate).
        let usable = if fine.cut_point.is_some() {
            fine
        } else if coarse.cut_point.is_some() {
            coarse.clone()
        } else {
            let fitted = fine.fitted.is_some().then_some(fine);
            return Ok(Looked::Missed(Miss {
                failure: Failure::PeduncleNotFound,
                detail: "no peduncle in the pre-grasp views".into(),
                fitted,
            }));
        };
        Ok(match refusal {
            None => Looked::Good(usable),
            Some(detail) => Looked::Refused { usable, detail },
        })
    }

    /// The cutter's look from its pre-cut pose (where it stands): the cut point nearest the
    /// planned one, believed within [`HarvestOptions::max_cut_correction`], moves `candidate`'s
    /// approach start, cut and retract with it when it lies more than [`CUT_TOLERANCE`] away, turned with the
    /// stalk when its direction moved by [`MIN_TURN`] to [`MAX_TURN`]. A look that sees no
    /// cut point, or one too far, leaves the cut as planned.
    ///
    /// [`HarvestOptions::max_cut_correction`]: crate::harvest::HarvestOptions::max_cut_correction
    pub(super) fn aim_cut(
        &mut self,
        estimate: &PepperEstimate,
        candidate: &Candidate,
    ) -> Result<Candidate, Stop> {
        let Some(planned) = estimate.cut_point else {
            return Ok(*candidate);
        };
        let seen = self.perceive(Stage::PreCut)?;
        let nearest = seen
            .iter()
            .filter_map(|e| e.cut_point.map(|c| (c, e)))
            .min_by(|a, b| (a.0 - planned).norm().total_cmp(&(b.0 - planned).norm()));
        // A cut aimed where no look saw the peduncle is made only at one this look sees.
        let unseen = self.attempt.as_ref().is_some_and(|a| a.unseen_peduncle);
        let (reach, tolerance) = if unseen {
            (UNSEEN_REACH, 0.0)
        } else {
            (self.options.max_cut_correction, CUT_TOLERANCE)
        };
        let cut = nearest.filter(|(cut, _)| (cut - planned).norm() <= reach);
        let Some((cut, close)) = cut else {
            if unseen {
                return Err(Stop::Failed(
                    Failure::PeduncleNotFound,
                    "no look saw the peduncle, nor did the cutter's from close up".into(),
                ));
            }
            return Ok(*candidate);
        };
        let shift = (cut - planned).norm();
        if shift < tolerance {
            return Ok(*candidate);
        }
        // The target's estimate takes the cut and the stalk's top seen from close up, so the
        // branch assumed there is planned around on the way in.
        if let Some(a) = &mut self.attempt {
            a.unseen_peduncle = false;
            if let Some(fine) = &mut a.fine {
                fine.cut_point = Some(cut);
                fine.peduncle_top = close.peduncle_top.or(fine.peduncle_top);
            }
        }
        self.resync_plant();
        let axis = close.axis;
        let turn = UnitQuaternion::rotation_between(&estimate.axis, &axis)
            .filter(|t| (MIN_TURN..=MAX_TURN).contains(&t.angle()))
            .unwrap_or_else(UnitQuaternion::identity);
        // About the planned cut point: turned there, then moved to the one seen.
        let correction =
            Translation3::from(cut.coords) * turn * Translation3::from(-planned.coords);
        let mut corrected = *candidate;
        corrected.approach_start = correction * candidate.approach_start;
        corrected.target = correction * candidate.target;
        corrected.retract = correction * candidate.retract;
        let at = self.now();
        (self.publish)(&Event::CutCorrected {
            at,
            from: planned,
            to: cut,
            shift,
            turned: turn.angle(),
        });
        if let Some(a) = &mut self.attempt {
            a.corrected = true;
        }
        Ok(corrected)
    }
}

/// Where the cutter aims for its close look when no look saw the peduncle, m above the fitted
/// fruit's top along its axis: the peduncle leaves the top there.
const PROVISIONAL_ABOVE: f64 = 0.012;
/// How far from that aim the close look may find the peduncle, m: the fitted axis can be
/// tilted by a few degrees, which moves a point 5 cm up it by centimetres.
const UNSEEN_REACH: f64 = 0.04;

/// What one close look gave.
enum Looked {
    /// An estimate to harvest with.
    Good(PepperEstimate),
    /// An estimate that could be harvested with, but its fruit fit was refused (`detail` says
    /// why): worth another look.
    Refused {
        /// The estimate.
        usable: PepperEstimate,
        /// Why the fit was refused.
        detail: String,
    },
    /// Nothing to harvest with.
    Missed(Miss),
}

/// Why a look was not good enough.
struct Miss {
    failure: Failure,
    detail: String,
    /// The fitted fruit of a look that missed only the peduncle.
    fitted: Option<PepperEstimate>,
}

/// How much higher a look again goes when the peduncle is what the looks before missed (or no
/// other view around the stem axis can be reached), m: about where the peduncle leaves the
/// fruit, seen from the pre-grasp distance.
const LOOK_RAISE: f64 = 0.04;
/// A pre-cut look closer than this to the planned cut leaves it alone, m: an error this size
/// still cuts (the blades reach 12 mm past the tool centre point, 15 mm inside it and 20 mm to
/// either side), and correcting for the two looks' noise alone moves the jaws nearer the branch
/// for nothing (at 3 mm, 83 % of the noise campaign's cuts were moved, and its first attempts
/// fell from 97 % to 94.5 %).
const CUT_TOLERANCE: f64 = 0.008;
/// The stalk's direction is corrected when it moved by at least this much, rad (5°) ...
const MIN_TURN: f64 = 0.087;
/// ... and at most this much (20°): farther is a bad look, not a stalk that moved.
const MAX_TURN: f64 = 0.35;
