//! The closed loop allocates nothing per step: a run's number of heap allocations does not
//! grow with its number of steps. Counted with a global allocator wrapper (which needs
//! `unsafe impl GlobalAlloc`; it only forwards to the system allocator).
#![allow(unsafe_code)]
#![allow(clippy::panic)] // a test: failing loudly is right

use hauv_core::{AllocationMethod, ClosedLoop, ControllerSpec, Scenario, SlidingMode};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

struct Counting;

thread_local! {
    // Per thread, so that the test harness's own threads (output capture, timing) cannot
    // add to a run's count; const-initialised, so reading it never allocates.
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn allocations_so_far() -> usize {
    ALLOCATIONS.with(Cell::get)
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        // try_with: the slot is gone while the thread's locals are being torn down.
        let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Heap allocations of one packed run of `sc`, which must saturate (so that the scalar
/// exact solver runs too).
fn allocations_of_a_run(sc: Scenario) -> usize {
    let cl = ClosedLoop::with_method(
        sc,
        ControllerSpec::SlidingMode(SlidingMode::paper()),
        AllocationMethod::Exact,
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let before = allocations_so_far();
    let out = cl.run_lanes(&[1, 2, 3, 4], &mut [(); 4]);
    let after = allocations_so_far();
    assert!(out.iter().all(|r| !r.diverged && r.metrics.saturated_fraction > 0.0));
    after - before
}

/// Eight thrusters, lagging and rate-limited, one of them failing.
fn general(duration: f64) -> Scenario {
    use hauv_core::{Faults, ThrusterFault, ThrusterLayout};
    let mut ts =
        ThrusterLayout::ring(8, 0.35, 1.0, 40.0).unwrap_or_else(|e| panic!("{e}")).thrusters().to_vec();
    for t in ts.iter_mut() {
        t.time_constant = 0.1;
        t.rate_limit = Some(500.0);
    }
    let fault = ThrusterFault { thruster: 3, at: 0.5, remaining: 0.0, known_after: Some(0.2), kind: hauv_core::FaultKind::Loss, value: 0.0, detector: None };
    Scenario {
        duration,
        thrusters: ThrusterLayout::new(&ts).unwrap_or_else(|e| panic!("{e}")),
        faults: Faults::new(&[fault]).unwrap_or_else(|e| panic!("{e}")),
        ..Scenario::paper_simulation()
    }
}

#[test]
fn allocations_do_not_grow_with_steps() {
    let paper = |duration| Scenario { duration, ..Scenario::paper_simulation() };
    for (name, make) in [("paper", &paper as &dyn Fn(f64) -> Scenario), ("eight thrusters", &general)] {
        let short = allocations_of_a_run(make(2.0)); // 200 steps, saturated ones included
        let long = allocations_of_a_run(make(20.0)); // 2000 steps
        assert_eq!(short, long, "{name}: allocations per run: {short} for 200 steps, {long} for 2000");
    }
}
