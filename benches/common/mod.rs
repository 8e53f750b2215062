//! Clocks shared by the benches.

/// CPU seconds used so far by this thread (`libc::CLOCK_THREAD_CPUTIME_ID`, immune to other
/// processes on a shared machine) or by the whole process (`libc::CLOCK_PROCESS_CPUTIME_ID`).
pub fn cpu_seconds(clock: libc::clockid_t) -> f64 {
    let mut t = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `t` is a valid, writable timespec; the callers pass clock ids Linux supports.
    let rc = unsafe { libc::clock_gettime(clock, &mut t) };
    assert_eq!(rc, 0, "clock_gettime({clock}) failed");
    t.tv_sec as f64 + 1e-9 * t.tv_nsec as f64
}
