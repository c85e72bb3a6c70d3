//! A simulated one-motor tool: the opening moves at constant speed towards the command.

use super::config::ToolConfig;

/// Opening and command of the gripper or the cutter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimTool {
    /// Current opening, percent.
    pub open_percent: f64,
    /// Commanded opening, percent.
    pub target_percent: f64,
    /// Actuation speed.
    pub config: ToolConfig,
}

impl SimTool {
    /// A tool standing fully open.
    pub fn new(config: ToolConfig) -> Self {
        SimTool {
            open_percent: 100.0,
            target_percent: 100.0,
            config,
        }
    }

    /// Moves the opening by one step of `dt` seconds.
    pub fn step(&mut self, dt: f64) {
        let rate = 100.0 / self.config.stroke_time;
        let error = self.target_percent - self.open_percent;
        self.open_percent += error.clamp(-rate * dt, rate * dt);
    }
}
