//! The plant row in front of the robot: stems, side branches, leaves and bell peppers, generated
//! from a seed and a [`SceneConfig`], and saved to / loaded from TOML so a trial replays exactly.
//!
//! Frames: everything is in the platform frame. A pepper's own frame has its origin at the fruit
//! centre and its z axis along the fruit, pointing up towards the peduncle.

use std::path::Path;

use crate::harvest::PlantObstacle;
use crate::robot::rig::WorkspaceConfig;
use crate::superellipsoid::Superellipsoid;
use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};
use rand::{Rng, RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;
use serde::{Deserialize, Serialize};
use thiserror::Error;

pub mod lighting;

pub use lighting::{LightParameters, Lighting};

/// How to randomise a scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SceneConfig {
    /// Number of peppers.
    pub peppers: usize,
    /// Leaves per plant.
    pub leaves_per_plant: usize,
    /// Fraction of peppers with a leaf hung in front of them (between fruit and robot), 0..1.
    pub occlusion: f64,
    /// Lighting condition.
    pub lighting: Lighting,
    /// Largest combined pitch and roll of a fruit's axis from vertical, rad.
    pub max_tilt: f64,
    /// Box the fruit centres are drawn from, platform frame (the harvest workspace).
    pub region: WorkspaceConfig,
    /// Fruit width range (twice the semi-axes a, b), m.
    pub width: [f64; 2],
    /// Fruit height range (twice the semi-axis c), m.
    pub height: [f64; 2],
    /// Peduncle radius range, m.
    pub peduncle_radius: [f64; 2],
    /// Peduncle length range (fruit top to the branch), m.
    pub peduncle_length: [f64; 2],
    /// Distance of the row's stems beyond the region's far face, m.
    pub stem_setback: f64,
    /// Spacing of plants along the row, m.
    pub plant_spacing: f64,
    /// Smallest distance between two fruit centres, m.
    pub min_separation: f64,
}

impl Default for SceneConfig {
    fn default() -> Self {
        SceneConfig {
            peppers: 3,
            leaves_per_plant: 14,
            occlusion: 0.3,
            lighting: Lighting::Indoor,
            max_tilt: 0.5,
            region: WorkspaceConfig {
                min: [0.82, 0.0, 0.2],
                max: [1.05, 0.5, 0.7],
            },
            width: [0.06, 0.10],
            height: [0.06, 0.10],
            peduncle_radius: [0.004, 0.007],
            peduncle_length: [0.03, 0.05],
            stem_setback: 0.08,
            plant_spacing: 0.3,
            min_separation: 0.11,
        }
    }
}

/// A vertical plant stem (staked, so it counts as rigid).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Stem {
    /// Bottom centre, m.
    pub base: [f64; 3],
    /// Height, m.
    pub height: f64,
    /// Radius, m.
    pub radius: f64,
}

/// A side branch from a stem to a peduncle (a straight rod).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Branch {
    /// Where it leaves the stem, m.
    pub from: [f64; 3],
    /// Where the peduncle hangs from it, m.
    pub to: [f64; 3],
    /// Radius, m.
    pub radius: f64,
}

/// A leaf: a flat ellipse (soft, so it never blocks the arms, but it hides what is behind it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Leaf {
    /// Pose: the leaf lies in its local x-y plane, centred on the origin.
    pub pose: Isometry3<f64>,
    /// Half length along local x, m.
    pub half_length: f64,
    /// Half width along local y, m.
    pub half_width: f64,
    /// Colour, linear RGB.
    pub colour: [f32; 3],
}

/// A bell pepper hanging by its peduncle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Pepper {
    /// Fruit pose as it hangs (origin at the fruit centre, z up the fruit axis).
    pub pose: Isometry3<f64>,
    /// Fruit shape in its own frame.
    pub shape: Superellipsoid,
    /// Peduncle centreline from the fruit top to the branch, platform frame, m.
    pub peduncle: Vec<[f64; 3]>,
    /// Peduncle radius, m.
    pub peduncle_radius: f64,
    /// Fruit colour, linear RGB.
    pub colour: [f32; 3],
}

impl Pepper {
    /// Centre of the fruit, m.
    pub fn centre(&self) -> Point3<f64> {
        Point3::from(self.pose.translation.vector)
    }

    /// Peduncle points as nalgebra points.
    pub fn peduncle_points(&self) -> Vec<Point3<f64>> {
        self.peduncle.iter().map(|p| Point3::from(*p)).collect()
    }
}

/// A whole scene: what to build and how it was made.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scene {
    /// Seed it was generated from.
    pub seed: u64,
    /// Configuration it was generated with.
    pub config: SceneConfig,
    /// Plant stems.
    pub stems: Vec<Stem>,
    /// Side branches, one per pepper.
    pub branches: Vec<Branch>,
    /// Leaves: seen by the cameras and occluding fruit, but not obstacles (the arms push
    /// through them).
    pub leaves: Vec<Leaf>,
    /// Peppers, indexed as the simulator reports them.
    pub peppers: Vec<Pepper>,
}

/// A scene file that cannot be read or generated.
#[derive(Debug, Error)]
pub enum SceneError {
    /// Reading or writing failed.
    #[error("{path}: {error}")]
    Io {
        /// The file, as given.
        path: String,
        /// The OS error.
        #[source]
        error: std::io::Error,
    },
    /// The file is not a scene.
    #[error("{path}: not a scene file: {message}")]
    Parse {
        /// The file, as given.
        path: String,
        /// What the parser said.
        message: String,
    },
    /// The scene or its configuration is not usable.
    #[error("scene: {0}")]
    Invalid(String),
    /// The region cannot hold this many peppers this far apart.
    #[error("scene: cannot place {peppers} peppers {separation} m apart in the region")]
    Crowded {
        /// Peppers asked for.
        peppers: usize,
        /// Their least distance apart, m.
        separation: f64,
    },
    /// A part of a loaded scene has a size or position no body can have (not finite, not
    /// positive, a peduncle of fewer than two points).
    #[error("scene: {part} {index} has an unusable shape")]
    UnusablePart {
        /// Which kind of part.
        part: ScenePart,
        /// Its index among the scene's parts of that kind.
        index: usize,
    },
}

/// A kind of body in a scene.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ScenePart {
    /// A fruit with its peduncle.
    Pepper,
    /// A plant's main stem.
    Stem,
    /// A side branch.
    Branch,
    /// A leaf.
    Leaf,
}

impl std::fmt::Display for ScenePart {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            ScenePart::Pepper => "pepper",
            ScenePart::Stem => "stem",
            ScenePart::Branch => "branch",
            ScenePart::Leaf => "leaf",
        })
    }
}

fn uniform(rng: &mut impl Rng, range: [f64; 2]) -> f64 {
    if range[1] > range[0] {
        rng.random_range(range[0]..range[1])
    } else {
        range[0]
    }
}

impl SceneConfig {
    /// Checks ranges and counts.
    pub fn validate(&self) -> Result<(), SceneError> {
        let bad = |what: &str| Err(SceneError::Invalid(what.to_string()));
        let range_ok = |r: [f64; 2], lo: f64, hi: f64| {
            r[0].is_finite() && r[1].is_finite() && r[0] <= r[1] && r[0] >= lo && r[1] <= hi
        };
        if self.peppers > 64 {
            return bad("peppers: at most 64");
        }
        if !(0.0..=1.0).contains(&self.occlusion) {
            return bad("occlusion must be within 0..1");
        }
        if !(0.0..=1.2).contains(&self.max_tilt) {
            return bad("max_tilt must be within 0..1.2 rad");
        }
        if !range_ok(self.width, 0.02, 0.3) || !range_ok(self.height, 0.02, 0.3) {
            return bad("width and height must be ordered ranges within 0.02..0.3 m");
        }
        if !range_ok(self.peduncle_radius, 0.001, 0.02) {
            return bad("peduncle_radius must be an ordered range within 0.001..0.02 m");
        }
        if !range_ok(self.peduncle_length, 0.01, 0.15) {
            return bad("peduncle_length must be an ordered range within 0.01..0.15 m");
        }
        let ordered = (0..3).all(|i| {
            self.region.min[i].is_finite()
                && self.region.max[i].is_finite()
                && self.region.min[i] < self.region.max[i]
        });
        if !ordered {
            return bad("region: min must be below max on every axis");
        }
        let spacing_ok = self.plant_spacing.is_finite() && self.plant_spacing > 0.05;
        let setback_ok = self.stem_setback.is_finite() && self.stem_setback >= 0.0;
        let separation_ok = self.min_separation.is_finite() && self.min_separation >= 0.0;
        if !(spacing_ok && setback_ok && separation_ok) {
            return bad("plant_spacing must exceed 0.05 m; stem_setback and min_separation >= 0");
        }
        Ok(())
    }
}

/// Tries per pepper before the generator gives up on keeping fruits apart.
const PLACEMENT_TRIES: usize = 200;

impl Scene {
    /// The plant's rigid parts as capsules, platform frame: every stem and side branch (leaves
    /// are soft and fruit are not the plant's structure). What the noise mode hands the
    /// harvester, and what a campaign checks the perceived plant against.
    pub fn rigid_plant(&self) -> Vec<PlantObstacle> {
        let stems = self.stems.iter().map(|stem| {
            let base = Point3::from(stem.base);
            PlantObstacle {
                from: base,
                to: base + Vector3::z() * stem.height,
                radius: stem.radius,
            }
        });
        let branches = self.branches.iter().map(|branch| PlantObstacle {
            from: Point3::from(branch.from),
            to: Point3::from(branch.to),
            radius: branch.radius,
        });
        stems.chain(branches).collect()
    }

    /// Generates the scene for `seed` and `config`; the same pair always gives the same scene.
    pub fn generate(config: &SceneConfig, seed: u64) -> Result<Scene, SceneError> {
        config.validate()?;
        let mut rng = Pcg64Mcg::seed_from_u64(seed);
        let region = &config.region;
        let stem_x = region.max[0] + config.stem_setback;
        let y_first = region.min[1] - config.plant_spacing;
        let plant_count =
            ((region.max[1] - region.min[1]) / config.plant_spacing).ceil() as usize + 3;
        let top = region.max[2] + 0.4;
        let stems: Vec<Stem> = (0..plant_count)
            .map(|i| Stem {
                base: [
                    stem_x + rng.random_range(-0.02..0.02),
                    y_first + i as f64 * config.plant_spacing + rng.random_range(-0.04..0.04),
                    0.0,
                ],
                height: top + rng.random_range(0.0..0.2),
                radius: rng.random_range(0.008..0.012),
            })
            .collect();

        let mut peppers: Vec<Pepper> = Vec::new();
        let mut branches = Vec::new();
        for _ in 0..config.peppers {
            let mut placed = None;
            for _ in 0..PLACEMENT_TRIES {
                let centre = Point3::new(
                    rng.random_range(region.min[0]..region.max[0]),
                    rng.random_range(region.min[1]..region.max[1]),
                    rng.random_range(region.min[2]..region.max[2]),
                );
                if peppers
                    .iter()
                    .all(|p| (p.centre() - centre).norm() >= config.min_separation)
                {
                    placed = Some(centre);
                    break;
                }
            }
            let Some(centre) = placed else {
                return Err(SceneError::Crowded {
                    peppers: config.peppers,
                    separation: config.min_separation,
                });
            };
            let (pepper, branch) = grow_pepper(&mut rng, config, centre, &stems);
            peppers.push(pepper);
            branches.push(branch);
        }

        let mut leaves = Vec::new();
        for stem in &stems {
            for _ in 0..config.leaves_per_plant {
                leaves.push(leaf_on_stem(&mut rng, stem));
            }
        }
        for pepper in &peppers {
            if rng.random_bool(config.occlusion) {
                leaves.push(leaf_before(&mut rng, pepper));
            }
        }
        Ok(Scene {
            seed,
            config: config.clone(),
            stems,
            branches,
            leaves,
            peppers,
        })
    }

    /// Moves every part of the plant row by `by` (platform frame): what the arms see when the
    /// platform drives by `-by`.
    pub fn translate(&mut self, by: &Vector3<f64>) {
        let shift = |p: &mut [f64; 3]| {
            for (v, d) in p.iter_mut().zip(by.iter()) {
                *v += d;
            }
        };
        for stem in &mut self.stems {
            shift(&mut stem.base);
        }
        for branch in &mut self.branches {
            shift(&mut branch.from);
            shift(&mut branch.to);
        }
        for leaf in &mut self.leaves {
            leaf.pose.translation.vector += by;
        }
        for pepper in &mut self.peppers {
            pepper.pose.translation.vector += by;
            pepper.peduncle.iter_mut().for_each(shift);
        }
    }

    /// Writes the scene as TOML.
    pub fn save(&self, path: &Path) -> Result<(), SceneError> {
        let text = toml::to_string(self).map_err(|e| SceneError::Invalid(e.to_string()))?;
        std::fs::write(path, text).map_err(|error| SceneError::Io {
            path: path.display().to_string(),
            error,
        })
    }

    /// Reads a scene written by [`Scene::save`] and checks it.
    pub fn load(path: &Path) -> Result<Scene, SceneError> {
        let text = std::fs::read_to_string(path).map_err(|error| SceneError::Io {
            path: path.display().to_string(),
            error,
        })?;
        Scene::from_toml(&text).map_err(|e| match e {
            SceneError::Parse { message, .. } => SceneError::Parse {
                path: path.display().to_string(),
                message,
            },
            other => other,
        })
    }

    /// Parses and checks a scene from TOML text.
    pub fn from_toml(text: &str) -> Result<Scene, SceneError> {
        let scene: Scene = toml::from_str(text).map_err(|e| SceneError::Parse {
            path: "<text>".into(),
            message: e.message().to_string(),
        })?;
        scene.validate()?;
        Ok(scene)
    }

    /// Checks that every shape is usable (finite, positive sizes, peduncles with two points).
    pub fn validate(&self) -> Result<(), SceneError> {
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        for (i, p) in self.peppers.iter().enumerate() {
            let ok = p.shape.is_valid()
                && p.peduncle.len() >= 2
                && p.peduncle.iter().all(|q| finite(q))
                && p.peduncle_radius > 0.0
                && finite(p.pose.translation.vector.as_slice());
            if !ok {
                return Err(SceneError::UnusablePart {
                    part: ScenePart::Pepper,
                    index: i,
                });
            }
        }
        for (i, s) in self.stems.iter().enumerate() {
            if !(s.radius > 0.0 && s.height > 0.0 && finite(&s.base)) {
                return Err(SceneError::UnusablePart {
                    part: ScenePart::Stem,
                    index: i,
                });
            }
        }
        for (i, b) in self.branches.iter().enumerate() {
            if !(b.radius > 0.0 && finite(&b.from) && finite(&b.to)) {
                return Err(SceneError::UnusablePart {
                    part: ScenePart::Branch,
                    index: i,
                });
            }
        }
        for (i, l) in self.leaves.iter().enumerate() {
            if !(l.half_length > 0.0 && l.half_width > 0.0) {
                return Err(SceneError::UnusablePart {
                    part: ScenePart::Leaf,
                    index: i,
                });
            }
        }
        Ok(())
    }
}

/// A fruit at `centre`, tilted and sized at random, with its peduncle and the branch that joins it
/// to the nearest stem.
fn grow_pepper(
    rng: &mut impl Rng,
    config: &SceneConfig,
    centre: Point3<f64>,
    stems: &[Stem],
) -> (Pepper, Branch) {
    let half_width = uniform(rng, config.width) / 2.0;
    let shape = Superellipsoid {
        a: half_width * rng.random_range(0.95..1.05),
        b: half_width * rng.random_range(0.95..1.05),
        c: uniform(rng, config.height) / 2.0,
        e1: rng.random_range(0.35..0.7),
        e2: rng.random_range(0.6..1.0),
    };
    // Combined tilt uniform in [0, max_tilt] about a random horizontal axis, then any yaw.
    let tilt = rng.random_range(0.0..=config.max_tilt);
    let heading = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
    let tilt_axis = Unit::new_normalize(Vector3::new(heading.cos(), heading.sin(), 0.0));
    let yaw = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
    let rotation = UnitQuaternion::from_axis_angle(&tilt_axis, tilt)
        * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw);
    let pose = Isometry3::from_parts(Translation3::from(centre.coords), rotation);

    // Peduncle: leaves the fruit top along the fruit axis, bends towards vertical (gravity hangs
    // the fruit) and ends at the branch; a quadratic Bézier sampled at 8 points.
    let axis = rotation * Vector3::z();
    let length = uniform(rng, config.peduncle_length);
    let start = centre + axis * shape.c * 0.92;
    let bend = start + axis * (length * 0.5);
    let end = bend + (Vector3::z() * 0.6 + axis * 0.4).normalize() * (length * 0.5);
    let peduncle: Vec<[f64; 3]> = (0..8)
        .map(|i| {
            let t = i as f64 / 7.0;
            let p = start.coords * (1.0 - t) * (1.0 - t)
                + bend.coords * 2.0 * t * (1.0 - t)
                + end.coords * t * t;
            [p.x, p.y, p.z]
        })
        .collect();

    let nearest = stems
        .iter()
        .min_by(|a, b| {
            let da = (a.base[1] - end.y).abs();
            let db = (b.base[1] - end.y).abs();
            da.total_cmp(&db)
        })
        .expect("the row always has stems");
    let branch = Branch {
        from: [
            nearest.base[0],
            nearest.base[1],
            end.z + rng.random_range(0.03..0.08),
        ],
        to: [end.x, end.y, end.z],
        radius: rng.random_range(0.005..0.007),
    };
    let green = rng.random_range(0.18..0.32) as f32;
    let pepper = Pepper {
        pose,
        shape,
        peduncle,
        peduncle_radius: uniform(rng, config.peduncle_radius),
        colour: [green * 0.35, green, green * 0.12],
    };
    (pepper, branch)
}

fn leaf_colour(rng: &mut impl Rng) -> [f32; 3] {
    let g = rng.random_range(0.08..0.2) as f32;
    [
        g * rng.random_range(0.3..0.6) as f32,
        g,
        g * rng.random_range(0.1..0.3) as f32,
    ]
}

/// A leaf on a petiole off the stem, at a random height and heading, drooping.
fn leaf_on_stem(rng: &mut impl Rng, stem: &Stem) -> Leaf {
    let height = rng.random_range(0.15..stem.height);
    let heading = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
    let half_length = rng.random_range(0.04..0.08);
    let out = Vector3::new(heading.cos(), heading.sin(), 0.0);
    let centre = Point3::new(stem.base[0], stem.base[1], height) + out * (half_length + 0.02);
    let droop = rng.random_range(0.2..0.9);
    let rotation = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), heading)
        * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), droop)
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), rng.random_range(-0.4..0.4));
    Leaf {
        pose: Isometry3::from_parts(Translation3::from(centre.coords), rotation),
        half_length,
        half_width: half_length * rng.random_range(0.4..0.6),
        colour: leaf_colour(rng),
    }
}

/// A leaf hanging between a pepper and the robot, covering part of the fruit from the front.
fn leaf_before(rng: &mut impl Rng, pepper: &Pepper) -> Leaf {
    let centre = pepper.centre()
        + Vector3::new(
            -(pepper.shape.a.max(pepper.shape.b) + rng.random_range(0.015..0.04)),
            rng.random_range(-0.05..0.05),
            rng.random_range(-0.03..0.05),
        );
    let half_length = rng.random_range(0.04..0.07);
    // Roughly facing the robot (normal along -x), tipped at random.
    let rotation =
        UnitQuaternion::from_axis_angle(
            &Vector3::y_axis(),
            std::f64::consts::FRAC_PI_2 + rng.random_range(-0.5..0.5),
        ) * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), rng.random_range(-1.5..1.5));
    Leaf {
        pose: Isometry3::from_parts(Translation3::from(centre.coords), rotation),
        half_length,
        half_width: half_length * rng.random_range(0.4..0.6),
        colour: leaf_colour(rng),
    }
}
