//! Allocations on the `kvs-controller` tick path, counted by a counting global allocator for
//! the loop thread only, over a steady-state window of a 2.5 s run against the simulated robot
//! (MCAP logging on: the logging thread allocates, the tick only pushes into the lock-free
//! queue). The window is read off the controller's own status stream (its tick counter), so
//! start-up — node creation, iceoryx2 connection updates, whose count depends on timing — is
//! outside it. In iceoryx2 0.10 every `send` (copy or loan + send) allocates once on the heap
//! — measured below on a bare publisher — and the loop publishes twice per tick (command,
//! status). kvs's own tick code allocates nothing.
//!
//! (An earlier version differenced a 0.5 s and a 2 s run; start-up varied by hundreds of
//! allocations between runs, which read as 1.5–3.3 per tick.)

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use kvs_ipc::msg::ControllerStatus;
use kvs_ipc::process::{run, ProcessConfig, Wait};
use kvs_ipc::robot::Remote;
use kvs_ipc::{node, Names, Ports, Receiver};
use kvs_sim::Scenario;

#[global_allocator]
static GLOBAL: kvs_testkit::CountingAllocator = kvs_testkit::CountingAllocator;

/// The controller's tick counter (from its newest status) and the controller thread's
/// allocations, read right after it.
fn snapshot(status: &Receiver<ControllerStatus>, last: &mut u64) -> (u64, u64) {
    while let Some(st) = status.try_recv().unwrap() {
        *last = st.ticks;
    }
    (*last, kvs_testkit::tracked_allocations())
}

/// Runs the controller loop on its own thread and the simulated robot on another for 2.5 s;
/// returns the controller's (ticks, allocations) at the start and at the end of a steady-state
/// window (from tick 500 to the end of the run).
fn controller_window() -> ((u64, u64), (u64, u64)) {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let mut cfg = ProcessConfig::load(&root.join("configs/kvs-controller.toml")).unwrap();
    cfg.controller.modes.auto_engage = true;
    let prefix = format!("kvs/noalloc-{}", std::process::id());
    cfg.ipc.prefix = prefix.clone();
    cfg.ipc.wait = Wait::Spin;
    cfg.ipc.cpu = None;
    cfg.ipc.deadline = 0.05;
    cfg.controller.modes.joint_timeout = 0.05;
    let dir = std::env::temp_dir().join(format!("kvs-noalloc-{}", std::process::id()));
    if let Some(l) = cfg.log.as_mut() {
        l.mcap = dir.join("c.mcap");
    }
    let stop = Arc::new(AtomicBool::new(false));
    let s2 = stop.clone();
    let controller = std::thread::spawn(move || {
        kvs_testkit::track_this_thread();
        run(&cfg, s2).expect("controller loop").ticks
    });
    let watcher = node("kvs-noalloc-watch").unwrap();
    let ports = Ports::new(&watcher, Names::new(&prefix).unwrap());
    let status = ports.receiver::<ControllerStatus>("status").unwrap();
    let p2 = prefix.clone();
    let robot = std::thread::spawn(move || {
        let mut sc = Scenario::m16ib_swinging().unwrap();
        sc.duration = 2.5;
        let robot_node = node("kvs-noalloc-robot").unwrap();
        let ports = Ports::new(&robot_node, Names::new(&p2).unwrap());
        let mut remote = Remote::new(&ports, &sc.model, sc.dt, Wait::Spin, 5).unwrap();
        let mut plant = kvs_sim::Plant::new(&sc.model, sc.plant, &sc.q0).unwrap();
        assert!(remote
            .connect(&plant.measure(sc.dt), Duration::from_secs(20))
            .unwrap());
        sc.run(&mut remote).unwrap();
    });
    // The window opens at tick 500 and closes when the robot has run its 2.5 s (on an
    // overloaded machine the controller then has fewer than 2500 ticks).
    let mut last = 0;
    let mut start = None;
    let mut end = (0, 0);
    while !robot.is_finished() {
        end = snapshot(&status, &mut last);
        if start.is_none() && end.0 >= 500 {
            start = Some(end);
        }
        std::thread::sleep(Duration::from_micros(200));
    }
    let start = start.unwrap_or(end);
    robot.join().unwrap();
    stop.store(true, Ordering::Relaxed);
    let ticks = controller.join().unwrap();
    assert!(ticks >= end.0);
    let _ = std::fs::remove_dir_all(dir);
    (start, end)
}

/// Heap allocations of one iceoryx2 publish on a bare service (no kvs code).
fn iceoryx2_allocations_per_send() -> f64 {
    use iceoryx2::prelude::*;
    let n = node("kvs-noalloc-probe").unwrap();
    let name = format!("kvs/noalloc-probe-{}", std::process::id());
    let sn: ServiceName = name.as_str().try_into().unwrap();
    let svc = n
        .service_builder(&sn)
        .publish_subscribe::<u64>()
        .open_or_create()
        .unwrap();
    let publisher = svc.publisher_builder().create().unwrap();
    let subscriber = svc.subscriber_builder().create().unwrap();
    for _ in 0..10 {
        publisher.send_copy(1).unwrap();
        let _ = subscriber.receive().unwrap();
    }
    let a0 = kvs_testkit::thread_allocations();
    for _ in 0..1000 {
        publisher.send_copy(1).unwrap();
        let _ = subscriber.receive().unwrap();
    }
    (kvs_testkit::thread_allocations() - a0) as f64 / 1000.0
}

#[test]
fn the_controller_tick_allocates_only_inside_iceoryx2() {
    let per_send = iceoryx2_allocations_per_send();
    let ((k0, a0), (k1, a1)) = controller_window();
    let ticks = k1.saturating_sub(k0);
    let allocs = a1 - a0;
    let per_tick = allocs as f64 / ticks as f64;
    eprintln!(
        "controller thread: {allocs} allocations over ticks {k0}..{k1}: {per_tick:.3} per tick; \
         a bare iceoryx2 send: {per_send:.3}"
    );
    assert!(ticks >= 500, "the window has only {ticks} ticks");
    // Two publishes per tick (command, status), nothing else; the snapshot may straddle a
    // tick or two (a status read, then up to two more ticks' sends before the count is read).
    assert!(
        allocs as f64 <= 2.0 * per_send * ticks as f64 + 6.0,
        "{per_tick} allocations per tick"
    );
}
