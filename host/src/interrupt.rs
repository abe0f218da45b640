//! Ctrl-C as a stop request: the first SIGINT sets a flag the loop reads between steps (so a
//! run ends cleanly, its files complete); a second one ends the process as SIGINT does.

use std::sync::atomic::{AtomicBool, Ordering};

static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_sigint(_: libc::c_int) {
    // only async-signal-safe work here: an atomic swap, and _exit on the second press
    if STOP.swap(true, Ordering::SeqCst) {
        // SAFETY: _exit is async-signal-safe.
        unsafe { libc::_exit(130) };
    }
}

/// Installs the handler and returns the flag it sets.
pub fn stop_on_ctrl_c() -> &'static AtomicBool {
    let handler: extern "C" fn(libc::c_int) = on_sigint;
    // SAFETY: installs a handler that touches only an atomic and `_exit`.
    unsafe { libc::signal(libc::SIGINT, handler as libc::sighandler_t) };
    &STOP
}
