//! The board's cores and memory: pinning a thread to one, locking pages.
//! At the bottom of the imports, so the runtime's threads and the engine's
//! worker pin the same way. It imports nothing of the crate.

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

/// Locks every page mapped now (the program's code, its libraries, the
/// heap so far) in memory and faults them in (`mlockall(MCL_CURRENT)`).
/// Later allocations are not locked.
pub fn lock_memory() -> std::io::Result<()> {
    // SAFETY: mlockall takes flags only and changes no memory contents.
    match unsafe { libc::mlockall(libc::MCL_CURRENT) } {
        0 => Ok(()),
        _ => Err(std::io::Error::last_os_error()),
    }
}
