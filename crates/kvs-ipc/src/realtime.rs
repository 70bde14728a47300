//! `[realtime]`: what a real-time controller process asks of the operating system before its
//! loop starts — the `SCHED_FIFO` scheduler at a priority, every page of memory locked, its stack
//! pre-faulted — and what a refusal does. Each refusal names what is missing (`CAP_SYS_NICE` or
//! `RLIMIT_RTPRIO` for the scheduler, `RLIMIT_MEMLOCK` or `CAP_IPC_LOCK` for the lock) and,
//! as configured, stops the process (`on_refusal = "fail"`, the default: a cell that was set up
//! for real time should not quietly run without it) or runs on without it (`"degrade"`), with
//! the refusal in the summary. The CPU pinning is `[ipc] cpu`. The tick's own statistics —
//! overruns of the budget, the histogram of tick times, the joint-state-to-command latency — are
//! in [`crate::process::Summary`] and the live [`crate::msg::ControllerStatus`].

use serde::{Deserialize, Serialize};

use crate::IpcError;

/// What a refusal of one of the requests does.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OnRefusal {
    /// The process stops with the refusal's message (exit 2, as every configuration error).
    #[default]
    Fail,
    /// The process runs without what was refused, says so on stderr and in the summary.
    Degrade,
}

/// `[realtime]`. Everything off by default: a development machine runs the controller as any
/// process.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RealtimeSection {
    /// `SCHED_FIFO` priority of the control thread (1–99; `None`: the normal scheduler). Above
    /// the kernel's soft-IRQ threads (50 on PREEMPT_RT) only if the robot's network interrupt is
    /// not needed by the loop; 80 is the usual choice beside a driver at 90.
    #[serde(default)]
    pub priority: Option<u8>,
    /// `mlockall(MCL_CURRENT | MCL_FUTURE)`: no page fault on the tick's path once running.
    #[serde(default)]
    pub lock_memory: bool,
    /// Stack the control thread touches before its loop (KiB; 0: none), so that its pages are
    /// resident — and, with `lock_memory`, locked — before the first tick.
    #[serde(default)]
    pub prefault_stack_kib: u32,
    /// What a refusal does.
    #[serde(default)]
    pub on_refusal: OnRefusal,
    /// A tick whose computation (joint state taken to command sent) takes longer than this is
    /// an overrun (s; default: `[ipc] period`).
    #[serde(default)]
    pub budget: Option<f64>,
}

impl RealtimeSection {
    /// Checks the values (not what the OS will grant).
    pub fn validate(&self) -> Result<(), IpcError> {
        if self.priority.is_some_and(|p| !(1..=99).contains(&p)) {
            return Err(IpcError::Config(
                "realtime.priority: SCHED_FIFO priorities are 1 to 99".into(),
            ));
        }
        if self.prefault_stack_kib > MAX_PREFAULT_KIB {
            return Err(IpcError::Config(format!(
                "realtime.prefault_stack_kib: at most {MAX_PREFAULT_KIB} (the main thread's \
                 default stack is 8 MiB)"
            )));
        }
        if self
            .budget
            .is_some_and(|b| !(b.is_finite() && b > 0.0 && b <= 1.0))
        {
            return Err(IpcError::Config(
                "realtime.budget: must be in (0, 1] s".into(),
            ));
        }
        Ok(())
    }
}

/// Largest stack pre-fault (KiB): well inside the default 8 MiB main-thread stack.
pub const MAX_PREFAULT_KIB: u32 = 4096;

/// What the OS granted.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Granted {
    /// The `SCHED_FIFO` priority the control thread runs at (`None`: the normal scheduler).
    pub fifo_priority: Option<u8>,
    /// Whether all memory is locked.
    pub memory_locked: bool,
    /// Stack pre-faulted (KiB).
    pub stack_prefaulted_kib: u32,
    /// What was asked for and refused (with `on_refusal = "degrade"`), one message each.
    pub refused: Vec<String>,
}

/// The calls [`apply`] makes, so that a test can refuse them.
pub trait Os {
    /// Puts the calling thread on `SCHED_FIFO` at `priority`; the errno on refusal.
    fn set_fifo(&self, priority: u8) -> Result<(), i32>;
    /// Locks current and future pages; the errno on refusal.
    fn lock_all(&self) -> Result<(), i32>;
    /// The soft `RLIMIT_MEMLOCK` (bytes; `None`: unlimited).
    fn memlock_limit(&self) -> Option<u64>;
    /// The soft `RLIMIT_RTPRIO`.
    fn rtprio_limit(&self) -> Option<u64>;
}

/// The running system's calls.
pub struct System;

impl Os for System {
    fn set_fifo(&self, priority: u8) -> Result<(), i32> {
        use thread_priority::unix::{
            set_thread_priority_and_policy, thread_native_id, RealtimeThreadSchedulePolicy,
            ThreadSchedulePolicy,
        };
        use thread_priority::{Error, ThreadPriority, ThreadPriorityValue};
        let value = ThreadPriorityValue::try_from(priority).map_err(|_| EINVAL)?;
        set_thread_priority_and_policy(
            thread_native_id(),
            ThreadPriority::Crossplatform(value),
            ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::Fifo),
        )
        .map_err(|e| match e {
            Error::OS(errno) => errno,
            _ => EINVAL,
        })
    }
    fn lock_all(&self) -> Result<(), i32> {
        use rustix::mm::{mlockall, MlockAllFlags};
        mlockall(MlockAllFlags::CURRENT | MlockAllFlags::FUTURE).map_err(|e| e.raw_os_error())
    }
    fn memlock_limit(&self) -> Option<u64> {
        rustix::process::getrlimit(rustix::process::Resource::Memlock).current
    }
    fn rtprio_limit(&self) -> Option<u64> {
        rustix::process::getrlimit(rustix::process::Resource::Rtprio).current
    }
}

const EPERM: i32 = 1;
const EINVAL: i32 = 22;

/// Asks `os` for what `rt` configures, on the calling thread (call it on the control thread,
/// before its loop). A refusal is an error with `on_refusal = "fail"`, a line in
/// [`Granted::refused`] (and on stderr) with `"degrade"`.
pub fn apply(rt: &RealtimeSection, os: &impl Os) -> Result<Granted, IpcError> {
    let mut granted = Granted::default();
    let refuse = |granted: &mut Granted, msg: String| match rt.on_refusal {
        OnRefusal::Fail => Err(IpcError::Config(format!("realtime: {msg}"))),
        OnRefusal::Degrade => {
            eprintln!(
                "kvs-controller: realtime: {msg}; running without it (on_refusal = \"degrade\")"
            );
            granted.refused.push(msg);
            Ok(())
        }
    };
    if rt.lock_memory {
        match os.lock_all() {
            Ok(()) => granted.memory_locked = true,
            Err(errno) => {
                let limit = os
                    .memlock_limit()
                    .map_or("unlimited".to_string(), |b| format!("{} KiB", b / 1024));
                refuse(
                    &mut granted,
                    format!(
                        "lock_memory: mlockall refused (errno {errno}); RLIMIT_MEMLOCK is {limit} \
                         (`ulimit -l`): raise it (`memlock unlimited` in \
                         /etc/security/limits.conf) or grant CAP_IPC_LOCK"
                    ),
                )?;
            }
        }
    }
    if let Some(p) = rt.priority {
        match os.set_fifo(p) {
            Ok(()) => granted.fifo_priority = Some(p),
            Err(errno) => {
                let why = if errno == EPERM {
                    let rtprio = os
                        .rtprio_limit()
                        .map_or("unlimited".into(), |l| l.to_string());
                    format!(
                        "the process lacks CAP_SYS_NICE and RLIMIT_RTPRIO is {rtprio} (`ulimit \
                         -r`): run as root, `setcap cap_sys_nice+ep` the binary, or set \
                         `rtprio {p}` in /etc/security/limits.conf"
                    )
                } else {
                    format!("errno {errno}")
                };
                refuse(
                    &mut granted,
                    format!("priority: SCHED_FIFO at {p} refused: {why}"),
                )?;
            }
        }
    }
    if rt.prefault_stack_kib > 0 {
        prefault_stack(rt.prefault_stack_kib.min(MAX_PREFAULT_KIB));
        granted.stack_prefaulted_kib = rt.prefault_stack_kib.min(MAX_PREFAULT_KIB);
    }
    Ok(granted)
}

/// Touches `kib` KiB of the calling thread's stack, 4 KiB a frame.
fn prefault_stack(kib: u32) {
    #[inline(never)]
    fn touch(frames: u32) {
        let mut page = [0u8; 4096];
        std::hint::black_box(&mut page);
        if frames > 1 {
            touch(frames - 1);
        }
        // Used after the call, so the frame (and its page) stays until the deepest is touched.
        std::hint::black_box(&page);
    }
    touch(kib.div_ceil(4));
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Refuses everything as an unprivileged process is refused.
    struct Unprivileged;
    impl Os for Unprivileged {
        fn set_fifo(&self, _: u8) -> Result<(), i32> {
            Err(EPERM)
        }
        fn lock_all(&self) -> Result<(), i32> {
            Err(12) // ENOMEM: over RLIMIT_MEMLOCK
        }
        fn memlock_limit(&self) -> Option<u64> {
            Some(8 << 20)
        }
        fn rtprio_limit(&self) -> Option<u64> {
            Some(0)
        }
    }

    fn all() -> RealtimeSection {
        RealtimeSection {
            priority: Some(80),
            lock_memory: true,
            prefault_stack_kib: 256,
            ..Default::default()
        }
    }

    #[test]
    fn a_refusal_fails_by_default_naming_what_is_missing() {
        let e = apply(&all(), &Unprivileged).unwrap_err().to_string();
        assert!(
            e.contains("RLIMIT_MEMLOCK is 8192 KiB") && e.contains("CAP_IPC_LOCK"),
            "{e}"
        );
        let only_fifo = RealtimeSection {
            lock_memory: false,
            ..all()
        };
        let e = apply(&only_fifo, &Unprivileged).unwrap_err().to_string();
        assert!(
            e.contains("CAP_SYS_NICE") && e.contains("RLIMIT_RTPRIO is 0"),
            "{e}"
        );
    }

    #[test]
    fn degraded_it_runs_on_and_reports_each_refusal() {
        let rt = RealtimeSection {
            on_refusal: OnRefusal::Degrade,
            ..all()
        };
        let g = apply(&rt, &Unprivileged).unwrap();
        assert_eq!(g.fifo_priority, None);
        assert!(!g.memory_locked);
        assert_eq!(g.stack_prefaulted_kib, 256);
        assert_eq!(g.refused.len(), 2, "{:?}", g.refused);
    }

    #[test]
    fn out_of_range_values_are_refused_before_asking() {
        for p in [0u8, 100] {
            let rt = RealtimeSection {
                priority: Some(p),
                ..Default::default()
            };
            assert!(rt.validate().is_err(), "priority {p}");
        }
        let rt = RealtimeSection {
            budget: Some(f64::NAN),
            ..Default::default()
        };
        assert!(rt.validate().is_err());
        assert!(all().validate().is_ok());
    }

    #[test]
    fn nothing_asked_nothing_done() {
        let g = apply(&RealtimeSection::default(), &Unprivileged).unwrap();
        assert_eq!(g, Granted::default());
    }
}
