//! Path shortcutting that keeps validity: a greedy pass that joins each waypoint to the furthest
//! later one it sees directly, then seeded random shortcuts between points inside segments, each
//! taken only if its segment is proven free and it lowers the path's cost.

use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;

use super::ArmSpace;
use crate::robot::Joints;

/// The cost of a path under the planners' objective: joint distance plus `lambda` times the
/// tool centre point's travel between waypoints.
pub fn path_cost(space: &ArmSpace, path: &[Joints], lambda: f64) -> f64 {
    path.windows(2)
        .map(|w| {
            (w[1] - w[0]).norm()
                + lambda * (space.tool_position(&w[1]) - space.tool_position(&w[0])).norm()
        })
        .sum()
}

/// A shorter valid path with the same ends: `attempts` random shortcuts after the greedy pass.
pub fn shortcut(
    space: &ArmSpace,
    path: &[Joints],
    lambda: f64,
    attempts: usize,
    seed: u64,
) -> Vec<Joints> {
    if path.len() <= 2 {
        return path.to_vec();
    }
    // Greedy: from each kept waypoint, jump to the furthest one in direct view.
    let mut greedy = vec![path[0]];
    let mut i = 0;
    while i + 1 < path.len() {
        let reach = (i + 1..path.len())
            .rev()
            .find(|&j| j == i + 1 || space.segment_free(&path[i], &path[j]))
            .expect("the next waypoint is always in view");
        greedy.push(path[reach]);
        i = reach;
    }
    // Random: join two points inside segments when that is free and cheaper.
    let mut path = greedy;
    let mut rng = Pcg64Mcg::seed_from_u64(seed);
    for _ in 0..attempts {
        if path.len() <= 2 {
            break;
        }
        let a = rng.random_range(0..path.len() - 1);
        let b = rng.random_range(0..path.len() - 1);
        let (a, b) = (a.min(b), a.max(b));
        if b <= a {
            continue;
        }
        let (ta, tb) = (rng.random::<f64>(), rng.random::<f64>());
        let pa = path[a] + (path[a + 1] - path[a]) * ta;
        let pb = path[b] + (path[b + 1] - path[b]) * tb;
        let old = {
            let mut piece = vec![pa];
            piece.extend_from_slice(&path[a + 1..=b]);
            piece.push(pb);
            path_cost(space, &piece, lambda)
        };
        let new = path_cost(space, &[pa, pb], lambda);
        if new + 1e-9 < old && space.segment_free(&pa, &pb) {
            let mut next = path[..=a].to_vec();
            next.push(pa);
            next.push(pb);
            next.extend_from_slice(&path[b + 1..]);
            next.dedup_by(|x, y| (*x - *y).norm() < 1e-12);
            path = next;
        }
    }
    path
}
