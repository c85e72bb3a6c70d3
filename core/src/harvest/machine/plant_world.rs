//! The plant in the planning world: the perceived plant folded in after every look and put into
//! the collision world with the target's own fruit and peduncle kept out, the plant a perceiver
//! reports of its own, and the branches assumed at peduncle tops where the map cannot see them.

use std::time::Instant;

use nalgebra::{Isometry3, Point3};
use parry3d_f64::shape::SharedShape;

use crate::collision::ObstacleId;
use crate::harvest::event::Event;
use crate::harvest::perceive::{Perception, PlantObstacle, assumed_branch};
use crate::harvest::plant::{bridged_branch, keep_out};
use crate::plant::KeepOut;

use super::{Harvester, Stop};

/// The fitted stems are bridged to at points this far apart along them, m (half a cell).
const BRIDGE_STEP: f64 = 0.005;

impl Harvester {
    /// Folds a look's stems into the perceived plant and plans around it from now on, keeping
    /// out the fruit and peduncles seen this cycle. A look the map refuses leaves it as it was.
    pub(super) fn perceive_plant(&mut self, perception: &Perception) -> Result<(), Stop> {
        if self.perceived.is_none() {
            return Ok(());
        }
        let q = self.joints()?;
        let started = Instant::now();
        let zones = self.target_keep_out();
        let now = self.now();
        let plant = self.perceived.as_mut().expect("checked above");
        let update = plant.integrate(&perception.views, now, &self.world, &q);
        plant.sync(&mut self.world, &zones);
        self.compute += started.elapsed();
        let event = Event::plant(now, plant.map(), update);
        (self.publish)(&event);
        Ok(())
    }

    /// Where the perceived plant must not block: the target's own fruit and peduncle, from its
    /// best estimate so far (the fine one once kept). Only the target's: every other pepper's
    /// peduncle, and the branch beyond the target's, stay obstacles.
    pub(super) fn target_keep_out(&self) -> Vec<KeepOut> {
        self.attempt
            .as_ref()
            .map(|a| keep_out(a.fine.as_ref().unwrap_or(&a.coarse)).to_vec())
            .unwrap_or_default()
    }

    /// Puts the perceived plant into the planning world anew with the target's keep-out zones,
    /// and the branches assumed with it (after the target or its estimate changed).
    pub(super) fn resync_plant(&mut self) {
        self.sync_plant(self.target_keep_out());
        self.assume_branches();
    }

    /// Puts the perceived plant into the planning world anew, leaving out the cells in `zones`.
    pub(super) fn sync_plant(&mut self, zones: Vec<KeepOut>) {
        if let Some(plant) = self.perceived.as_mut() {
            plant.sync(&mut self.world, &zones);
        }
    }

    /// Puts a rigid part of the plant, reported by the perceiver, into the planning world.
    pub(super) fn add_plant(&mut self, name: String, o: &PlantObstacle) {
        let id = self.add_capsule(name, o);
        self.plant.push(id);
    }

    /// Puts `o` into the planning world as a capsule named `name`.
    pub(super) fn add_capsule(&mut self, name: impl Into<String>, o: &PlantObstacle) -> ObstacleId {
        let shape = SharedShape::capsule(o.from, o.to, o.radius);
        self.world.add_obstacle(name, shape, Isometry3::identity())
    }

    /// Takes the plant obstacles, reported and assumed, out of the planning world.
    pub(super) fn forget_plant(&mut self) {
        let had_assumed = !self.assumed.is_empty();
        for id in self.plant.drain(..).chain(self.assumed.drain(..)) {
            self.world.remove_obstacle(id);
        }
        if had_assumed {
            let at = self.now();
            (self.publish)(&Event::Branches {
                at,
                assumed: Vec::new(),
                bridged: Vec::new(),
            });
        }
    }

    /// Without plant obstacles from the perceiver, plans around the branch each pepper in view
    /// must hang from: the rod bridged from its peduncle's top to the stems fitted to the
    /// perceived plant beyond its keep-out ([`bridged_branch`]), or, where no seen stem is
    /// near, the one assumed back into the row ([`assumed_branch`]); the target's from its best
    /// estimate (the fine one once kept), every other pepper's from the scan.
    /// The cutter's jaws are 12 mm thick: without a rod there they clip the target's branch on
    /// short peduncles (measured in full-perception campaigns: 16 % of trials, 5 % with it);
    /// with it, the cut is planned lower down the peduncle when the middle is too close. On
    /// plants of three peppers, the arms moving to pre-grasp hit the neighbours' branches where
    /// they join their peduncles (stalk pixels, not stem, so the map has no cells there) until
    /// those were given rods too. Both rods at every top shut out more and kept out no more
    /// collisions: 150 peppers on three-pepper plants, 63.3 % harvested with both, 67.3 % with
    /// the assumed rod only where no bridge is (12 attempts in collision either way).
    pub(super) fn assume_branches(&mut self) {
        for id in self.assumed.drain(..) {
            self.world.remove_obstacle(id);
        }
        if !self.options.assume_branch || self.plant_reported {
            return;
        }
        let same = self.options.same_pepper;
        let target = self
            .attempt
            .as_ref()
            .map(|a| a.fine.as_ref().unwrap_or(&a.coarse));
        // The target's scan estimate is the attempt's coarse one.
        let coarse = self.attempt.as_ref().map(|a| a.coarse.centre);
        let others = self
            .in_view
            .iter()
            .filter(|e| coarse.is_none_or(|c| (e.centre - c).norm() >= same));
        // Bridged to the stems fitted outside the target's keep-out, not to any cell (a stray
        // cell on a leaf is no branch's end).
        let zones = self.target_keep_out();
        let stems: Option<Vec<Point3<f64>>> = self.perceived.as_ref().map(|p| {
            p.map()
                .stems(&zones)
                .iter()
                .flat_map(|s| s.points(BRIDGE_STEP).collect::<Vec<_>>())
                .collect()
        });
        let (mut assumed, mut bridged) = (Vec::new(), Vec::new());
        for e in others.chain(target) {
            // Assumed only where no seen stem gives the branch's way.
            match stems
                .as_ref()
                .and_then(|s| bridged_branch(e, s.iter().copied()))
            {
                Some(rod) => bridged.push(rod),
                None => assumed.extend(assumed_branch(e)),
            }
        }
        let named = assumed
            .iter()
            .map(|o| ("assumed branch", o))
            .chain(bridged.iter().map(|o| ("bridged branch", o)));
        let ids: Vec<ObstacleId> = named.map(|(name, o)| self.add_capsule(name, o)).collect();
        self.assumed = ids;
        let at = self.now();
        (self.publish)(&Event::Branches {
            at,
            assumed,
            bridged,
        });
    }
}
