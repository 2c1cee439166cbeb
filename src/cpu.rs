//! The board's cores: pinning a thread to one. At the bottom of the imports,
//! so the runtime's threads and the engine's worker pin the same way. It
//! imports nothing of the crate.

/// Pins the calling thread to `core`; false when the OS refused.
pub fn pin_to(core: usize) -> bool {
    // SAFETY: cpu_set_t is plain data; CPU_SET bounds-checks against its size.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        if core >= libc::CPU_SETSIZE as usize {
            return false;
        }
        libc::CPU_SET(core, &mut set);
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) == 0
    }
}
