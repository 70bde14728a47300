//! Allocations on the `kvs-controller` tick path, counted per thread by a counting global
//! allocator: the loop thread's count for a 0.5 s and a 2 s run against the simulated robot
//! (MCAP logging on: the logging thread allocates, the tick only pushes into the lock-free
//! queue). The difference per extra tick is the iceoryx2 publisher's: in iceoryx2 0.10 every
//! `send` (copy or loan + send) allocates once on the heap — measured below on a bare
//! publisher — and the loop publishes twice per tick (command, status). kvs's own tick code
//! allocates nothing.
#![allow(unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use kvs_ipc::process::{run, ProcessConfig, Wait};
use kvs_ipc::robot::Remote;
use kvs_ipc::{node, Names, Ports};
use kvs_sim::Scenario;

struct Counting;

thread_local! {
    static ALLOCS: Cell<u64> = const { Cell::new(0) };
}

fn count() {
    let _ = ALLOCS.try_with(|c| c.set(c.get() + 1));
}

// SAFETY: forwards to the system allocator; only counts calls.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Runs the controller loop on its own thread against the simulated robot for `duration` s;
/// returns (allocations on the controller thread, ticks).
fn controller_allocations(duration: f64, tag: &str) -> (u64, u64) {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let mut cfg = ProcessConfig::load(&root.join("configs/kvs-controller.toml")).unwrap();
    let prefix = format!("kvs/noalloc-{}-{tag}", std::process::id());
    cfg.ipc.prefix = prefix.clone();
    cfg.ipc.wait = Wait::Spin;
    cfg.ipc.cpu = None;
    cfg.ipc.deadline = 0.05;
    cfg.controller.modes.joint_timeout = 0.05;
    let dir = std::env::temp_dir().join(format!("kvs-noalloc-{}-{tag}", std::process::id()));
    if let Some(l) = cfg.log.as_mut() {
        l.mcap = dir.join("c.mcap");
    }
    let stop = Arc::new(AtomicBool::new(false));
    let s2 = stop.clone();
    let th = std::thread::spawn(move || {
        let summary = run(&cfg, s2).expect("controller loop");
        (ALLOCS.with(|c| c.get()), summary.ticks)
    });
    let mut sc = Scenario::m16ib_swinging().unwrap();
    sc.duration = duration;
    let node = node(&format!("kvs-noalloc-robot-{tag}")).unwrap();
    let ports = Ports::new(&node, Names::new(&prefix).unwrap());
    let mut remote = Remote::new(&ports, &sc.model, sc.dt, Wait::Spin, 5).unwrap();
    let mut plant = kvs_sim::Plant::new(&sc.model, sc.plant, &sc.q0).unwrap();
    assert!(remote
        .connect(&plant.measure(sc.dt), Duration::from_secs(20))
        .unwrap());
    sc.run(&mut remote).unwrap();
    stop.store(true, Ordering::Relaxed);
    let r = th.join().unwrap();
    let _ = std::fs::remove_dir_all(dir);
    r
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
    let a0 = ALLOCS.with(|c| c.get());
    for _ in 0..1000 {
        publisher.send_copy(1).unwrap();
        let _ = subscriber.receive().unwrap();
    }
    (ALLOCS.with(|c| c.get()) - a0) as f64 / 1000.0
}

#[test]
fn the_controller_tick_allocates_only_inside_iceoryx2() {
    let per_send = iceoryx2_allocations_per_send();
    let (short, n_short) = controller_allocations(0.5, "short");
    let (long, n_long) = controller_allocations(2.0, "long");
    let per_tick = (long - short) as f64 / (n_long - n_short) as f64;
    eprintln!(
        "controller thread: {short} allocations over {n_short} ticks, {long} over {n_long}: \
         {per_tick:.3} per tick; a bare iceoryx2 send: {per_send:.3}"
    );
    assert!(n_long > n_short + 1000);
    // Two publishes per tick (command, status), nothing else.
    assert!(
        per_tick <= 2.0 * per_send + 0.01,
        "{per_tick} allocations per tick"
    );
}
