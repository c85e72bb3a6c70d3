//! The harvester's side of the perceived plant ([`crate::plant`]): every look's stem masks
//! folded into the map with the arms' own pixels filtered out at the look's joint state, and
//! the map put into the planning world with the peppers' own fruit and peduncles kept out.
//!
//! Built from perception alone: the map sees only the views' frames and the segmenter's stem
//! detections, so the same code runs on a simulated and a real rig.

use std::sync::Arc;

use super::perceive::View;
use crate::collision::{CollisionWorld, ObstacleId};
use crate::perception::pose::PepperEstimate;
use crate::perception::segmentation::STEM;
use crate::plant::{KeepOut, LookUpdate, PlantError, PlantMap, PlantOptions, StemView};
use crate::robot::Joints;

/// The name of the perceived plant's shapes in the collision world.
pub const PERCEIVED_PLANT: &str = "perceived plant";

/// A fruit's keep-out reaches this far beyond its largest fitted half axis (or
/// [`FRUIT_RADIUS`]), m: a cell holding a point of the fruit's surface has its centre up to
/// 9 mm off it, and the fit is a few millimetres off the surface. Measured over 200
/// full-perception trials, 1 cm left stem-labelled cells on the fruit's front in the gripper's
/// way (3.5 % of the peppers unreachable, 2 % with 2 cm).
const FRUIT_KEEP_OUT: f64 = 0.02;
/// The half size assumed of a fruit without a fit, m (large bell peppers are 10 cm across).
const FRUIT_RADIUS: f64 = 0.05;
/// A peduncle's keep-out radius around its line, m: the cutter's jaws close round it and reach
/// this far. The branch the peduncle hangs from is left to the assumed branch there
/// ([`super::perceive::assumed_branch`], planned below): measured over 200 full-perception
/// trials, a 12 mm keep-out let the seen branch end shut the cutter out of 22 % of the peppers.
const PEDUNCLE_KEEP_OUT: f64 = 0.03;
/// How far up its axis a peduncle is assumed to reach when its top was not seen, m.
const PEDUNCLE_LENGTH: f64 = 0.04;

/// Where a pepper's own cells must not block: its fruit (a ball over the fitted shape) and its
/// peduncle (a capsule from the fruit's top to the peduncle's top, or up the axis when that was
/// not seen). Stems seen there are the pepper itself, or the end of the branch it hangs from,
/// which the cut is planned below.
pub fn keep_out(estimate: &PepperEstimate) -> [KeepOut; 2] {
    let half = estimate
        .fitted
        .as_ref()
        .map_or(FRUIT_RADIUS, |(s, _)| s.a.max(s.b).max(s.c));
    let axis = estimate.axis.into_inner();
    let top_of_fruit = estimate.centre + axis * half;
    let peduncle_end = estimate
        .peduncle_top
        .or(estimate.cut_point)
        .map(|p| p + axis * PEDUNCLE_KEEP_OUT)
        .unwrap_or(top_of_fruit + axis * PEDUNCLE_LENGTH);
    [
        KeepOut {
            from: estimate.centre,
            to: estimate.centre,
            radius: half + FRUIT_KEEP_OUT,
        },
        KeepOut {
            from: top_of_fruit,
            to: peduncle_end,
            radius: PEDUNCLE_KEEP_OUT,
        },
    ]
}

/// The perceived plant as the harvester keeps it.
pub(super) struct PerceivedPlant {
    map: PlantMap,
    /// Its shapes in the planning world now.
    ids: Vec<ObstacleId>,
}

impl PerceivedPlant {
    pub(super) fn new(options: PlantOptions) -> Result<PerceivedPlant, PlantError> {
        Ok(PerceivedPlant {
            map: PlantMap::new(options)?,
            ids: Vec::new(),
        })
    }

    /// The map.
    pub(super) fn map(&self) -> &PlantMap {
        &self.map
    }

    /// Folds a look's views into the map at `now`, the arms standing at `q` (the self-filter
    /// tests against `world`).
    pub(super) fn integrate(
        &mut self,
        views: &[Arc<View>],
        now: f64,
        world: &CollisionWorld,
        q: &[Joints],
    ) -> Result<LookUpdate, PlantError> {
        integrate_views(&mut self.map, views, now, |p, within| {
            world.near_robot(q, p, within)
        })
    }

    /// Puts the map into `world` anew, leaving out the cells in `keep_out`.
    pub(super) fn sync(&mut self, world: &mut CollisionWorld, keep_out: &[KeepOut]) {
        self.withdraw(world);
        for shape in self.map.obstacles(keep_out) {
            self.ids
                .push(world.add_obstacle(PERCEIVED_PLANT, shape.shape, shape.pose));
        }
    }

    /// Takes the map's shapes out of `world` (the map itself is kept).
    pub(super) fn withdraw(&mut self, world: &mut CollisionWorld) {
        for id in self.ids.drain(..) {
            world.remove_obstacle(id);
        }
    }

    /// Forgets the map and takes its shapes out of `world` (after a drive: the map is in the
    /// platform frame, and the plant moved in it).
    pub(super) fn forget(&mut self, world: &mut CollisionWorld) {
        self.withdraw(world);
        self.map.clear();
    }
}

/// Folds the stem detections of a look's `views` into `map` at `now` ([`PlantMap::integrate`],
/// `on_robot` its self-filter).
pub fn integrate_views(
    map: &mut PlantMap,
    views: &[Arc<View>],
    now: f64,
    on_robot: impl Fn(&nalgebra::Point3<f64>, f64) -> bool,
) -> Result<LookUpdate, PlantError> {
    let masks: Vec<Vec<_>> = views
        .iter()
        .map(|v| {
            v.detections
                .iter()
                .filter(|d| d.class == STEM)
                .map(|d| &d.mask)
                .collect()
        })
        .collect();
    let stem_views: Vec<StemView<'_>> = views
        .iter()
        .zip(&masks)
        .map(|(v, m)| StemView {
            camera: &v.camera,
            frame: &v.frame,
            masks: m,
        })
        .collect();
    map.integrate(&stem_views, now, on_robot)
}
