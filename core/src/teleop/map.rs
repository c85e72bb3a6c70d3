//! How a GELLO leader arm's servo readings become the follower's joint angles: the map is data
//! (offsets, signs, the gripper trigger's range), found once by [`calibrate`] and kept in a file.
//!
//! A joint is `(raw - offset) * sign`. The offsets are multiples of pi/2 (the servo horns are
//! mounted at quarter turns); a servo's absolute reading can come back a whole turn off after a
//! power cycle, so [`JointMap::resolve_near`] shifts each offset by whole turns to land the arm
//! nearest a known start pose.

use std::f64::consts::{FRAC_PI_2, TAU};

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::robot::{DOF, Joints};

/// The gripper trigger of a leader: one servo whose angle maps linearly to 0 (open) .. 1 (closed).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Trigger {
    /// The trigger servo's id.
    pub id: u8,
    /// Its reading fully released, degrees.
    pub open_deg: f64,
    /// Its reading fully squeezed, degrees.
    pub close_deg: f64,
}

impl Trigger {
    /// How far the trigger is squeezed, 0..=1, from its servo's reading in rad.
    pub fn squeeze(&self, raw: f64) -> f64 {
        let span = self.close_deg - self.open_deg;
        if span.abs() < 1e-9 {
            return 0.0;
        }
        ((raw.to_degrees() - self.open_deg) / span).clamp(0.0, 1.0)
    }
}

/// One leader arm's map from servo readings to follower joints.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointMap {
    /// The servo id of each joint, joint 1 first.
    pub ids: [u8; DOF],
    /// Subtracted from each reading, rad (multiples of pi/2, up to whole turns).
    pub offsets: [f64; DOF],
    /// +1 or -1: whether the servo turns the way the follower's joint does.
    pub signs: [f64; DOF],
    /// The gripper trigger, if the leader has one.
    pub trigger: Option<Trigger>,
}

/// Why a map or a calibration cannot be used.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum MapError {
    /// A sign other than +1 or -1.
    #[error("joint {joint}: sign {sign} is neither 1 nor -1")]
    Sign {
        /// 1-based joint.
        joint: usize,
        /// The sign given.
        sign: f64,
    },
    /// An offset that is not a multiple of pi/2.
    #[error("joint {joint}: offset {offset} rad is not a multiple of pi/2")]
    Offset {
        /// 1-based joint.
        joint: usize,
        /// The offset given.
        offset: f64,
    },
    /// The same servo twice.
    #[error("servo id {0} is mapped to two joints")]
    DuplicateId(u8),
    /// A reading that is not a number.
    #[error("joint {joint}: reading {value} is not a finite angle")]
    Reading {
        /// 1-based joint.
        joint: usize,
        /// The servo angle read, rad.
        value: f64,
    },
    /// The leader is too far from the calibration pose for any quarter-turn offset to fit.
    #[error(
        "joint {joint}: the reading is {error:.2} rad from the calibration pose at the best quarter-turn offset; put the leader in the pose and calibrate again"
    )]
    Misfit {
        /// 1-based joint.
        joint: usize,
        /// The residual, rad.
        error: f64,
    },
}

/// How far a calibration reading may be from the pose it is taken in, rad.
pub const CALIBRATION_TOLERANCE: f64 = 0.3;

impl JointMap {
    /// Checks the map's data.
    pub fn validate(&self) -> Result<(), MapError> {
        for (j, (&sign, &offset)) in self.signs.iter().zip(&self.offsets).enumerate() {
            if sign != 1.0 && sign != -1.0 {
                return Err(MapError::Sign { joint: j + 1, sign });
            }
            let quarters = offset / FRAC_PI_2;
            if !offset.is_finite() || (quarters - quarters.round()).abs() > 1e-6 {
                return Err(MapError::Offset {
                    joint: j + 1,
                    offset,
                });
            }
        }
        let mut ids: Vec<u8> = self.ids.to_vec();
        ids.extend(self.trigger.map(|t| t.id));
        ids.sort_unstable();
        if let Some(w) = ids.windows(2).find(|w| w[0] == w[1]) {
            return Err(MapError::DuplicateId(w[0]));
        }
        Ok(())
    }

    /// The follower joints for the leader's readings, rad.
    pub fn joints(&self, raw: &[f64; DOF]) -> Result<Joints, MapError> {
        let mut q = Joints::zeros();
        for j in 0..DOF {
            if !raw[j].is_finite() {
                return Err(MapError::Reading {
                    joint: j + 1,
                    value: raw[j],
                });
            }
            q[j] = (raw[j] - self.offsets[j]) * self.signs[j];
        }
        Ok(q)
    }

    /// Shifts each offset by whole turns so the readings map nearest `start` (the pose the
    /// leader is known to be in).
    pub fn resolve_near(&mut self, raw: &[f64; DOF], start: &Joints) -> Result<(), MapError> {
        let q = self.joints(raw)?;
        for j in 0..DOF {
            let turns = ((q[j] - start[j]) / TAU).round();
            // q = (raw - offset) * sign, so moving q by -turns*TAU moves the offset by sign*turns*TAU.
            self.offsets[j] += self.signs[j] * turns * TAU;
        }
        Ok(())
    }
}

/// Finds each joint's quarter-turn offset from readings taken with the leader held in a known
/// pose (GELLO's calibration routine: every multiple of pi/2 within two turns is tried).
pub fn calibrate(
    ids: [u8; DOF],
    signs: [f64; DOF],
    trigger: Option<Trigger>,
    raw: &[f64; DOF],
    pose: &Joints,
) -> Result<JointMap, MapError> {
    let mut offsets = [0.0; DOF];
    for j in 0..DOF {
        if !raw[j].is_finite() {
            return Err(MapError::Reading {
                joint: j + 1,
                value: raw[j],
            });
        }
        let (offset, error) = (-16..=16)
            .map(|k| {
                let offset = k as f64 * FRAC_PI_2;
                (offset, ((raw[j] - offset) * signs[j] - pose[j]).abs())
            })
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .expect("offsets to try");
        if error > CALIBRATION_TOLERANCE {
            return Err(MapError::Misfit {
                joint: j + 1,
                error,
            });
        }
        offsets[j] = offset;
    }
    let map = JointMap {
        ids,
        offsets,
        signs,
        trigger,
    };
    map.validate()?;
    Ok(map)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    const IDS: [u8; DOF] = [1, 2, 3, 4, 5, 6, 7];
    const SIGNS: [f64; DOF] = [1.0, -1.0, 1.0, 1.0, -1.0, 1.0, -1.0];

    fn raw_for(q: &Joints, offsets: &[f64; DOF]) -> [f64; DOF] {
        std::array::from_fn(|j| q[j] * SIGNS[j] + offsets[j])
    }

    #[test]
    fn calibration_finds_the_quarter_turn_offsets() {
        let truth = [
            0.0,
            FRAC_PI_2,
            PI,
            -FRAC_PI_2,
            2.0 * PI,
            3.0 * FRAC_PI_2,
            -PI,
        ];
        let pose = Joints::from_column_slice(&[0.0, -0.3, 0.0, 0.5, 0.0, 0.8, 0.0]);
        // Readings a little off the pose, as a hand holds it.
        let mut raw = raw_for(&pose, &truth);
        raw[3] += 0.05;
        let map = calibrate(IDS, SIGNS, None, &raw, &pose).unwrap();
        for (j, (found, truth)) in map.offsets.iter().zip(truth).enumerate() {
            assert!((found - truth).abs() < 1e-9, "joint {}", j + 1);
        }
        let q = map.joints(&raw_for(&pose, &truth)).unwrap();
        assert!((q - pose).amax() < 1e-9);
    }

    #[test]
    fn a_leader_out_of_the_calibration_pose_is_refused() {
        let pose = Joints::zeros();
        let mut raw = [0.0; DOF];
        raw[2] = 0.7; // halfway between quarter turns
        let e = calibrate(IDS, SIGNS, None, &raw, &pose).unwrap_err();
        assert!(matches!(e, MapError::Misfit { joint: 3, .. }), "{e}");
        raw[2] = f64::NAN;
        assert!(matches!(
            calibrate(IDS, SIGNS, None, &raw, &pose),
            Err(MapError::Reading { joint: 3, .. })
        ));
    }

    #[test]
    fn a_reading_a_turn_off_resolves_to_the_start_pose() {
        let offsets = [0.0, FRAC_PI_2, 0.0, 0.0, PI, 0.0, 0.0];
        let mut map = JointMap {
            ids: IDS,
            offsets,
            signs: SIGNS,
            trigger: None,
        };
        let start = Joints::from_column_slice(&[0.1, -0.2, 0.0, 0.4, 0.0, 0.6, 0.0]);
        let mut raw = raw_for(&start, &offsets);
        raw[1] += TAU; // a multi-turn wrap after a power cycle
        raw[4] -= 2.0 * TAU;
        assert!((map.joints(&raw).unwrap() - start).amax() > 6.0);
        map.resolve_near(&raw, &start).unwrap();
        assert!((map.joints(&raw).unwrap() - start).amax() < 1e-9);
        map.validate().unwrap();
    }

    #[test]
    fn bad_maps_are_named() {
        let mut map = JointMap {
            ids: IDS,
            offsets: [0.0; DOF],
            signs: SIGNS,
            trigger: Some(Trigger {
                id: 8,
                open_deg: 0.0,
                close_deg: 60.0,
            }),
        };
        map.validate().unwrap();
        map.signs[2] = 0.5;
        assert_eq!(
            map.validate(),
            Err(MapError::Sign {
                joint: 3,
                sign: 0.5
            })
        );
        map.signs[2] = 1.0;
        map.offsets[0] = 0.3;
        assert!(matches!(
            map.validate(),
            Err(MapError::Offset { joint: 1, .. })
        ));
        map.offsets[0] = 0.0;
        map.trigger.as_mut().unwrap().id = 4;
        assert_eq!(map.validate(), Err(MapError::DuplicateId(4)));
    }

    #[test]
    fn the_trigger_maps_to_zero_one_and_clamps() {
        let t = Trigger {
            id: 8,
            open_deg: 200.0,
            close_deg: 140.0,
        };
        assert_eq!(t.squeeze(200f64.to_radians()), 0.0);
        assert!((t.squeeze(170f64.to_radians()) - 0.5).abs() < 1e-9);
        assert_eq!(t.squeeze(100f64.to_radians()), 1.0);
        assert_eq!(t.squeeze(260f64.to_radians()), 0.0);
    }
}
