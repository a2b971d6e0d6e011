//! The real-time loop does not allocate: after warm-up, NMPC iterations (with obstacles, starting,
//! walking, stopping, and the recovery QP) make no heap allocation.

mod common;

use footfall::formulation::Obstacle;
use footfall::wpg::{InitialState, Wpg};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

struct Counting;
static COUNTING: AtomicBool = AtomicBool::new(false);
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn nmpc_iterations_do_not_allocate() {
    let s = common::settings();
    let mut w = Wpg::new(s.clone(), InitialState::standing(0.0, 0.0, 0.0, s.robot.feet_distance)).unwrap();
    w.set_obstacles(&[Obstacle { x: 1.5, y: 0.0, radius: 0.23 }]).unwrap();
    let forces = vec![[0.0; 2]; s.timing.substeps()];
    let mut run = |w: &mut Wpg, cmd: [f64; 3], n: usize, counted: bool| {
        w.set_command(cmd).unwrap();
        COUNTING.store(counted, Ordering::SeqCst);
        for _ in 0..n {
            std::hint::black_box(w.step(&forces));
        }
        COUNTING.store(false, Ordering::SeqCst);
    };
    // Warm-up: every mode and schedule once (buffers and factor caches reach their size).
    run(&mut w, [0.2, 0.0, 0.0], 60, false);
    run(&mut w, [0.0; 3], 60, false);
    run(&mut w, [0.2, 0.0, 0.1], 60, false);
    ALLOCATIONS.store(0, Ordering::SeqCst);
    run(&mut w, [0.2, 0.0, 0.0], 150, true);
    run(&mut w, [0.0; 3], 60, true);
    run(&mut w, [0.15, 0.0, 0.1], 60, true);
    let n = ALLOCATIONS.load(Ordering::SeqCst);
    assert_eq!(n, 0, "{n} heap allocations in 270 NMPC iterations");
}
