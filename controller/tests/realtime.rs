//! The real-time loop does not allocate: after warm-up, NMPC iterations (with obstacles, starting,
//! walking, stopping, and the recovery QP) make no heap allocation, nor does the online dynamic
//! filter's pass on each iteration's plan. The tests take turns: the counter is global.

mod common;

use footfall::obstacles::Obstacle;
use footfall::wpg::{InitialState, Wpg};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;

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
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

#[test]
fn nmpc_iterations_do_not_allocate() {
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let s = common::settings();
    let mut w = Wpg::new(s.clone(), InitialState::standing(0.0, 0.0, 0.0, s.robot.feet_distance)).unwrap();
    let forces = vec![[0.0; 2]; s.timing.substeps()];
    // Counts in NMPC samples, whatever the re-planning period.
    let per_sample = s.timing.replans_per_sample();
    let run = |w: &mut Wpg, cmd: [f64; 3], n: usize, counted: bool| {
        w.set_command(cmd).unwrap();
        COUNTING.store(counted, Ordering::SeqCst);
        for _ in 0..n * per_sample {
            std::hint::black_box(w.step(&forces));
        }
        COUNTING.store(false, Ordering::SeqCst);
    };
    // Warm-up: every mode and schedule once (buffers and factor caches reach their size), with
    // the step timing candidates (away from obstacles) and without.
    run(&mut w, [-0.15, 0.0, 0.0], 60, false);
    w.set_obstacles(&[Obstacle { x: 1.5, y: 0.0, radius: 0.23 }]).unwrap();
    run(&mut w, [0.2, 0.0, 0.0], 60, false);
    run(&mut w, [0.0; 3], 60, false);
    run(&mut w, [0.2, 0.0, 0.1], 60, false);
    ALLOCATIONS.store(0, Ordering::SeqCst);
    run(&mut w, [0.2, 0.0, 0.0], 150, true);
    run(&mut w, [0.0; 3], 60, true);
    run(&mut w, [0.15, 0.0, 0.1], 60, true);
    let n = ALLOCATIONS.load(Ordering::SeqCst);
    assert_eq!(n, 0, "{n} heap allocations in 270 NMPC samples of iterations");
}

#[test]
fn online_filter_passes_do_not_allocate() {
    use footfall::filter::online::OnlineFilter;
    use footfall::filter::FilterSettings;
    use footfall::multibody::hrp2;
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let mut s = common::settings();
    s.timing.replan_period = s.timing.sample_period;
    for reinitialise in [false, true] {
        s.filter.reinitialise_nmpc = reinitialise;
        let mut w = Wpg::new(s.clone(), InitialState::standing(0.0, 0.0, 0.0, s.robot.feet_distance)).unwrap();
        let mut online = OnlineFilter::new(hrp2::model(), &s, FilterSettings::default()).unwrap();
        w.set_command([0.2, 0.0, 0.0]).unwrap();
        let forces = vec![[0.0; 2]; s.timing.substeps()];
        for _ in 0..40 {
            w.step(&forces);
            online.update(&mut w).unwrap();
        }
        ALLOCATIONS.store(0, Ordering::SeqCst);
        let mut passes = 0;
        for _ in 0..40 {
            w.step(&forces);
            COUNTING.store(true, Ordering::SeqCst);
            let r = online.update(&mut w);
            COUNTING.store(false, Ordering::SeqCst);
            r.unwrap();
            passes += 1;
        }
        let n = ALLOCATIONS.load(Ordering::SeqCst);
        assert_eq!(n, 0, "{n} heap allocations in {passes} online filter passes (reinitialise_nmpc = {reinitialise})");
    }
}
