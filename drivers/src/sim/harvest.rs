//! The harvest physics, judged from ground truth: a fruit hangs by a detachable peduncle; a grasp
//! holds it only when the gripper closes around the fruit body; a cut frees it only when the
//! cutter's blades close across the peduncle; a freed fruit either rides in the gripper (and counts
//! as harvested when let go over the bin) or drops.

use nalgebra::{Isometry3, Point3, Translation3};
use serde::{Deserialize, Serialize};

use super::config::HarvestConfig;
use vader_core::scene::Pepper;

/// Where a pepper is in its harvest.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum PepperState {
    /// Hanging from the plant, not held.
    Hanging,
    /// In the gripper, still attached by the peduncle.
    HeldAttached {
        /// Fruit pose in the gripper's TCP frame.
        grip: Isometry3<f64>,
    },
    /// In the gripper, cut free.
    HeldFree {
        /// Fruit pose in the gripper's TCP frame.
        grip: Isometry3<f64>,
    },
    /// Cut free and fallen somewhere other than the bin (lost).
    Dropped {
        /// Where it came to rest.
        pose: Isometry3<f64>,
    },
    /// Released over the bin: harvested.
    Harvested {
        /// Where it came to rest.
        pose: Isometry3<f64>,
    },
}

impl PepperState {
    /// Whether the fruit still hangs from the plant (held or not).
    pub fn attached(&self) -> bool {
        matches!(
            self,
            PepperState::Hanging | PepperState::HeldAttached { .. }
        )
    }

    /// The fruit's pose in the gripper frame, while held.
    pub fn grip(&self) -> Option<Isometry3<f64>> {
        match self {
            PepperState::HeldAttached { grip } | PepperState::HeldFree { grip } => Some(*grip),
            _ => None,
        }
    }
}

/// Something that happened to a pepper.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum HarvestEvent {
    /// The gripper closed around the fruit.
    Grasped {
        /// Pepper index.
        pepper: usize,
    },
    /// The gripper closed but held no fruit; `nearest` says how far off the closest one was.
    GraspMissed {
        /// Closest pepper, if any hangs.
        nearest: Option<usize>,
        /// Its centre's distance from the grasp centre, m.
        distance: f64,
    },
    /// The cutter severed the peduncle.
    Cut {
        /// Pepper index.
        pepper: usize,
        /// Whether the gripper held the fruit at the time.
        held: bool,
    },
    /// The cutter closed without crossing any peduncle within its blades.
    CutMissed {
        /// Closest pepper by peduncle, if any hangs.
        nearest: Option<usize>,
        /// Offset of the blade centre from that peduncle, m.
        offset: f64,
    },
    /// A held, uncut fruit was pulled out of the grip by its peduncle.
    Slipped {
        /// Pepper index.
        pepper: usize,
    },
    /// A free fruit fell outside the bin.
    Dropped {
        /// Pepper index.
        pepper: usize,
    },
    /// A free fruit was let go over the bin.
    Harvested {
        /// Pepper index.
        pepper: usize,
    },
}

/// The grip, if a gripper closing at `tcp` holds `pepper` hanging at `fruit_pose`.
pub fn grasp(
    tcp: &Isometry3<f64>,
    fruit_pose: &Isometry3<f64>,
    rules: &HarvestConfig,
) -> Option<Isometry3<f64>> {
    let grip = tcp.inverse() * fruit_pose;
    let offset = grip.translation.vector;
    let lateral = offset.x.hypot(offset.y);
    (lateral <= rules.grasp_lateral && offset.z.abs() <= rules.grasp_axial).then_some(grip)
}

/// Where the closing blades at `tcp` cross the peduncle centreline `peduncle` (platform frame),
/// as the crossing point in the TCP frame: `Ok` inside the blades' reach, `Err` with the crossing
/// nearest the blade (or the nearest centreline point when the blade plane misses it entirely).
pub fn blade_crossing(
    tcp: &Isometry3<f64>,
    peduncle: &[Point3<f64>],
    rules: &HarvestConfig,
) -> Result<Point3<f64>, Point3<f64>> {
    let local: Vec<Point3<f64>> = peduncle
        .iter()
        .map(|p| tcp.inverse_transform_point(p))
        .collect();
    let inside = |p: &Point3<f64>| {
        p.x.abs() <= rules.blade_half_width && p.z >= -rules.blade_throat && p.z <= rules.blade_tip
    };
    let mut nearest: Option<Point3<f64>> = None;
    // The blades shear in the TCP's x-z plane: look for the centreline crossing y = 0.
    for pair in local.windows(2) {
        let (a, b) = (pair[0], pair[1]);
        if a.y * b.y > 0.0 || a.y == b.y {
            continue;
        }
        let t = a.y / (a.y - b.y);
        let crossing = a + (b - a) * t;
        if inside(&crossing) {
            return Ok(crossing);
        }
        if nearest.is_none_or(|n| crossing.coords.norm() < n.coords.norm()) {
            nearest = Some(crossing);
        }
    }
    Err(nearest.unwrap_or_else(|| {
        *local
            .iter()
            .min_by(|a, b| a.coords.norm().total_cmp(&b.coords.norm()))
            .expect("a peduncle has points")
    }))
}

/// Where a fruit let go at `pose` comes to rest: in the bin when its centre is over the bin's
/// opening, else on the ground below. Returns the resting pose and whether it is in the bin.
pub fn drop_fruit(
    pose: &Isometry3<f64>,
    pepper: &Pepper,
    bin_centre: [f64; 3],
    bin_size: [f64; 3],
    ground_z: f64,
) -> (Isometry3<f64>, bool) {
    let p = pose.translation.vector;
    let over_bin = (p.x - bin_centre[0]).abs() <= bin_size[0] / 2.0
        && (p.y - bin_centre[1]).abs() <= bin_size[1] / 2.0
        && p.z >= bin_centre[2] - bin_size[2] / 2.0;
    let floor = if over_bin {
        bin_centre[2] - bin_size[2] / 2.0
    } else {
        ground_z
    };
    let rest_z = floor + pepper.shape.c.max(pepper.shape.a);
    (
        Isometry3::from_parts(Translation3::new(p.x, p.y, rest_z.min(p.z)), pose.rotation),
        over_bin,
    )
}
