//! Waiting for a deadline, shared by the runtime's loop and the HIL robot's replies.

use std::time::{Duration, Instant};

/// Sleeps to `at`; the last 0.3 ms spin. The OS sleeps in steps of 50-100 us (more under
/// load): longer than a reply's wire time at 1 Mbaud, and a jitter a fixed-rate loop cannot
/// afford.
pub fn sleep_until(at: Instant) {
    loop {
        let now = Instant::now();
        if now >= at {
            return;
        }
        let left = at - now;
        if left > Duration::from_micros(300) {
            std::thread::sleep(left - Duration::from_micros(250));
        } else {
            std::hint::spin_loop();
        }
    }
}
