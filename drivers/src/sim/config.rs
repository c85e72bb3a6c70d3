//! Simulator parameters: physics rate, tool actuation and the harvest tolerances, with defaults
//! taken from the hardware (see each field).

use serde::{Deserialize, Serialize};

/// Everything the simulated world needs besides the rig and the scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    /// Physics step, s. 4 ms is the xArm controller's 250 Hz servo period.
    pub physics_step: f64,
    /// Collision is checked every this many physics steps (2: 125 Hz; at 2.14 rad/s no link moves
    /// more than 2 cm between checks, under half the thinnest link's diameter).
    pub collision_every: u32,
    /// The gripper's actuation.
    pub gripper: ToolConfig,
    /// The cutter's actuation.
    pub cutter: ToolConfig,
    /// When grasps hold and cuts cut.
    pub harvest: HarvestConfig,
    /// The mobile base's drive along the row.
    pub platform: PlatformConfig,
}

/// The platform's drive along the plant row.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlatformConfig {
    /// Driving speed, m/s (a Warthog creeping along a row).
    pub speed: f64,
    /// How far it may drive either way from where it started, m.
    pub travel: f64,
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            physics_step: 0.004,
            collision_every: 2,
            // A Dynamixel XM430 winding the soft fingers' tendon: about 1 s for the full stroke.
            gripper: ToolConfig { stroke_time: 1.0 },
            // The cutter's scissor linkage on an XM430: about 0.4 s to close.
            cutter: ToolConfig { stroke_time: 0.4 },
            harvest: HarvestConfig::default(),
            platform: PlatformConfig {
                speed: 0.2,
                travel: 2.0,
            },
        }
    }
}

/// A one-motor tool moving at constant speed between openings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ToolConfig {
    /// Time from fully open to fully closed, s.
    pub stroke_time: f64,
}

/// The harvest rules' tolerances, in the tool centre point's frame (z along the tool).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HarvestConfig {
    /// The gripper holds a fruit whose centre lies within this distance of the tool axis, m. The
    /// three soft fingers sit on a 45 mm radius: 20 mm off-centre still leaves every finger on
    /// the fruit of a 60 mm pepper.
    pub grasp_lateral: f64,
    /// ... and within this distance of the tool centre point along the axis, m (the fingers are
    /// 75 mm long, centred on the TCP).
    pub grasp_axial: f64,
    /// The gripper is closed on the fruit once its opening falls to this, percent.
    pub grasp_closed_percent: f64,
    /// A held fruit is let go once the opening rises past this, percent.
    pub release_open_percent: f64,
    /// A close cuts only if the cutter was opened at least this far before, percent.
    pub cut_armed_percent: f64,
    /// The blades have met once the opening falls to this, percent.
    pub cut_closed_percent: f64,
    /// Half the blade's reach across the tool (x), m: the jaws are 50 mm wide, the outer 5 mm on
    /// each side do not shear.
    pub blade_half_width: f64,
    /// How far inside the jaws (towards the flange, -z) the blades still cut, m.
    pub blade_throat: f64,
    /// How far beyond the TCP (+z) the blade tips reach, m (the jaw box ends 14 mm past the TCP).
    pub blade_tip: f64,
    /// A held but attached fruit pulled this far from where it hangs slips out of the grip, m.
    pub slip_distance: f64,
}

impl Default for HarvestConfig {
    fn default() -> Self {
        HarvestConfig {
            grasp_lateral: 0.02,
            grasp_axial: 0.025,
            grasp_closed_percent: 40.0,
            release_open_percent: 60.0,
            cut_armed_percent: 50.0,
            cut_closed_percent: 10.0,
            blade_half_width: 0.02,
            blade_throat: 0.015,
            blade_tip: 0.012,
            slip_distance: 0.03,
        }
    }
}

/// A simulator parameter that cannot be used.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum SimConfigError {
    /// The physics step is not in (0, 10 ms].
    #[error("physics_step must be in (0, 0.01] s (100 Hz state at least)")]
    PhysicsStep,
    /// Collisions would never be checked.
    #[error("collision_every must be at least 1")]
    CollisionEvery,
    /// A tool's stroke time is not positive.
    #[error("tool stroke_time must be positive")]
    StrokeTime,
    /// The platform's speed is not positive or its travel negative.
    #[error("platform speed must be positive and travel not negative")]
    Platform,
    /// A harvest tolerance is not a positive length.
    #[error("harvest tolerances must be positive lengths")]
    Tolerance,
    /// A harvest threshold is not a percentage.
    #[error("harvest thresholds must be percentages")]
    Threshold,
    /// A close threshold is not below its open threshold.
    #[error("close thresholds must sit below open thresholds")]
    ThresholdOrder,
}

impl SimConfig {
    /// Checks that every parameter is usable.
    pub fn validate(&self) -> Result<(), SimConfigError> {
        let positive = |v: f64| v.is_finite() && v > 0.0;
        let h = &self.harvest;
        let percent = |v: f64| (0.0..=100.0).contains(&v);
        if !positive(self.physics_step) || self.physics_step > 0.01 {
            return Err(SimConfigError::PhysicsStep);
        }
        if self.collision_every == 0 {
            return Err(SimConfigError::CollisionEvery);
        }
        if !positive(self.gripper.stroke_time) || !positive(self.cutter.stroke_time) {
            return Err(SimConfigError::StrokeTime);
        }
        let p = &self.platform;
        if !(positive(p.speed) && p.travel.is_finite() && p.travel >= 0.0) {
            return Err(SimConfigError::Platform);
        }
        let lengths = [
            h.grasp_lateral,
            h.grasp_axial,
            h.blade_half_width,
            h.blade_throat,
            h.blade_tip,
            h.slip_distance,
        ];
        if !lengths.iter().all(|&v| positive(v)) {
            return Err(SimConfigError::Tolerance);
        }
        let percents = [
            h.grasp_closed_percent,
            h.release_open_percent,
            h.cut_armed_percent,
            h.cut_closed_percent,
        ];
        if !percents.iter().all(|&v| percent(v)) {
            return Err(SimConfigError::Threshold);
        }
        if h.grasp_closed_percent >= h.release_open_percent
            || h.cut_closed_percent >= h.cut_armed_percent
        {
            return Err(SimConfigError::ThresholdOrder);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_defaults_are_usable_and_each_broken_parameter_is_named() {
        assert_eq!(SimConfig::default().validate(), Ok(()));
        let broken = |change: fn(&mut SimConfig)| {
            let mut config = SimConfig::default();
            change(&mut config);
            config.validate().unwrap_err()
        };
        assert_eq!(
            broken(|c| c.physics_step = 0.02),
            SimConfigError::PhysicsStep
        );
        assert_eq!(
            broken(|c| c.collision_every = 0),
            SimConfigError::CollisionEvery
        );
        assert_eq!(
            broken(|c| c.cutter.stroke_time = f64::NAN),
            SimConfigError::StrokeTime
        );
        assert_eq!(
            broken(|c| c.platform.travel = -1.0),
            SimConfigError::Platform
        );
        assert_eq!(
            broken(|c| c.harvest.blade_tip = 0.0),
            SimConfigError::Tolerance
        );
        assert_eq!(
            broken(|c| c.harvest.cut_armed_percent = 120.0),
            SimConfigError::Threshold
        );
        assert_eq!(
            broken(|c| c.harvest.grasp_closed_percent = c.harvest.release_open_percent),
            SimConfigError::ThresholdOrder
        );
    }
}
