//! Waiting for what a test expects to happen, with a deadline: a loaded CI machine only makes
//! the wait longer, where a fixed sleep would turn into a flaky failure.

use std::time::{Duration, Instant};

/// How often a condition is looked at again.
pub const POLL: Duration = Duration::from_millis(10);

/// Waits until `condition` holds, looking every [`POLL`]; panics naming `what` when `within`
/// passes first.
pub fn until(what: &str, within: Duration, mut condition: impl FnMut() -> bool) {
    until_some(what, within, || condition().then_some(()));
}

/// Waits until `probe` gives a value and returns it, looking every [`POLL`]; panics naming
/// `what` when `within` passes first.
pub fn until_some<T>(what: &str, within: Duration, mut probe: impl FnMut() -> Option<T>) -> T {
    let deadline = Instant::now() + within;
    loop {
        if let Some(value) = probe() {
            return value;
        }
        assert!(Instant::now() < deadline, "{what}: not within {within:?}");
        std::thread::sleep(POLL);
    }
}

/// Whether `condition` holds at some point within `within` (looking every [`POLL`]), for a
/// test that asserts something did *not* happen: it returns `false` only after the whole time.
pub fn within(within: Duration, mut condition: impl FnMut() -> bool) -> bool {
    let deadline = Instant::now() + within;
    loop {
        if condition() {
            return true;
        }
        if Instant::now() >= deadline {
            return false;
        }
        std::thread::sleep(POLL);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_condition_that_comes_true_is_waited_for() {
        let began = Instant::now();
        until("a quarter second", Duration::from_secs(5), || {
            began.elapsed() > Duration::from_millis(250)
        });
        assert!(began.elapsed() >= Duration::from_millis(250));
        assert_eq!(until_some("a value", Duration::from_secs(1), || Some(7)), 7);
    }

    #[test]
    #[should_panic(expected = "never: not within")]
    fn a_condition_that_never_holds_fails_at_the_deadline() {
        until("never", Duration::from_millis(50), || false);
    }

    #[test]
    fn within_says_whether_it_happened_in_time() {
        assert!(!within(Duration::from_millis(30), || false));
        assert!(within(Duration::from_millis(30), || true));
    }
}
