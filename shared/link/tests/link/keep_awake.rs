//! The keep-awake spinner: it runs on the requested core under SCHED_IDLE, and refuses a core
//! that does not exist.

use kmpc_link::rt::keep_core_awake;

/// The thread ids of this process whose name is `name`.
fn threads_named(name: &str) -> Vec<i32> {
    std::fs::read_dir("/proc/self/task")
        .expect("procfs")
        .filter_map(|e| {
            let e = e.ok()?;
            let comm = std::fs::read_to_string(e.path().join("comm")).ok()?;
            (comm.trim() == name).then(|| e.file_name().to_str()?.parse().ok())?
        })
        .collect()
}

#[test]
fn spinner_is_pinned_and_idle_class() {
    keep_core_awake(0).expect("core 0 exists");
    let tids = threads_named("keep-awake-0");
    assert_eq!(tids.len(), 1, "one spinner thread, got {tids:?}");
    let tid = tids[0];
    // SAFETY: plain queries of another thread of this process.
    let policy = unsafe { libc::sched_getscheduler(tid) };
    assert_eq!(policy, libc::SCHED_IDLE, "policy of the spinner");
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    let size = std::mem::size_of::<libc::cpu_set_t>();
    assert_eq!(unsafe { libc::sched_getaffinity(tid, size, &mut set) }, 0);
    let cpus: Vec<usize> = (0..64)
        .filter(|&c| unsafe { libc::CPU_ISSET(c, &set) })
        .collect();
    assert_eq!(cpus, vec![0], "the spinner runs on core 0 only");
    // This (test) thread keeps its own scheduling class.
    assert_eq!(unsafe { libc::sched_getscheduler(0) }, libc::SCHED_OTHER);
}

#[test]
fn missing_core_is_refused_with_the_reason() {
    let err = keep_core_awake(4096).expect_err("no such core");
    assert!(err.contains("core 4096 does not exist"), "{err}");
}
