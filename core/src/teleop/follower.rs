//! The follower side of teleoperation: every tick (100 Hz) it takes the latest leader sample
//! and decides what each follower arm is sent, through the safety filter: the watchdog (no
//! fresh leader data for 100 ms: hold), the sample's sanity (finite, inside the follower's
//! joint ranges), a low-pass filter, the takeover alignment (refused while any joint is more
//! than 0.8 rad off; then small steps towards the leader; engaged once within 0.05 rad), a
//! per-tick step clamp and velocity limit, the joint limits, and a collision check of the whole
//! rig before anything is sent. After a hold the arm aligns again, so a reconnect never jumps.

use std::fmt;

use serde::{Deserialize, Serialize};

use crate::collision::Contact;
use crate::robot::{DOF, Joints, RigArm};

/// One reading of the leader arms, as a GELLO station sends it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LeaderSample {
    /// Sequence number, one up per sample from the station.
    pub seq: u64,
    /// When the leaders were read, on the station's clock, s.
    pub stamp: f64,
    /// Each leader's joints, already mapped to the follower's (rad), in the rig's arm order.
    pub arms: Vec<[f64; DOF]>,
    /// Each leader's trigger squeeze, 0 (open) ..= 1 (closed), if it has a trigger.
    pub triggers: Vec<Option<f64>>,
}

/// The follower's safety settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TeleopOptions {
    /// Follower loop rate, Hz.
    pub rate_hz: f64,
    /// The most a joint target moves per tick, rad (0.01 at 100 Hz in VADER).
    pub max_step: f64,
    /// The fastest a joint target moves, rad/s (also capped by the joint's own limit).
    pub max_velocity: f64,
    /// Cut-off of the low-pass filter on the leader, Hz.
    pub smoothing_hz: f64,
    /// Leader data older than this is stale and the arms hold, s.
    pub watchdog: f64,
    /// Takeover is refused while any joint is further than this from the leader, rad.
    pub refuse_beyond: f64,
    /// Alignment ends, and the arm follows, once every joint is within this, rad.
    pub engage_within: f64,
    /// Targets stay this far inside the joint limits, rad.
    pub limit_margin: f64,
}

impl Default for TeleopOptions {
    fn default() -> Self {
        TeleopOptions {
            rate_hz: 100.0,
            max_step: 0.01,
            max_velocity: 1.0,
            smoothing_hz: 10.0,
            watchdog: 0.1,
            refuse_beyond: 0.8,
            engage_within: 0.05,
            limit_margin: 0.01,
        }
    }
}

/// Why a leader sample cannot be followed at all (the arms hold, and say so).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Unfollowable {
    /// The sample has another number of arms than the follower drives.
    #[error("the leader sends {sent} arms for {followers} followers")]
    ArmCount {
        /// Arms in the sample.
        sent: usize,
        /// Arms the follower drives.
        followers: usize,
    },
    /// A joint value is NaN or infinite (arm and joint counted from 1).
    #[error("arm {arm}: leader joint {joint} is not a number")]
    NotANumber {
        /// The arm.
        arm: usize,
        /// The joint.
        joint: usize,
    },
    /// A joint value lies outside the follower's range (arm and joint counted from 1).
    #[error(
        "arm {arm}: leader joint {joint} at {value:.2} rad is outside the follower's range {:.2}..{:.2}",
        range.0,
        range.1
    )]
    OutOfRange {
        /// The arm.
        arm: usize,
        /// The joint.
        joint: usize,
        /// The leader's value, rad.
        value: f64,
        /// The follower's lower and upper limits, rad.
        range: (f64, f64),
    },
    /// A trigger outside 0..1.
    #[error("a trigger reads {0}, outside 0..1")]
    Trigger(f64),
}

/// Where one follower arm stands with its leader.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Engagement {
    /// No leader is connected.
    NoLeader,
    /// The leader's data is late (this old, s): holding position.
    Stale(f64),
    /// Too far from the leader to take over: bring the leader closer (joint, 1-based, and by
    /// how much, rad).
    Misaligned {
        /// The worst joint, 1-based.
        joint: usize,
        /// Its mismatch, rad.
        by: f64,
    },
    /// Moving to the leader in small steps.
    Converging,
    /// Following the leader.
    Engaged,
    /// Holding: the leader's command was refused.
    Blocked(String),
}

impl Engagement {
    /// Whether the arm moves with the leader now.
    pub fn moving(&self) -> bool {
        matches!(self, Engagement::Converging | Engagement::Engaged)
    }
}

impl fmt::Display for Engagement {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Engagement::NoLeader => write!(f, "no leader connected"),
            Engagement::Stale(age) => {
                write!(f, "holding: no leader data for {:.0} ms", age * 1e3)
            }
            Engagement::Misaligned { joint, by } => write!(
                f,
                "refused: joint {joint} is {by:.2} rad from the leader (bring it within 0.8)"
            ),
            Engagement::Converging => write!(f, "aligning to the leader"),
            Engagement::Engaged => write!(f, "following the leader"),
            Engagement::Blocked(why) => write!(f, "holding: {why}"),
        }
    }
}

/// One arm's part of a tick.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmTick {
    /// The joint target to send, if any (none: the arm holds where it was sent last).
    pub target: Option<Joints>,
    /// The tool opening to send, percent, when it changed.
    pub tool: Option<f64>,
    /// Leader minus follower per joint, rad (zero without a leader).
    pub mismatch: [f64; DOF],
    /// Where the arm stands.
    pub engagement: Engagement,
}

/// A follower arm's joint ranges and speed limits.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmLimits {
    /// Lower limits, rad.
    pub lower: Joints,
    /// Upper limits, rad.
    pub upper: Joints,
    /// Velocity limits, rad/s.
    pub max_velocity: Joints,
}

impl ArmLimits {
    /// The limits of a rig's arm: its joint ranges and each joint's velocity limit.
    pub fn of(arm: &RigArm) -> ArmLimits {
        ArmLimits {
            lower: arm.model.lower_limits(),
            upper: arm.model.upper_limits(),
            max_velocity: Joints::from_fn(|j, _| arm.model.joints()[j].max_velocity),
        }
    }
}

#[derive(Debug, Clone, Default)]
struct ArmFollow {
    filtered: Option<Joints>,
    commanded: Option<Joints>,
    engaged: bool,
    tool_sent: Option<f64>,
}

/// The follower loop's state, one per rig.
#[derive(Debug, Clone)]
pub struct Follower {
    limits: Vec<ArmLimits>,
    options: TeleopOptions,
    arms: Vec<ArmFollow>,
    last_tick: Option<f64>,
}

impl Follower {
    /// A follower for arms with these limits; every arm starts aligning.
    pub fn new(limits: Vec<ArmLimits>, options: TeleopOptions) -> Follower {
        Follower {
            arms: vec![ArmFollow::default(); limits.len()],
            limits,
            options,
            last_tick: None,
        }
    }

    /// The options in force.
    pub fn options(&self) -> &TeleopOptions {
        &self.options
    }

    /// Forgets the leader: every arm aligns again before it follows (at takeover and release).
    pub fn reset(&mut self) {
        self.arms.iter_mut().for_each(|a| *a = ArmFollow::default());
        self.last_tick = None;
    }

    /// One tick at `now` (s, the follower's clock): `leader` is the latest sample and when it
    /// arrived on the same clock, `current` the arms' measured joints, `check` the collision
    /// check of a whole-rig configuration (the first contact it finds, if any).
    pub fn tick(
        &mut self,
        now: f64,
        leader: Option<(&LeaderSample, f64)>,
        current: &[Joints],
        check: &dyn Fn(&[Joints]) -> Option<Contact>,
    ) -> Vec<ArmTick> {
        let nominal = 1.0 / self.options.rate_hz;
        let dt = self
            .last_tick
            .map_or(nominal, |t| (now - t).clamp(0.0, 10.0 * nominal));
        self.last_tick = Some(now);
        let hold = |engagement: Engagement| ArmTick {
            target: None,
            tool: None,
            mismatch: [0.0; DOF],
            engagement,
        };
        let Some((sample, received)) = leader else {
            self.reset_arms();
            return current.iter().map(|_| hold(Engagement::NoLeader)).collect();
        };
        let age = now - received;
        if age > self.options.watchdog {
            self.reset_arms();
            return current
                .iter()
                .map(|_| hold(Engagement::Stale(age)))
                .collect();
        }
        if let Err(why) = self.sane(sample, current.len()) {
            self.reset_arms();
            return current
                .iter()
                .map(|_| hold(Engagement::Blocked(why.to_string())))
                .collect();
        }
        let mut ticks: Vec<ArmTick> = (0..current.len())
            .map(|arm| self.follow(arm, sample, &current[arm], dt))
            .collect();
        let proposed: Vec<Joints> = ticks
            .iter()
            .zip(current)
            .map(|(t, q)| t.target.unwrap_or(*q))
            .collect();
        if ticks.iter().any(|t| t.target.is_some())
            && let Some(contact) = check(&proposed)
        {
            for tick in &mut ticks {
                if tick.target.take().is_some() {
                    tick.engagement = Engagement::Blocked(format!("would touch: {contact}"));
                    tick.tool = None;
                }
            }
            return ticks;
        }
        for (arm, tick) in ticks.iter().enumerate() {
            if let Some(target) = tick.target {
                self.arms[arm].commanded = Some(target);
            }
            if let Some(tool) = tick.tool {
                self.arms[arm].tool_sent = Some(tool);
            }
        }
        ticks
    }

    fn reset_arms(&mut self) {
        self.arms.iter_mut().for_each(|a| {
            a.filtered = None;
            a.commanded = None;
            a.engaged = false;
        });
    }

    /// Whether a sample can be followed at all.
    fn sane(&self, sample: &LeaderSample, arms: usize) -> Result<(), Unfollowable> {
        if sample.arms.len() != arms || self.limits.len() != arms {
            return Err(Unfollowable::ArmCount {
                sent: sample.arms.len(),
                followers: arms,
            });
        }
        for (a, (q, limits)) in sample.arms.iter().zip(&self.limits).enumerate() {
            for (j, &value) in q.iter().enumerate() {
                let (lo, hi) = (limits.lower[j], limits.upper[j]);
                let (arm, joint) = (a + 1, j + 1);
                if !value.is_finite() {
                    return Err(Unfollowable::NotANumber { arm, joint });
                }
                if value < lo || value > hi {
                    return Err(Unfollowable::OutOfRange {
                        arm,
                        joint,
                        value,
                        range: (lo, hi),
                    });
                }
            }
        }
        if let Some(&t) = sample
            .triggers
            .iter()
            .flatten()
            .find(|t| !(0.0..=1.0).contains(*t))
        {
            return Err(Unfollowable::Trigger(t));
        }
        Ok(())
    }

    fn follow(&mut self, arm: usize, sample: &LeaderSample, current: &Joints, dt: f64) -> ArmTick {
        let options = self.options;
        let limits = &self.limits[arm];
        let state = &mut self.arms[arm];
        let leader = Joints::from_column_slice(&sample.arms[arm]);
        let alpha = 1.0 - (-std::f64::consts::TAU * options.smoothing_hz * dt).exp();
        let filtered = match state.filtered {
            Some(f) => f + (leader - f) * alpha,
            None => leader,
        };
        state.filtered = Some(filtered);
        let offset = filtered - current;
        let mismatch: [f64; DOF] = std::array::from_fn(|j| offset[j]);
        let worst = offset.iamax();
        let by = offset[worst].abs();
        if !state.engaged && state.commanded.is_none() && by > options.refuse_beyond {
            return ArmTick {
                target: None,
                tool: None,
                mismatch,
                engagement: Engagement::Misaligned {
                    joint: worst + 1,
                    by,
                },
            };
        }
        let from = state.commanded.unwrap_or(*current);
        let mut target = from;
        for j in 0..DOF {
            let step = options
                .max_step
                .min(options.max_velocity.min(limits.max_velocity[j]) * dt);
            target[j] += (filtered[j] - from[j]).clamp(-step, step);
            target[j] = target[j].clamp(
                limits.lower[j] + options.limit_margin,
                limits.upper[j] - options.limit_margin,
            );
        }
        if !state.engaged {
            let close = |a: &Joints, b: &Joints| (a - b).amax() <= options.engage_within;
            state.engaged = close(&filtered, &target) && close(current, &target);
        }
        let tool = match sample.triggers.get(arm).copied().flatten() {
            Some(squeeze) if state.engaged => {
                let open = 100.0 * (1.0 - squeeze);
                state
                    .tool_sent
                    .is_none_or(|sent| (sent - open).abs() >= 2.0)
                    .then_some(open)
            }
            _ => None,
        };
        ArmTick {
            target: Some(target),
            tool,
            mismatch,
            engagement: if state.engaged {
                Engagement::Engaged
            } else {
                Engagement::Converging
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::collision::Part;

    fn limits() -> ArmLimits {
        ArmLimits {
            lower: Joints::repeat(-2.0),
            upper: Joints::repeat(2.0),
            max_velocity: Joints::repeat(3.0),
        }
    }

    fn follower() -> Follower {
        Follower::new(vec![limits(), limits()], TeleopOptions::default())
    }

    fn sample(seq: u64, a: Joints, b: Joints) -> LeaderSample {
        LeaderSample {
            seq,
            stamp: seq as f64 * 0.01,
            arms: vec![a.into(), b.into()],
            triggers: vec![Some(0.5), None],
        }
    }

    fn free(_: &[Joints]) -> Option<Contact> {
        None
    }

    /// Ticks at 100 Hz with the arms reaching each target, fresh data every tick; returns the
    /// last tick and the arms' joints.
    fn run(
        f: &mut Follower,
        t0: f64,
        ticks: usize,
        leader: [Joints; 2],
        arms: &mut [Joints; 2],
    ) -> Vec<ArmTick> {
        let mut last = Vec::new();
        for i in 0..ticks {
            let now = t0 + i as f64 * 0.01;
            let s = sample(i as u64, leader[0], leader[1]);
            last = f.tick(now, Some((&s, now)), arms, &free);
            for (arm, tick) in last.iter().enumerate() {
                if let Some(target) = tick.target {
                    // Each step is small: the clamp.
                    assert!((target - arms[arm]).amax() <= 0.01 + 1e-12);
                    arms[arm] = target;
                }
            }
        }
        last
    }

    #[test]
    fn takeover_is_refused_while_misaligned_then_converges_and_engages() {
        let mut f = follower();
        let mut arms = [Joints::zeros(), Joints::zeros()];
        let mut far = Joints::zeros();
        far[1] = 1.0;
        let ticks = run(&mut f, 0.0, 5, [far, Joints::zeros()], &mut arms);
        assert_eq!(
            ticks[0].engagement,
            Engagement::Misaligned { joint: 2, by: 1.0 }
        );
        assert!(ticks[0].target.is_none());
        assert_eq!(arms[0], Joints::zeros(), "nothing moved");
        assert!((ticks[0].mismatch[1] - 1.0).abs() < 1e-12);
        // The other arm, aligned, engages at once.
        assert_eq!(ticks[1].engagement, Engagement::Engaged);

        let mut near = Joints::zeros();
        near[1] = 0.5;
        let ticks = run(&mut f, 1.0, 10, [near, Joints::zeros()], &mut arms);
        assert_eq!(ticks[0].engagement, Engagement::Converging);
        let ticks = run(&mut f, 2.0, 100, [near, Joints::zeros()], &mut arms);
        assert_eq!(ticks[0].engagement, Engagement::Engaged);
        assert!((arms[0] - near).amax() < 0.05);
    }

    #[test]
    fn an_engaged_arm_follows_with_its_steps_clamped() {
        let mut f = follower();
        let mut arms = [Joints::zeros(), Joints::zeros()];
        run(
            &mut f,
            0.0,
            3,
            [Joints::zeros(), Joints::zeros()],
            &mut arms,
        );
        let jump = Joints::repeat(0.5);
        // Half a radian away: 50 ticks of 0.01 at least (the clamp is checked in `run`).
        let ticks = run(&mut f, 1.0, 30, [jump, jump], &mut arms);
        assert_eq!(ticks[0].engagement, Engagement::Engaged);
        assert!(arms[0][0] <= 0.3 + 1e-9, "{}", arms[0][0]);
        run(&mut f, 2.0, 200, [jump, jump], &mut arms);
        assert!((arms[0] - jump).amax() < 1e-3);
    }

    #[test]
    fn stale_leader_data_holds_and_the_arm_aligns_again() {
        let mut f = follower();
        let mut arms = [Joints::zeros(), Joints::zeros()];
        run(
            &mut f,
            0.0,
            10,
            [Joints::zeros(), Joints::zeros()],
            &mut arms,
        );
        let s = sample(10, Joints::zeros(), Joints::zeros());
        // The last sample arrived at 0.09 s; by 0.2 s it is 110 ms old.
        let ticks = f.tick(0.2, Some((&s, 0.09)), &arms, &free);
        assert!(matches!(ticks[0].engagement, Engagement::Stale(age) if age > 0.1));
        assert!(ticks.iter().all(|t| t.target.is_none()));
        assert_eq!(
            ticks[0].engagement.to_string(),
            "holding: no leader data for 110 ms"
        );
        // Data again, the leader moved meanwhile: the arm converges rather than jumps.
        let moved = Joints::repeat(0.3);
        let s = sample(11, moved, moved);
        let ticks = f.tick(0.21, Some((&s, 0.21)), &arms, &free);
        assert_eq!(ticks[0].engagement, Engagement::Converging);
        assert!((ticks[0].target.unwrap() - arms[0]).amax() <= 0.01 + 1e-12);
        // No leader at all.
        let ticks = f.tick(0.3, None, &arms, &free);
        assert_eq!(ticks[1].engagement, Engagement::NoLeader);
    }

    #[test]
    fn nan_or_out_of_range_leader_joints_are_refused() {
        let mut f = follower();
        let arms = [Joints::zeros(), Joints::zeros()];
        let mut bad = Joints::zeros();
        bad[3] = f64::NAN;
        let s = sample(1, bad, Joints::zeros());
        assert_eq!(
            f.sane(&s, 2),
            Err(Unfollowable::NotANumber { arm: 1, joint: 4 })
        );
        assert_eq!(
            f.sane(&s, 3),
            Err(Unfollowable::ArmCount {
                sent: 2,
                followers: 3
            })
        );
        let ticks = f.tick(0.0, Some((&s, 0.0)), &arms, &free);
        assert!(ticks.iter().all(|t| t.target.is_none()));
        // The arm holds, saying why in the refusal's words.
        assert_eq!(
            ticks[0].engagement,
            Engagement::Blocked(Unfollowable::NotANumber { arm: 1, joint: 4 }.to_string())
        );
        bad[3] = 2.5;
        let s = sample(2, Joints::zeros(), bad);
        assert!(matches!(
            f.sane(&s, 2),
            Err(Unfollowable::OutOfRange {
                arm: 2,
                joint: 4,
                value: 2.5,
                ..
            })
        ));
        let ticks = f.tick(0.01, Some((&s, 0.01)), &arms, &free);
        assert!(ticks.iter().all(|t| t.target.is_none()));
        let refusal = f.sane(&s, 2).unwrap_err();
        assert_eq!(
            ticks[1].engagement,
            Engagement::Blocked(refusal.to_string())
        );
        let mut s = sample(3, Joints::zeros(), Joints::zeros());
        s.arms.pop();
        let ticks = f.tick(0.02, Some((&s, 0.02)), &arms, &free);
        assert!(matches!(ticks[0].engagement, Engagement::Blocked(_)));
    }

    #[test]
    fn a_command_that_would_collide_is_not_sent() {
        let mut f = follower();
        let arms = [Joints::zeros(), Joints::zeros()];
        let s = sample(1, Joints::zeros(), Joints::zeros());
        let touching = |_: &[Joints]| {
            Some(Contact {
                a: Part::Link {
                    arm: "gripper".into(),
                    link: "link5".into(),
                },
                b: Part::Obstacle("the other arm".into()),
            })
        };
        let ticks = f.tick(0.0, Some((&s, 0.0)), &arms, &touching);
        assert!(ticks.iter().all(|t| t.target.is_none() && t.tool.is_none()));
        assert_eq!(
            ticks[0].engagement.to_string(),
            "holding: would touch: gripper/link5 and the other arm"
        );
    }

    #[test]
    fn targets_stay_inside_the_joint_limits_and_the_trigger_drives_the_tool() {
        let mut f = follower();
        let mut at_edge = Joints::repeat(1.99);
        at_edge[0] = 2.0;
        let mut arms = [at_edge, at_edge];
        let ticks = run(&mut f, 0.0, 5, [at_edge, at_edge], &mut arms);
        let target = ticks[0].target.unwrap();
        assert!(target[0] <= 2.0 - 0.01 + 1e-12);
        assert_eq!(ticks[0].engagement, Engagement::Engaged);
        // Half squeezed: half open, sent once, not again while it stays.
        let mut f = follower();
        let s = sample(1, Joints::zeros(), Joints::zeros());
        let arms = [Joints::zeros(), Joints::zeros()];
        let first = f.tick(0.0, Some((&s, 0.0)), &arms, &free);
        assert_eq!(first[0].tool, Some(50.0));
        assert_eq!(first[1].tool, None);
        let again = f.tick(0.01, Some((&s, 0.01)), &arms, &free);
        assert_eq!(again[0].tool, None);
    }
}
