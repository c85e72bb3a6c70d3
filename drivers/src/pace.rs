//! Fixed-rate loops in wall time (the device loops: the follower, the leader reader, the
//! console's samplers).

use std::time::{Duration, Instant};

/// Keeps a loop at a fixed period: each wait ends one period after the previous due time, so
/// the rate holds whatever each pass takes; a pass that overran starts the schedule over from
/// now instead of rushing to catch up.
#[derive(Debug, Clone)]
pub struct Pacer {
    period: Duration,
    due: Instant,
}

impl Pacer {
    /// A pacer of `period`, its first period starting now.
    pub fn new(period: Duration) -> Pacer {
        Pacer {
            period,
            due: Instant::now(),
        }
    }

    /// Sleeps until the end of the current period.
    pub fn wait(&mut self) {
        self.due += self.period;
        let now = Instant::now();
        if self.due > now {
            std::thread::sleep(self.due - now);
        } else {
            self.due = now;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_late_pass_does_not_make_the_next_ones_rush() {
        let mut pacer = Pacer::new(Duration::from_millis(5));
        std::thread::sleep(Duration::from_millis(30));
        pacer.wait(); // late: no sleep, the schedule restarts
        let start = Instant::now();
        pacer.wait();
        pacer.wait();
        assert!(start.elapsed() >= Duration::from_millis(10));
    }
}
