//! Panics in words: the threads that catch a worker's panic (the recorder's writer, the teleop
//! follower, the console's watchdog) report its message.

use std::any::Any;

/// A panic payload's message: its text when it carried one (`panic!("...")` carries a `&str`,
/// `panic!("{x}")` a `String`).
pub fn message(payload: &(dyn Any + Send)) -> String {
    payload
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "no message".to_string())
}

#[cfg(test)]
mod tests {
    #[test]
    fn both_kinds_of_panic_text_come_out() {
        let caught = |f: fn()| std::panic::catch_unwind(f).unwrap_err();
        assert_eq!(super::message(caught(|| panic!("plain")).as_ref()), "plain");
        assert_eq!(
            super::message(caught(|| panic!("{}", 7)).as_ref()),
            "7",
            "formatted"
        );
        assert_eq!(
            super::message(caught(|| std::panic::panic_any(3u8)).as_ref()),
            "no message"
        );
    }
}
