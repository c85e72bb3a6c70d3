//! Continuous collision checking of a straight joint-space segment by conservative advancement.
//!
//! Guarantee: a joint move `dq` displaces any point of a body by at most `sum_i reach[i] |dq[i]|`,
//! where `reach[i]` bounds the distance from joint `i`'s axis to the body in every configuration;
//! relative to another body of the same arm, only the joints between the two count.
//! At each step the exact distance `d` of every checked pair is known, so the arms may advance
//! until the pair's combined displacement bound equals `d - clearance`, and no configuration in
//! between can bring that pair closer than `clearance`. A [`MotionCheck::Free`] answer is
//! therefore exact for obstacles of any thickness, however thin: nothing is sampled. Pairs closer
//! than `clearance + CONTACT_TOLERANCE` are reported as a collision, so a `Collision` answer may be
//! a near miss within that tolerance (0.1 mm), never a missed hit.

use std::cell::Cell;
use std::ops::ControlFlow;

use super::world::{CollisionWorld, Part, Side};
use crate::robot::{DOF, Joints};

/// Separations below this (beyond the requested clearance) count as contact, m.
pub const CONTACT_TOLERANCE: f64 = 1e-4;

/// Steps allowed before a segment that creeps along a grazing contact is declared in collision.
const MAX_STEPS: usize = 100_000;

/// Outcome of a segment check.
#[derive(Debug, Clone, PartialEq)]
pub enum MotionCheck {
    /// Every configuration on the segment keeps every pair at least `clearance` apart.
    Free {
        /// Distance queries the proof needed.
        steps: usize,
    },
    /// Some pair comes within `clearance` (+ tolerance) of touching.
    Collision {
        /// Position along the segment, 0 at the start and 1 at the end, where the pair was found
        /// too close.
        fraction: f64,
        /// First part of the offending pair.
        a: Part,
        /// Second part.
        b: Part,
    },
}

impl MotionCheck {
    /// Whether the segment is free.
    pub fn is_free(&self) -> bool {
        matches!(self, MotionCheck::Free { .. })
    }
}

impl CollisionWorld {
    /// The most a joint deviation `dq` of arm `arm` can displace any point of that arm, m (the
    /// bound conservative advancement uses). Panics if the arm does not exist.
    pub fn displacement_bound(&self, arm: usize, dq: &Joints) -> f64 {
        self.arms[arm]
            .bodies
            .iter()
            .map(|b| (0..DOF).map(|i| b.reach[i] * dq[i].abs()).sum::<f64>())
            .fold(0.0, f64::max)
    }

    /// Checks the straight segment from `from` to `to` (one configuration per arm, all arms
    /// moving together) against every checked pair with the given `clearance`, m.
    pub fn check_motion(&self, from: &[Joints], to: &[Joints], clearance: f64) -> MotionCheck {
        assert_eq!(
            from.len(),
            to.len(),
            "segment ends need one configuration per arm"
        );
        for end in [from, to] {
            if let Some(part) = self.invalid_joint(end) {
                return MotionCheck::Collision {
                    fraction: 0.0,
                    a: part.clone(),
                    b: part,
                };
            }
        }
        let delta: Vec<Joints> = from.iter().zip(to).map(|(a, b)| b - a).collect();
        // Per body, prefix sums of its displacement bound over the segment: entry k bounds the
        // motion joints 1..=k cause, entry DOF the whole motion.
        let sweep: Vec<Vec<[f64; DOF + 1]>> = self
            .arms
            .iter()
            .zip(&delta)
            .map(|(arm, d)| {
                arm.bodies
                    .iter()
                    .map(|b| {
                        let mut prefix = [0.0; DOF + 1];
                        for i in 0..DOF {
                            prefix[i + 1] = prefix[i] + b.reach[i] * d[i].abs();
                        }
                        prefix
                    })
                    .collect()
            })
            .collect();
        // Bound on how much closer a pair can get over the segment. Two bodies of one arm move
        // rigidly together under the joints before the nearer one, so only the joints between
        // them count; otherwise both bodies' whole motion does.
        let pair_sweep = |a: Side, b: Side| match (a, b) {
            (Side::Body { arm: x, body: i }, Side::Body { arm: y, body: j }) if x == y => {
                let (near, far) = if i < j { (i, j) } else { (j, i) };
                let first = self.arms[x].bodies[near].joint.map_or(0, |k| k + 1);
                sweep[x][far][DOF] - sweep[x][far][first]
            }
            _ => {
                let whole = |s: Side| match s {
                    Side::Body { arm, body } => sweep[arm][body][DOF],
                    Side::Obstacle(_) => 0.0,
                };
                whole(a) + whole(b)
            }
        };
        let contact = clearance + CONTACT_TOLERANCE;
        let mut t = 0.0;
        let mut limiting = None;
        for step in 0..MAX_STEPS {
            let q: Vec<Joints> = from.iter().zip(&delta).map(|(a, d)| a + d * t).collect();
            let posed = self.pose(&q);
            let advance = Cell::new(1.0 - t);
            // A pair needs an exact distance if its bound is close or would limit the advance.
            let needs_look = |a: Side, b: Side, lb: f64| {
                let s = pair_sweep(a, b);
                lb <= contact || (s > 0.0 && (lb - clearance) / s < advance.get())
            };
            let flow = self.visit(&posed, &needs_look, |a, sa, b, sb, lb| {
                if !needs_look(a, b, lb) {
                    return ControlFlow::Continue(());
                }
                let d = self.distance(a, sa, b, sb, &posed);
                if d <= contact {
                    return ControlFlow::Break((a, sa, b, sb));
                }
                let s = pair_sweep(a, b);
                if s > 0.0 && (d - clearance) / s < advance.get() {
                    advance.set((d - clearance) / s);
                    limiting = Some((a, sa, b, sb));
                }
                ControlFlow::Continue(())
            });
            if let ControlFlow::Break((a, sa, b, sb)) = flow {
                return MotionCheck::Collision {
                    fraction: t,
                    a: self.part(a, sa),
                    b: self.part(b, sb),
                };
            }
            if t + advance.get() >= 1.0 {
                return MotionCheck::Free { steps: step + 1 };
            }
            t += advance.get();
        }
        let (a, sa, b, sb) = limiting.expect("a step limit is only reached while a pair limits");
        MotionCheck::Collision {
            fraction: t,
            a: self.part(a, sa),
            b: self.part(b, sb),
        }
    }
}
