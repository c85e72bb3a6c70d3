//! What the perceived plant's cells lie on: each cell of every map the harvester publishes
//! ([`Event::Plant`]) is set against the simulator's scene and counted as on a stem or branch
//! (what the map is for), on a fruit or a peduncle (the peppers themselves, which the keep-out
//! zones must let through), on a leaf (soft foliage the segmenter took for stem) or on none
//! of them (depth noise, flying pixels, the robot). The rods the harvester puts at peduncle
//! tops ([`Event::Branches`]: assumed, and bridged to the map) and the stems fitted to the map
//! are measured the same way: how much of each lies on the true stems and branches
//! ([`RodTally`]).
//!
//! A measuring aid, like [`super::audit`]: it reads the simulator's truth, which the harvester
//! never does.

use nalgebra::{Point3, Vector3};
use parry3d_f64::query::PointQuery;
use parry3d_f64::shape::Segment;
use serde::{Deserialize, Serialize};
use vader_core::harvest::{Event, PlantObstacle};

use vader_core::scene::Scene;

/// Cells counted over every published map, by what they lie on.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct CellTally {
    /// Maps counted (one per look).
    pub maps: usize,
    /// Cells over those maps.
    pub cells: usize,
    /// On a stem or side branch.
    pub stem: usize,
    /// On a peduncle.
    pub peduncle: usize,
    /// On a fruit.
    pub fruit: usize,
    /// On a leaf.
    pub leaf: usize,
    /// On none of them.
    pub elsewhere: usize,
}

impl CellTally {
    /// Both tallies together.
    pub fn add(&mut self, other: &CellTally) {
        self.maps += other.maps;
        self.cells += other.cells;
        self.stem += other.stem;
        self.peduncle += other.peduncle;
        self.fruit += other.fruit;
        self.leaf += other.leaf;
        self.elsewhere += other.elsewhere;
    }

    /// Counts `event`'s cells when it is a published map of `scene`.
    pub fn observe(&mut self, event: &Event, scene: &Scene) {
        let Event::Plant { cell, centres, .. } = event else {
            return;
        };
        // A cell's centre lies within half its diagonal of the surface it holds, and the map
        // extends a seen surface one cell behind itself.
        let tolerance = cell * 3f64.sqrt() / 2.0 + cell;
        self.maps += 1;
        for c in centres {
            let p = Point3::new(c[0] as f64, c[1] as f64, c[2] as f64);
            self.cells += 1;
            match lies_on(&p, scene, tolerance) {
                Surface::Stem => self.stem += 1,
                Surface::Peduncle => self.peduncle += 1,
                Surface::Fruit => self.fruit += 1,
                Surface::Leaf => self.leaf += 1,
                Surface::None => self.elsewhere += 1,
            }
        }
    }

    /// `part`'s share of the cells, %.
    pub fn percent(&self, part: usize) -> f64 {
        100.0 * part as f64 / self.cells.max(1) as f64
    }
}

/// Samples taken along each rod, ends included.
const ROD_SAMPLES: usize = 11;
/// A rod's sample lies on the true plant within this much beyond both radii, m.
const ROD_SLACK: f64 = 0.005;

/// One kind of rod, counted over every published set of them.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RodCount {
    /// Rods counted.
    pub rods: usize,
    /// Of those, rods lying on the true plant for less than half their length: what the
    /// harvester plans around that is not there.
    pub off: usize,
    /// Samples along the rods ([`ROD_SAMPLES`] a rod).
    pub samples: usize,
    /// Of those, samples on the true plant.
    pub on: usize,
}

impl RodCount {
    fn add(&mut self, other: &RodCount) {
        self.rods += other.rods;
        self.off += other.off;
        self.samples += other.samples;
        self.on += other.on;
    }

    fn observe(&mut self, rods: &[PlantObstacle], scene: &Scene) {
        let plant = scene.rigid_plant();
        for rod in rods {
            let on = (0..ROD_SAMPLES)
                .filter(|&i| {
                    let t = i as f64 / (ROD_SAMPLES - 1) as f64;
                    let p = rod.from + (rod.to - rod.from) * t;
                    plant.iter().any(|o| {
                        segment_distance(&p, &o.from, &o.to) <= o.radius + rod.radius + ROD_SLACK
                    })
                })
                .count();
            self.rods += 1;
            self.samples += ROD_SAMPLES;
            self.on += on;
            self.off += (2 * on < ROD_SAMPLES) as usize;
        }
    }

    /// The share of the rods' length on the true plant, %.
    pub fn percent_on(&self) -> f64 {
        100.0 * self.on as f64 / self.samples.max(1) as f64
    }
}

/// The rods at peduncle tops against the true plant.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RodTally {
    /// Rods assumed where nothing showed the branch (`perceive::assumed_branch`).
    pub assumed: RodCount,
    /// Rods bridged from a peduncle top to the map (`harvest::plant::bridged_branch`).
    pub bridged: RodCount,
    /// The stems fitted to the map's cells (`plant::PlantMap::stems`), every published map's.
    #[serde(default)]
    pub stems: RodCount,
}

impl RodTally {
    /// Both tallies together.
    pub fn add(&mut self, other: &RodTally) {
        self.assumed.add(&other.assumed);
        self.bridged.add(&other.bridged);
        self.stems.add(&other.stems);
    }

    /// Counts `event`'s rods when it is a published set of them in `scene`, and its fitted
    /// stems when it is a published map.
    pub fn observe(&mut self, event: &Event, scene: &Scene) {
        match event {
            Event::Branches {
                assumed, bridged, ..
            } => {
                self.assumed.observe(assumed, scene);
                self.bridged.observe(bridged, scene);
            }
            Event::Plant { stems, .. } => self.stems.observe(stems, scene),
            _ => {}
        }
    }
}

/// What a point lies on, the rigid plant first.
enum Surface {
    Stem,
    Peduncle,
    Fruit,
    Leaf,
    None,
}

fn lies_on(p: &Point3<f64>, scene: &Scene, tolerance: f64) -> Surface {
    if scene
        .rigid_plant()
        .iter()
        .any(|o| segment_distance(p, &o.from, &o.to) <= o.radius + tolerance)
    {
        return Surface::Stem;
    }
    if scene.peppers.iter().any(|pepper| {
        pepper
            .peduncle_points()
            .windows(2)
            .any(|w| segment_distance(p, &w[0], &w[1]) <= pepper.peduncle_radius + tolerance)
    }) {
        return Surface::Peduncle;
    }
    if scene.peppers.iter().any(|pepper| {
        let local = pepper.pose.inverse_transform_point(p);
        let s = &pepper.shape;
        let grown = Vector3::new(s.a, s.b, s.c).add_scalar(tolerance);
        local.coords.component_div(&grown).norm() <= 1.0
    }) {
        return Surface::Fruit;
    }
    if scene.leaves.iter().any(|leaf| {
        let local = leaf.pose.inverse_transform_point(p);
        let (a, b) = (leaf.half_length + tolerance, leaf.half_width + tolerance);
        local.z.abs() <= tolerance && (local.x / a).powi(2) + (local.y / b).powi(2) <= 1.0
    }) {
        return Surface::Leaf;
    }
    Surface::None
}

/// Distance from `p` to the segment `a`-`b`, m.
fn segment_distance(p: &Point3<f64>, a: &Point3<f64>, b: &Point3<f64>) -> f64 {
    Segment::new(*a, *b).distance_to_local_point(p, true)
}

#[cfg(test)]
mod tests {
    use super::*;
    use vader_core::scene::SceneConfig;

    fn map_of(points: &[Point3<f64>]) -> Event {
        Event::Plant {
            at: 0.0,
            cell: 0.01,
            centres: points
                .iter()
                .map(|p| [p.x as f32, p.y as f32, p.z as f32])
                .collect(),
            stems: Vec::new(),
            update: Err(String::new()),
        }
    }

    #[test]
    fn cells_are_counted_by_what_they_lie_on() {
        let scene = Scene::generate(&SceneConfig::default(), 3).unwrap();
        let stem = &scene.stems[1];
        let on_stem = Point3::from(stem.base) + Vector3::new(-stem.radius, 0.0, 0.3);
        let pepper = &scene.peppers[0];
        let on_fruit =
            pepper.centre() + pepper.pose.rotation * Vector3::new(0.0, 0.0, -pepper.shape.c);
        let on_leaf = scene
            .leaves
            .iter()
            .map(|l| Point3::from(l.pose.translation.vector))
            .find(|p| matches!(lies_on(p, &scene, 0.0187), Surface::Leaf))
            .expect("a leaf clear of stems and fruit");
        let nowhere = Point3::new(0.0, 0.0, 5.0);
        let mut tally = CellTally::default();
        tally.observe(&map_of(&[on_stem, on_fruit, on_leaf, nowhere]), &scene);
        assert_eq!(
            (
                tally.maps,
                tally.cells,
                tally.stem,
                tally.fruit,
                tally.leaf,
                tally.elsewhere
            ),
            (1, 4, 1, 1, 1, 1),
            "{tally:?}"
        );
        assert!((tally.percent(tally.stem) - 25.0).abs() < 1e-9);
        // Other events are not maps.
        tally.observe(
            &Event::Finished {
                at: 0.0,
                reason: "done".into(),
            },
            &scene,
        );
        assert_eq!(tally.maps, 1);
    }

    #[test]
    fn rods_are_measured_by_how_much_of_them_lies_on_the_true_plant() {
        let scene = Scene::generate(&SceneConfig::default(), 3).unwrap();
        let branch = &scene.branches[0];
        let (from, to) = (Point3::from(branch.from), Point3::from(branch.to));
        let rod = |from: Point3<f64>, to: Point3<f64>| PlantObstacle {
            from,
            to,
            radius: 0.007,
        };
        // Along the true branch; from its end out into the aisle (-x, where no plant is);
        // half on it and half off.
        let aisle = to - Vector3::x() * 0.1;
        let along = rod(to, from);
        let astray = rod(to - Vector3::x() * 0.03, aisle);
        let mut tally = RodTally::default();
        tally.observe(
            &Event::Branches {
                at: 0.0,
                assumed: vec![along],
                bridged: vec![along, astray],
            },
            &scene,
        );
        assert_eq!((tally.assumed.rods, tally.assumed.off), (1, 0));
        assert!((tally.assumed.percent_on() - 100.0).abs() < 1e-9);
        assert_eq!((tally.bridged.rods, tally.bridged.off), (2, 1), "{tally:?}");
        assert!(
            (40.0..60.0).contains(&tally.bridged.percent_on()),
            "{tally:?}"
        );
    }
}
