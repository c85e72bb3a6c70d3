//! The map as collision shapes: the fitted stem segments as capsules of their radius plus the
//! margin, the cells left over in vertical runs merged into one box each (stems stand upright,
//! so a stem of 30 cells becomes a handful of boxes), inflated by the margin as round boxes (the
//! exact Minkowski sum of a box and a ball), all grouped by square tiles of the row into one
//! compound shape per tile, so the collision world's bounding boxes prune tiles far from an arm
//! before any distance is computed.

use std::collections::BTreeMap;

use nalgebra::{Isometry3, Point3, Vector3};
use parry3d_f64::shape::SharedShape;

use super::{Key, PlantOptions, StemSegment};

/// A region whose cells never block: the target's fruit or peduncle, which the tools must reach.
/// A capsule (a ball when both ends agree), platform frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KeepOut {
    /// One end of the axis, m.
    pub from: Point3<f64>,
    /// The other end, m.
    pub to: Point3<f64>,
    /// Radius, m.
    pub radius: f64,
}

impl KeepOut {
    /// Whether `p` lies inside.
    pub fn contains(&self, p: &Point3<f64>) -> bool {
        let axis = self.to - self.from;
        let length2 = axis.norm_squared();
        let t = if length2 > 0.0 {
            ((p - self.from).dot(&axis) / length2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        (p - (self.from + axis * t)).norm() <= self.radius
    }
}

/// One tile's cells as a compound shape placed in the platform frame.
#[derive(Clone)]
pub struct PlantShape {
    /// The shape (a compound of round boxes).
    pub shape: SharedShape,
    /// Where it is placed (the tile's corner), platform frame.
    pub pose: Isometry3<f64>,
    /// Cells it holds.
    pub cells: usize,
}

impl std::fmt::Debug for PlantShape {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PlantShape")
            .field("pose", &self.pose.translation.vector)
            .field("cells", &self.cells)
            .finish()
    }
}

/// One tile's cells: column (x, y) -> the column's z indices.
type Columns = BTreeMap<(i32, i32), Vec<i32>>;

/// One tile's contents: its cells' columns and the segments whose middle lies in it.
#[derive(Default)]
struct Tile<'a> {
    columns: Columns,
    segments: Vec<&'a StemSegment>,
}

/// Builds the shapes of `cells` and `segments` (capsules of the segment's radius plus the margin).
pub(super) fn build(
    cells: impl Iterator<Item = Key>,
    segments: &[StemSegment],
    options: &PlantOptions,
) -> Vec<PlantShape> {
    let c = options.cell;
    let per_tile = (options.tile / c).floor().max(1.0) as i32;
    let tile_of = |x: i32, y: i32| (x.div_euclid(per_tile), y.div_euclid(per_tile));
    let mut tiles: BTreeMap<(i32, i32), Tile> = BTreeMap::new();
    for [x, y, z] in cells {
        tiles
            .entry(tile_of(x, y))
            .or_default()
            .columns
            .entry((x, y))
            .or_default()
            .push(z);
    }
    for s in segments {
        let middle = nalgebra::center(&s.from, &s.to);
        let key = |v: f64| (v / c).floor() as i32;
        tiles
            .entry(tile_of(key(middle.x), key(middle.y)))
            .or_default()
            .segments
            .push(s);
    }
    let half = c / 2.0;
    tiles
        .into_iter()
        .map(|((tx, ty), tile)| {
            let corner = Vector3::new((tx * per_tile) as f64 * c, (ty * per_tile) as f64 * c, 0.0);
            let mut parts = Vec::new();
            let mut count = 0;
            for s in tile.segments {
                count += s.cells;
                let local = |p: &Point3<f64>| p - corner;
                parts.push((
                    Isometry3::identity(),
                    SharedShape::capsule(local(&s.from), local(&s.to), s.radius + options.margin),
                ));
            }
            for ((x, y), mut zs) in tile.columns {
                zs.sort_unstable();
                count += zs.len();
                let mut run_start = zs[0];
                for i in 1..=zs.len() {
                    if i < zs.len() && zs[i] == zs[i - 1] + 1 {
                        continue;
                    }
                    let run_end = zs[i - 1];
                    let length = (run_end - run_start + 1) as f64;
                    let centre = Vector3::new(
                        (x as f64 + 0.5) * c,
                        (y as f64 + 0.5) * c,
                        (run_start as f64 + length / 2.0) * c,
                    ) - corner;
                    parts.push((
                        Isometry3::translation(centre.x, centre.y, centre.z),
                        SharedShape::round_cuboid(half, half, length * half, options.margin),
                    ));
                    if i < zs.len() {
                        run_start = zs[i];
                    }
                }
            }
            PlantShape {
                shape: SharedShape::compound(parts),
                pose: Isometry3::translation(corner.x, corner.y, corner.z),
                cells: count,
            }
        })
        .collect()
}
