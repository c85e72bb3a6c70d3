//! The perceived plant: the stems and branches the palm cameras have seen, kept as a sparse voxel
//! map in the platform frame and handed to the collision world as obstacles, so that every plan
//! goes around what the robot has seen of the plant and nothing it was told.
//!
//! Why voxels under the fitted stems: a look sees a stem's near surface in pieces (leaves cut
//! it, the frame's edge cuts it, a branch crosses it), and the pieces of several looks from
//! several viewpoints must add up, be cleared where a later look sees through them and age out
//! one by one. A voxel map does each of these per cell and needs no model of how stems join.
//! Each cell keeps its points' moments, and the planner gets the straight runs of cells fitted
//! as capsules about the stems' axes ([`stems`]) and the cells no run takes merged into
//! vertical runs, all inflated by the margin, as one compound shape per tile of the row. Exact
//! distances to those shapes keep `check_motion`'s proof: a `Free` answer holds for the whole
//! segment, however thin a stem is.
//!
//! Each look ([`PlantMap::integrate`]):
//! 1. *clears* every cell a camera of this look sees through: its whole footprint in the image
//!    reads depth beyond the cell (a leaf that moved, a fruit that was cut, a false stem);
//! 2. *adds* the stem pixels: masks without their regions too wide for a stem (foliage the
//!    segmenter took for stem, [`thin`]), without the pixels they spill onto past the stem's
//!    edge (a leaf or plant behind it, a leaf in front, [`spill`]) and without the strips
//!    painted on a leaf or fruit (the same surface on both sides, [`painted`]), eroded,
//!    back-projected through depth (pixels on a depth edge are flying pixels and dropped), each
//!    hit extended behind the surface by the stem's assumed thickness; a new cell needs a few
//!    pixels, an old one is refreshed by any;
//! 3. *filters the robot out*: no cell whose centre lies on the arms, tools, platform or bin at
//!    the look's joint state (the caller's test) enters;
//! 4. *ages and bounds*: cells not seen for `max_age` leave, and beyond `max_cells` the least
//!    recently seen go first.
//!
//! [`PlantMap::obstacles`] leaves out every cell inside the caller's keep-out zones (the target's
//! own fruit and peduncle, which the tools must reach).

mod look;
mod painted;
mod shapes;
mod spill;
mod stems;
mod thin;

use std::collections::HashMap;

use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::hal::RgbdFrame;
use crate::perception::yolo::Mask;

use stems::Points;

pub use shapes::{KeepOut, PlantShape};
pub use stems::StemSegment;

/// How the plant map is built and handed to the planner.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlantOptions {
    /// Cell edge, m. Stems are 1 to 2 cm thick, side shoots 6 to 14 mm.
    pub cell: f64,
    /// Inflation of every cell in the planner's world, m (the clearance an arm keeps from a seen
    /// stem, on top of the cell itself, which already reaches up to a cell beyond the surface).
    /// Measured over 40 full-perception trials, 8 mm kept 57.5 % of the peppers, 4 mm 80 %.
    pub margin: f64,
    /// Depth a seen stem surface is assumed to extend behind itself along the ray, m (the back
    /// of a stem is never seen from one side). None by default: the arms come from the camera's
    /// side, the surface's cell already holds up to a cell of depth, and 1 cm more cost 10
    /// points of success over 40 full-perception trials.
    pub thickness: f64,
    /// Pixels of one look a new cell needs (fewer are noise).
    pub min_pixels: usize,
    /// Mask erosion, px (mask edges mix stem and background depth).
    pub erosion_px: u32,
    /// Mask regions wider than this are foliage the segmenter took for stem and are left out,
    /// m (stems are at most 2.4 cm thick, a leaf seen face-on 3 cm or more wide).
    pub max_stem_width: f64,
    /// A pixel whose depth differs from a neighbour's by more than this sits on a depth edge and
    /// is dropped, m; so is a mask pixel reading this much beyond the nearest depth its mask
    /// reads within half `max_stem_width` of it, or short of the farthest, where the surface
    /// it reads runs on off the mask (it sees past the stem's edge; see [`spill`]).
    pub edge_jump: f64,
    /// A stem-mask pixel is painted on a surface, and dropped, when the first pixels off the
    /// mask on both sides across it read within this of its own depth, m (a leaf's vein or a
    /// fruit's flank taken for stem; see [`painted`]). Zero keeps every such pixel.
    pub painted_within: f64,
    /// Stem pixels farther than this from the camera are ignored, m (depth noise grows with
    /// range, and nothing that far is in the arms' way).
    pub max_range: f64,
    /// A cell counts as seen through when its footprint reads depth this far beyond it, m.
    pub see_through: f64,
    /// A view whose stem pixels cover more than this share of the frame is refused (no plant
    /// fills a palm camera's view; a segmenter that says so is wrong), 0..1.
    pub max_stem_share: f64,
    /// Cells not seen again for this long leave the map, s.
    pub max_age: f64,
    /// The most cells the map keeps; the least recently seen go first.
    pub max_cells: usize,
    /// Side of the square tiles (x, y) that group the cells into one collision shape each, m.
    pub tile: f64,
    /// Hand the planner the cells fitted as stem segments (capsules about the stems' axes,
    /// see [`stems`]), the cells none took as boxes; else every cell a box.
    pub fit_stems: bool,
}

impl Default for PlantOptions {
    fn default() -> Self {
        PlantOptions {
            cell: 0.01,
            margin: 0.004,
            thickness: 0.0,
            min_pixels: 3,
            erosion_px: 1,
            max_stem_width: 0.03,
            edge_jump: 0.02,
            painted_within: 0.005,
            max_range: 0.9,
            see_through: 0.03,
            max_stem_share: 0.4,
            max_age: 300.0,
            max_cells: 20_000,
            tile: 0.2,
            fit_stems: true,
        }
    }
}

/// Why a look or the options were refused. The map is unchanged by a refused look.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum PlantError {
    /// An option is out of range.
    #[error("plant option `{name}` must be {need} (got {value})")]
    Option {
        /// The option's field name.
        name: &'static str,
        /// What it must be.
        need: &'static str,
        /// What it was.
        value: f64,
    },
    /// A frame's depth buffer does not match its intrinsics.
    #[error("camera `{camera}`: depth has {got} pixels, the intrinsics say {want}")]
    FrameSize {
        /// The camera's name.
        camera: String,
        /// Pixels in the depth buffer.
        got: usize,
        /// Pixels the intrinsics describe.
        want: usize,
    },
    /// A frame's camera pose or depth scale is not finite (no pose, or a broken one).
    #[error("camera `{camera}`: no usable camera pose or depth scale")]
    NoPose {
        /// The camera's name.
        camera: String,
    },
    /// A view's stem masks cover more of the frame than a plant can.
    #[error("camera `{camera}`: stems cover {share:.0} % of the frame, more than a plant can")]
    ImplausibleMask {
        /// The camera's name.
        camera: String,
        /// The share covered, %.
        share: f64,
    },
}

/// One camera's frame and its stem masks, for one look.
#[derive(Debug, Clone, Copy)]
pub struct StemView<'a> {
    /// The camera's name (for errors).
    pub camera: &'a str,
    /// The frame, with its depth and the optical frame's pose in the platform frame.
    pub frame: &'a RgbdFrame,
    /// Stem and branch masks found on it.
    pub masks: &'a [&'a Mask],
}

/// What one look changed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct LookUpdate {
    /// Cells new to the map.
    pub added: usize,
    /// Cells seen again.
    pub refreshed: usize,
    /// Cells a camera saw through.
    pub cleared: usize,
    /// Cells not seen for too long.
    pub aged: usize,
    /// Cells dropped to stay within the bound.
    pub evicted: usize,
    /// Candidate cells left out because the robot is there.
    pub on_robot: usize,
    /// Stem pixels used.
    pub pixels: usize,
}

/// A cell's integer coordinates: its centre is `(key + 0.5) * cell`.
type Key = [i32; 3];

/// What the map knows of one cell.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Cell {
    /// When a look last saw a stem in it, s.
    last_seen: f64,
    /// Every stem point that fell in it, over all its looks.
    points: Points,
}

/// The perceived plant.
#[derive(Debug, Clone)]
pub struct PlantMap {
    options: PlantOptions,
    cells: HashMap<Key, Cell>,
}

impl PlantMap {
    /// An empty map; refuses options out of range.
    pub fn new(options: PlantOptions) -> Result<PlantMap, PlantError> {
        let positive = [
            ("cell", options.cell),
            ("max_range", options.max_range),
            ("see_through", options.see_through),
            ("max_age", options.max_age),
            ("tile", options.tile),
            ("edge_jump", options.edge_jump),
            ("max_stem_width", options.max_stem_width),
        ];
        for (name, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(PlantError::Option {
                    name,
                    need: "a positive number",
                    value,
                });
            }
        }
        for (name, value) in [
            ("margin", options.margin),
            ("thickness", options.thickness),
            ("painted_within", options.painted_within),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(PlantError::Option {
                    name,
                    need: "zero or more",
                    value,
                });
            }
        }
        if !(options.max_stem_share > 0.0 && options.max_stem_share <= 1.0) {
            return Err(PlantError::Option {
                name: "max_stem_share",
                need: "in (0, 1]",
                value: options.max_stem_share,
            });
        }
        if options.max_cells == 0 || options.min_pixels == 0 {
            return Err(PlantError::Option {
                name: if options.max_cells == 0 {
                    "max_cells"
                } else {
                    "min_pixels"
                },
                need: "at least 1",
                value: 0.0,
            });
        }
        if options.tile < options.cell {
            return Err(PlantError::Option {
                name: "tile",
                need: "at least one cell",
                value: options.tile,
            });
        }
        Ok(PlantMap {
            options,
            cells: HashMap::new(),
        })
    }

    /// The options it was built with.
    pub fn options(&self) -> &PlantOptions {
        &self.options
    }

    /// Number of cells held.
    pub fn len(&self) -> usize {
        self.cells.len()
    }

    /// Whether no cell is held.
    pub fn is_empty(&self) -> bool {
        self.cells.is_empty()
    }

    /// Forgets everything (after the platform drives: the map is in the platform frame).
    pub fn clear(&mut self) {
        self.cells.clear();
    }

    /// Every cell's centre, platform frame, m.
    pub fn centres(&self) -> impl Iterator<Item = Point3<f64>> + '_ {
        self.cells.keys().map(|k| self.centre(k))
    }

    /// Folds one look into the map at time `now` (s). `on_robot(point, within)` says whether a
    /// platform-frame point lies within `within` metres of the robot (arms at the look's joint
    /// state, tools, platform, bin). A look with a bad view is refused whole.
    pub fn integrate(
        &mut self,
        views: &[StemView<'_>],
        now: f64,
        on_robot: impl Fn(&Point3<f64>, f64) -> bool,
    ) -> Result<LookUpdate, PlantError> {
        for view in views {
            look::validate(view, &self.options)?;
        }
        let mut update = LookUpdate::default();
        let mut hits: HashMap<Key, Points> = HashMap::new();
        for view in views {
            let eye = Point3::from(view.frame.camera_pose.translation.vector);
            update.pixels += look::stem_points(view, &self.options, |p| {
                hits.entry(self.key(&p)).or_default().add(&p, &eye);
            });
        }
        // Cleared first, so a cell this look sees as stem in one camera and through in the other
        // stays: conflicting evidence keeps the obstacle.
        let cleared: Vec<Key> = self
            .cells
            .keys()
            .filter(|k| !hits.contains_key(*k))
            .filter(|k| {
                let centre = self.centre(k);
                views
                    .iter()
                    .any(|v| look::sees_through(v, &centre, &self.options))
            })
            .copied()
            .collect();
        for k in &cleared {
            self.cells.remove(k);
        }
        update.cleared = cleared.len();
        // Within half a cell's diagonal of the robot, a cell may hold a point of the robot.
        let robot_pad = self.options.cell * 3f64.sqrt() / 2.0;
        for (key, points) in hits {
            if let Some(cell) = self.cells.get_mut(&key) {
                cell.last_seen = now;
                cell.points.merge(&points);
                update.refreshed += 1;
            } else if points.count() >= self.options.min_pixels {
                if on_robot(&self.centre(&key), robot_pad) {
                    update.on_robot += 1;
                    continue;
                }
                self.cells.insert(
                    key,
                    Cell {
                        last_seen: now,
                        points,
                    },
                );
                update.added += 1;
            }
        }
        let before = self.cells.len();
        let max_age = self.options.max_age;
        self.cells.retain(|_, c| now - c.last_seen <= max_age);
        update.aged = before - self.cells.len();
        update.evicted = self.evict_beyond_bound();
        Ok(update)
    }

    /// Drops the least recently seen cells beyond `max_cells`; returns how many.
    fn evict_beyond_bound(&mut self) -> usize {
        let excess = self.cells.len().saturating_sub(self.options.max_cells);
        if excess == 0 {
            return 0;
        }
        let mut by_age: Vec<(f64, Key)> =
            self.cells.iter().map(|(k, c)| (c.last_seen, *k)).collect();
        by_age.select_nth_unstable_by(excess - 1, |a, b| a.0.total_cmp(&b.0));
        for (_, k) in &by_age[..excess] {
            self.cells.remove(k);
        }
        excess
    }

    /// The map as collision shapes, leaving out every cell whose centre lies in a keep-out zone:
    /// with [`PlantOptions::fit_stems`], the segments fitted to the cells as capsules and the
    /// cells none took as boxes; else every cell a box.
    pub fn obstacles(&self, keep_out: &[KeepOut]) -> Vec<PlantShape> {
        let kept = self.kept(keep_out);
        if !self.options.fit_stems {
            return shapes::build(kept.iter().map(|(k, _)| *k), &[], &self.options);
        }
        let (segments, left) = self.fit(&kept);
        shapes::build(left.iter().map(|&i| kept[i].0), &segments, &self.options)
    }

    /// The stem segments fitted to the cells outside the keep-out zones (whatever
    /// [`PlantOptions::fit_stems`] says), platform frame.
    pub fn stems(&self, keep_out: &[KeepOut]) -> Vec<StemSegment> {
        self.fit(&self.kept(keep_out)).0
    }

    /// The cells whose centres lie outside every keep-out zone, in key order (the fit samples
    /// them by index, and the map's hash order differs from run to run).
    fn kept(&self, keep_out: &[KeepOut]) -> Vec<(Key, Points)> {
        let mut kept: Vec<(Key, Points)> = self
            .cells
            .iter()
            .filter(|(k, _)| {
                let c = self.centre(k);
                !keep_out.iter().any(|z| z.contains(&c))
            })
            .map(|(k, c)| (*k, c.points))
            .collect();
        kept.sort_unstable_by_key(|(k, _)| *k);
        kept
    }

    fn fit(&self, kept: &[(Key, Points)]) -> (Vec<StemSegment>, Vec<usize>) {
        let cells: Vec<(Point3<f64>, Points)> =
            kept.iter().map(|(k, p)| (self.centre(k), *p)).collect();
        stems::fit(&cells, self.options.cell)
    }

    fn key(&self, p: &Point3<f64>) -> Key {
        let k = |v: f64| (v / self.options.cell).floor() as i32;
        [k(p.x), k(p.y), k(p.z)]
    }

    fn centre(&self, k: &Key) -> Point3<f64> {
        let c = self.options.cell;
        Point3::from(Vector3::new(k[0] as f64, k[1] as f64, k[2] as f64).add_scalar(0.5) * c)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn options_out_of_range_are_refused_with_their_name() {
        for (options, name) in [
            (
                PlantOptions {
                    cell: 0.0,
                    ..PlantOptions::default()
                },
                "cell",
            ),
            (
                PlantOptions {
                    margin: f64::NAN,
                    ..PlantOptions::default()
                },
                "margin",
            ),
            (
                PlantOptions {
                    max_cells: 0,
                    ..PlantOptions::default()
                },
                "max_cells",
            ),
            (
                PlantOptions {
                    max_stem_share: 1.5,
                    ..PlantOptions::default()
                },
                "max_stem_share",
            ),
        ] {
            match PlantMap::new(options) {
                Err(PlantError::Option { name: got, .. }) => assert_eq!(got, name),
                other => panic!("{name}: {other:?}"),
            }
        }
    }

    #[test]
    fn the_bound_evicts_the_least_recently_seen_cells() {
        let mut map = PlantMap::new(PlantOptions {
            max_cells: 3,
            ..PlantOptions::default()
        })
        .unwrap();
        for (i, seen) in [5.0, 1.0, 4.0, 2.0, 3.0].into_iter().enumerate() {
            map.cells.insert(
                [i as i32, 0, 0],
                Cell {
                    last_seen: seen,
                    points: Points::default(),
                },
            );
        }
        assert_eq!(map.evict_beyond_bound(), 2);
        let mut left: Vec<f64> = map.cells.values().map(|c| c.last_seen).collect();
        left.sort_by(f64::total_cmp);
        assert_eq!(left, [3.0, 4.0, 5.0]);
    }
}
