//! Choosing the next target among the estimates, giving peppers up with the reason, and
//! driving the platform along the row for a pepper beyond reach.

use std::time::Instant;

use nalgebra::{Point3, Vector3};

use crate::harvest::event::{Event, Failure, Skipped};
use crate::harvest::options::TargetRule;
use crate::harvest::phase::Phase;
use crate::harvest::plant::keep_out;
use crate::perception::pose::PepperEstimate;

use super::{BeyondReach, Harvester, MIN_DRIVE, PreGrasp, Stop, device, near};

impl Harvester {
    pub(super) fn give_up(&mut self, centre: &Point3<f64>, failure: Failure, detail: String) {
        self.finished.push(self.in_row(centre));
        let skipped = Skipped {
            centre: *centre,
            row: self.row,
            failure,
            detail,
        };
        let at = self.now();
        (self.publish)(&Event::Skipped {
            at,
            skipped: skipped.clone(),
        });
        self.skipped.push(skipped);
    }

    /// The target by the rule among the estimates inside the workspace whose grasp and cut
    /// are both reachable from where the arms stand, with its pre-grasp solutions. Unreachable
    /// ones are given up, unless a drive could bring them in (kept in `beyond_reach`); one
    /// whose attempts are spent asks the operator for help first.
    pub(super) fn select(
        &mut self,
        estimates: Vec<PepperEstimate>,
    ) -> Result<Option<(PepperEstimate, PreGrasp)>, Stop> {
        let ws = self.rig.config.workspace;
        let mut pool = Vec::new();
        self.beyond_reach.clear();
        self.in_view = estimates.clone();
        self.assume_branches();
        for e in estimates {
            let at = self.in_row(&e.centre);
            let same = self.options.same_pepper;
            if near(&self.finished, &at, same) {
                continue;
            }
            // Its grasp and cut could not be planned from here.
            if near(&self.plan_failed, &at, same)
                && let Some(drive_to) = self.drive_towards(&e)
            {
                self.beyond_reach.push(BeyondReach {
                    centre: e.centre,
                    drive_to,
                });
                continue;
            }
            let margin = self.options.coarse_margin;
            let inside = (0..3)
                .all(|i| e.centre[i] >= ws.min[i] - margin && e.centre[i] <= ws.max[i] + margin);
            if !inside {
                let detail = format!(
                    "estimated at ({:.3}, {:.3}, {:.3}), outside the workspace",
                    e.centre.x, e.centre.y, e.centre.z
                );
                self.give_up(&e.centre, Failure::PoseOutOfWorkspace, detail);
                continue;
            }
            pool.push(e);
        }
        let middle = Point3::from(Vector3::from_fn(|i, _| (ws.min[i] + ws.max[i]) / 2.0));
        let key = |e: &PepperEstimate| match self.options.rule {
            TargetRule::Centre => (e.centre - middle).norm(),
            TargetRule::Highest => -e.centre.z,
        };
        pool.sort_by(|a, b| key(a).total_cmp(&key(b)));
        // Both arms move to pre-grasp together, so each is checked with the other where it
        // starts from in the rig's design: home.
        let homes = self.rig.homes();
        // Where help was asked this selection: a second estimate of that pepper is passed over.
        let mut asked = Vec::new();
        for e in pool {
            self.poll()?;
            let at = self.in_row(&e.centre);
            if near(&asked, &at, self.options.same_pepper) {
                continue;
            }
            if self.spent(&e) {
                self.ask_for_help(&e)?;
                asked.push(at);
                continue;
            }
            self.avoid = self.tried_at(&at);
            let started = Instant::now();
            // Checked with its own fruit and peduncle kept out of the perceived plant.
            self.sync_plant(keep_out(&e).to_vec());
            let chosen = self.pre_grasp(&e, &homes, [0, 0], 0.0);
            self.compute += started.elapsed();
            match chosen {
                Ok(pre_grasp) => {
                    let at = self.now();
                    let reason = match self.options.rule {
                        TargetRule::Centre => "reachable, closest to the workspace centre",
                        TargetRule::Highest => "reachable, highest",
                    };
                    (self.publish)(&Event::Target {
                        at,
                        estimate: Box::new(e.clone()),
                        reason: reason.into(),
                    });
                    return Ok(Some((e, pre_grasp)));
                }
                Err(reason) => match self.drive_towards(&e) {
                    Some(drive_to) => self.beyond_reach.push(BeyondReach {
                        centre: e.centre,
                        drive_to,
                    }),
                    None => {
                        let detail = self.without_platform(&e, reason.to_string());
                        self.give_up(&e.centre, Failure::Unreachable, detail)
                    }
                },
            }
        }
        Ok(None)
    }

    /// A platform-frame point in the row's frame.
    pub(super) fn in_row(&self, p: &Point3<f64>) -> Point3<f64> {
        p + Vector3::y() * self.row
    }

    /// Where along the row the platform would drive to bring `e` to the middle of the
    /// workspace: `None` without a platform, for a pepper near the middle already or driven
    /// for before, or beyond the row travel allowed.
    pub(super) fn drive_towards(&self, e: &PepperEstimate) -> Option<f64> {
        self.devices.platform.as_ref()?;
        self.drive_would_bring(e)
    }

    /// Where along the row a drive would bring `e` to the middle of the workspace, whether or
    /// not the rig has a platform to drive (as [`Self::drive_towards`] otherwise).
    fn drive_would_bring(&self, e: &PepperEstimate) -> Option<f64> {
        let ws = &self.rig.config.workspace;
        let off_middle = e.centre.y - (ws.min[1] + ws.max[1]) / 2.0;
        let before = near(
            &self.driven_for,
            &self.in_row(&e.centre),
            self.options.same_pepper,
        );
        let to = self.row + off_middle;
        (off_middle.abs() >= MIN_DRIVE
            && !before
            && (to - self.row_start).abs() <= self.options.row_travel)
            .then_some(to)
    }

    /// `detail` of giving `e` up, saying where a drive would have helped on a rig that has no
    /// platform to drive.
    fn without_platform(&self, e: &PepperEstimate, detail: String) -> String {
        match (&self.devices.platform, self.drive_would_bring(e)) {
            (None, Some(to)) => format!(
                "{detail}; a drive of {:+.2} m along the row would bring it to the middle of \
                 the workspace, but this rig has no platform",
                to - self.row
            ),
            _ => detail,
        }
    }

    /// With nothing in reach: drives for the pepper beyond reach that needs the shortest drive
    /// (`Ok(true)`: the next cycle surveys from there); `Ok(false)` when there is none.
    pub(super) fn drive_for_one_beyond_reach(&mut self) -> Result<bool, Stop> {
        let beyond = std::mem::take(&mut self.beyond_reach);
        let drive = |b: &&BeyondReach| (b.drive_to - self.row).abs();
        let Some(nearest) = beyond.iter().min_by(|a, b| drive(a).total_cmp(&drive(b))) else {
            return Ok(false);
        };
        let (c, to) = (nearest.centre, nearest.drive_to);
        let driven_for = self.in_row(&c);
        self.enter(
            Phase::Drive,
            &format!(
                "the pepper at ({:.3}, {:.3}, {:.3}) is beyond reach: driving {:+.2} m along the row",
                c.x,
                c.y,
                c.z,
                to - self.row
            ),
        );
        // What was seen from here is somewhere else from there.
        self.remembered.clear();
        self.forget_plant();
        self.drive(to)?;
        // Only a drive that arrived counts: one cut short is driven again.
        self.driven_for.push(driven_for);
        self.carried = Some((self.cycle_began, self.compute));
        Ok(true)
    }

    /// Drives the platform to `to` along the row and waits until it stands there; after a
    /// pause the drive goes on.
    pub(super) fn drive(&mut self, to: f64) -> Result<(), Stop> {
        let deadline = self.now() + self.options.drive_timeout;
        let mut command = true;
        loop {
            let platform = self
                .devices
                .platform
                .as_mut()
                .expect("only a rig with a platform drives");
            if std::mem::take(&mut command) {
                platform.drive_to(to).map_err(device)?;
            }
            let state = platform.state().map_err(device)?;
            if state.position != self.row
                && let Some(plant) = &mut self.perceived
            {
                // The map is in the platform frame: the plant moved in it.
                plant.forget(&mut self.world);
            }
            self.row = state.position;
            if !state.moving && (state.position - to).abs() < 1e-6 {
                return Ok(());
            }
            if self.now() > deadline {
                self.halt();
                return Err(Stop::Failed(
                    Failure::Device,
                    format!(
                        "the platform did not reach {to:.3} m along the row within {:.0} s",
                        self.options.drive_timeout
                    ),
                ));
            }
            command = self.poll()?;
            self.devices.clock.sleep(self.options.tick);
        }
    }
}
