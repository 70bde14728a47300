//! Every kvs-core algorithm on the tick path allocates nothing (counting global allocator).
#![allow(unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use kvs::core::dynamics::{
    aba, coriolis_matrix, coriolis_torque, crba, gravity, nonlinear_effects, rnea,
};
use kvs::core::kinematics::{forward_kinematics, frame_pose, jacobian, jacobian_dot_times_qdot};
use kvs::core::nalgebra::{SVector, Vector3};
use kvs::core::presets::m16ib;
use kvs::core::reduced::freeze_tail;
use kvs::core::wrist::{ArmBranch, ArmWrist};
use kvs::core::{Data, FrameId, Model};

struct Counting;

static ALLOCS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards to the system allocator; only counts calls.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn tick_path_algorithms_do_not_allocate() {
    let model = m16ib();
    let aw = ArmWrist::new(&model).unwrap();
    let mut d = Data::new(&model);
    let q = SVector::<f64, 6>::from_column_slice(&[0.1, 0.3, -0.2, 0.4, 0.5, -0.6]);
    let qd = SVector::<f64, 6>::from_element(0.3);
    let qdd = SVector::<f64, 6>::from_element(-0.7);
    let before = ALLOCS.load(Ordering::SeqCst);
    let mut sink = 0.0;
    for _ in 0..100 {
        forward_kinematics(&model, &mut d, &q);
        sink += frame_pose(&model, &d, FrameId::Tool).trans.x;
        sink += jacobian(&model, &d, FrameId::Tool)[(0, 0)];
        sink += jacobian_dot_times_qdot(&model, &mut d, &q, &qd, FrameId::Tool)[0];
        let tau = *rnea(&model, &mut d, &q, &qd, &qdd);
        sink += gravity(&model, &mut d, &q)[1];
        sink += nonlinear_effects(&model, &mut d, &q, &qd)[1];
        sink += coriolis_torque(&model, &mut d, &q, &qd)[1];
        sink += crba(&model, &mut d, &q)[(1, 1)];
        sink += coriolis_matrix(&model, &mut d, &q, &qd)[(1, 2)];
        sink += aba(&model, &mut d, &q, &qd, &tau)[0];
        let q3 = aw
            .inverse_position(&model, &Vector3::new(1.0, 0.1, 1.2), ArmBranch::FRONT_UP)
            .unwrap();
        sink += aw.wrist_jacobian(&model, &q3)[(0, 0)];
        let r1 = aw.arm_rotation(&model, &q3);
        sink += aw.wrist_angles(&r1, &r1, &[0.0; 3]).q[0];
        let reduced: Model<3> = freeze_tail(&model, &[q[3], q[4], q[5]]).unwrap();
        sink += reduced.link(2).inertia.mass;
    }
    let after = ALLOCS.load(Ordering::SeqCst);
    assert!(sink.is_finite());
    assert_eq!(after - before, 0, "allocations on the tick path");
}
