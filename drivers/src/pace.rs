//! Fixed-rate loops in wall time (the device loops: the follower, the leader reader, the
//! console's samplers), and the percentiles their timings are reported by.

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

/// The `q` quantile (0..=1) of durations sorted ascending, nearest rank; `None` when empty.
pub fn percentile(sorted: &[Duration], q: f64) -> Option<Duration> {
    let last = sorted.len().checked_sub(1)?;
    sorted
        .get((last as f64 * q.clamp(0.0, 1.0)).round() as usize)
        .copied()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_take_the_nearest_rank() {
        let ms: Vec<Duration> = (1..=101).map(Duration::from_millis).collect();
        assert_eq!(percentile(&ms, 0.5), Some(Duration::from_millis(51)));
        assert_eq!(percentile(&ms, 0.99), Some(Duration::from_millis(100)));
        assert_eq!(percentile(&ms, 1.0), Some(Duration::from_millis(101)));
        assert_eq!(percentile(&[], 0.5), None);
    }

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
