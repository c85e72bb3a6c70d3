//! The harvester's side of the perceived plant ([`crate::plant`]): every look's stem masks
//! folded into the map with the arms' own pixels filtered out at the look's joint state, and
//! the map put into the planning world with the peppers' own fruit and peduncles kept out.
//!
//! Built from perception alone: the map sees only the views' frames and the segmenter's stem
//! detections, so the same code runs on a simulated and a real rig.

use std::sync::Arc;

use nalgebra::{Point3, Vector3};

use super::perceive::{PlantObstacle, View};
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

/// How far from a peduncle's top the seen branch is looked for in any direction, m: beyond the
/// peduncle's keep-out ([`PEDUNCLE_KEEP_OUT`], which reaches that far past the top) by one side
/// shoot's thickness and a cell.
const BRIDGE_REACH: f64 = 0.055;
/// How far it is looked for back into the row (+x, where the stems stand), m: a side branch
/// runs from its stem to the fruit's node, up to a plant spacing across.
const BRIDGE_ROW_REACH: f64 = 0.35;
/// How far into the row a cell must lie beyond [`BRIDGE_REACH`] to be looked at, m.
const BRIDGE_INTO_ROW: f64 = 0.02;
/// How far below the peduncle's top a cell may lie and still be the branch it hangs from, m
/// (a branch leaves its stem and runs out level or rising to the fruit's node).
const BRIDGE_BELOW: f64 = 0.02;
/// How far above it, m (branches leave their stems a few centimetres above the node).
const BRIDGE_ABOVE: f64 = 0.1;
/// Cells nearest the top averaged into the branch's direction (one cell alone may be noise).
const BRIDGE_CELLS: usize = 6;
/// Fewest cells that make a seen branch.
const BRIDGE_MIN_CELLS: usize = 2;
/// The bridge's radius, m: as thick as a side shoot gets.
const BRIDGE_RADIUS: f64 = 0.007;

/// The branch `estimate`'s peduncle hangs from, where nothing shows it: a rod from the
/// peduncle's top to the seen cells nearest it outside its keep-out ([`keep_out`]), those within
/// [`BRIDGE_REACH`] in any direction or, beyond, back into the row up to [`BRIDGE_ROW_REACH`].
/// The keep-out clears every cell within 3 cm of the peduncle, and with them the branch's first
/// centimetres, exactly where the cutter's mount passes; and a branch is often seen only near
/// its stem, its outer end hidden behind fruit and leaves. The cells beyond say which way it
/// runs, and it runs from the top to them. `None` without a seen top or seen cells there.
pub fn bridged_branch(
    estimate: &PepperEstimate,
    cells: impl Iterator<Item = Point3<f64>>,
) -> Option<PlantObstacle> {
    let top = estimate.peduncle_top?;
    let zones = keep_out(estimate);
    let mut near: Vec<(f64, Point3<f64>)> = cells
        .filter(|c| c.z >= top.z - BRIDGE_BELOW && c.z <= top.z + BRIDGE_ABOVE)
        .map(|c| ((c - top).norm(), c))
        .filter(|(d, c)| {
            *d <= BRIDGE_REACH || (*d <= BRIDGE_ROW_REACH && c.x - top.x >= BRIDGE_INTO_ROW)
        })
        .filter(|(_, c)| !zones.iter().any(|z| z.contains(c)))
        .collect();
    if near.len() < BRIDGE_MIN_CELLS {
        return None;
    }
    near.sort_by(|a, b| a.0.total_cmp(&b.0));
    let nearest = &near[..near.len().min(BRIDGE_CELLS)];
    let sum = nearest
        .iter()
        .fold(Vector3::zeros(), |s, (_, c)| s + c.coords);
    Some(PlantObstacle {
        from: top,
        to: Point3::from(sum / nearest.len() as f64),
        radius: BRIDGE_RADIUS,
    })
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
    on_robot: impl Fn(&Point3<f64>, f64) -> bool,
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

#[cfg(test)]
mod tests {
    use nalgebra::{Point3, Vector3};

    use super::*;

    /// A pepper hanging straight down from a peduncle top at (0.9, 0.25, 0.53).
    fn hanging() -> PepperEstimate {
        let mut e = PepperEstimate::exact(
            Point3::new(0.9, 0.25, 0.45),
            Vector3::z_axis(),
            Some(Point3::new(0.9, 0.25, 0.51)),
        );
        e.peduncle_top = Some(Point3::new(0.9, 0.25, 0.53));
        e
    }

    /// Cell centres every centimetre from `from` along `direction` for `n` cells.
    fn line(from: Point3<f64>, direction: Vector3<f64>, n: usize) -> Vec<Point3<f64>> {
        (0..n)
            .map(|i| from + direction * (0.01 * i as f64))
            .collect()
    }

    #[test]
    fn the_bridge_runs_from_the_top_to_the_branch_seen_beyond_the_keep_out() {
        let e = hanging();
        let top = e.peduncle_top.unwrap();
        // A branch leaving the top sideways along the row (-y) and rising a little: its first
        // cells lie inside the keep-out, the rest beyond.
        let direction = Vector3::new(0.0, -1.0, 0.2).normalize();
        let cells = line(top, direction, 12);
        let zones = keep_out(&e);
        assert!(
            cells.iter().any(|c| zones.iter().any(|z| z.contains(c))),
            "the keep-out hides the branch's start"
        );
        let bridge = bridged_branch(&e, cells.into_iter()).expect("a branch was seen");
        assert_eq!(bridge.from, top);
        let along = (bridge.to - bridge.from).normalize();
        assert!(along.dot(&direction) > 0.95, "{along:?}");
        // It reaches past the keep-out to where the seen cells take over.
        assert!(zones.iter().all(|z| !z.contains(&bridge.to)));
    }

    #[test]
    fn a_branch_seen_only_near_its_stem_is_bridged_from_the_top() {
        let e = hanging();
        let top = e.peduncle_top.unwrap();
        // The branch runs 25 cm back into the row and 10 cm along it, rising 5 cm; only its
        // last 8 cm, by the stem, were seen.
        let stem_end = top + Vector3::new(0.25, -0.1, 0.05);
        let direction = (stem_end - top).normalize();
        let seen: Vec<Point3<f64>> = (0..8)
            .map(|i| stem_end - direction * (0.01 * i as f64))
            .collect();
        let bridge = bridged_branch(&e, seen.into_iter()).expect("a branch was seen");
        assert_eq!(bridge.from, top);
        let along = (bridge.to - bridge.from).normalize();
        assert!(along.dot(&direction) > 0.99, "{along:?}");
    }

    #[test]
    fn no_bridge_without_a_top_or_without_branch_cells_near_it() {
        let e = hanging();
        let top = e.peduncle_top.unwrap();
        let sideways = line(top, -Vector3::y(), 12);
        let mut topless = e.clone();
        topless.peduncle_top = None;
        assert_eq!(bridged_branch(&topless, sideways.clone().into_iter()), None);
        // Cells far from the top in front of it or beside it (a neighbour's stem 15 cm along
        // the row), or below it beside the fruit, are not its branch.
        let aside = line(top + Vector3::y() * 0.15, Vector3::z(), 10);
        assert_eq!(bridged_branch(&e, aside.into_iter()), None);
        let below = line(top + Vector3::new(0.0, -0.045, -0.05), -Vector3::z(), 5);
        assert_eq!(bridged_branch(&e, below.into_iter()), None);
        // A single cell is noise.
        let one = line(top + Vector3::new(0.0, -0.045, 0.0), Vector3::z(), 1);
        assert_eq!(bridged_branch(&e, one.into_iter()), None);
    }
}
