//! Steps a plant of many vehicles under a fixed force and prints vehicle-steps/s and the
//! time of one step, for profilers (`perf record`) and before/after comparisons of
//! `PlantRunner::step` against the sweep kernel (`profile_run`).
//! `profile_plant VEHICLES [STEPS] [THREADS] [exact|clip|pinv] [task]` (`task`: with the
//! default `hauv.gym` environment's observation, reward and episode ends evaluated).
#![allow(clippy::panic)] // a profiling harness, not library code: failing loudly is right
use hauv_core::lanes::Simd;
use hauv_core::{AllocationMethod, ClosedLoop, ControllerSpec, PlantRunner, Scenario, SlidingMode};

fn main() {
    let arg = |i: usize| std::env::args().nth(i);
    let n: usize = arg(1).and_then(|a| a.parse().ok()).unwrap_or(4096);
    let steps: usize = arg(2).and_then(|a| a.parse().ok()).unwrap_or(1000);
    let threads: usize = arg(3).and_then(|a| a.parse().ok()).unwrap_or(1);
    let method: AllocationMethod = arg(4).unwrap_or("exact".into()).parse().unwrap_or_else(|e| panic!("{e}"));
    let sc = Scenario { duration: steps as f64 * 0.01 + 1.0, ..Scenario::paper_simulation() };
    let cl = ClosedLoop::with_method(sc, ControllerSpec::SlidingMode(SlidingMode::paper()), method)
        .unwrap_or_else(|e| panic!("{e}"));
    let seeds = hauv_core::montecarlo::run_seeds(0, 0, n);
    // hauv.gym's default task for the paper's layout: every part, the default effort weight.
    let task = (arg(5).as_deref() == Some("task")).then(|| {
        let ts = cl.scenario.thrusters.thrusters();
        hauv_core::task::Task {
            target: [cl.scenario.target.x, cl.scenario.target.y, cl.scenario.target.z],
            parts: vec![hauv_core::task::Part::PositionError, hauv_core::task::Part::HeadingError, hauv_core::task::Part::Velocity],
            watch_radius_sq: 25.0,
            end_time: 1e9,
            effort: Some(0.1),
            inv_hi: ts.iter().map(|t| 1.0 / t.forward_max).collect(),
            inv_lo: ts.iter().map(|t| 1.0 / t.reverse_max).collect(),
        }
    });
    let mut plant = PlantRunner::with_task(cl, &seeds, threads, Simd::best(), task).unwrap_or_else(|e| panic!("{e}"));
    for (i, t) in plant.tau_mut().iter_mut().enumerate() {
        *t = [5.0, -5.0, 1.0][i % 3];
    }
    let t = std::time::Instant::now();
    for _ in 0..steps {
        plant.step(false).unwrap_or_else(|e| panic!("{e}"));
    }
    let secs = t.elapsed().as_secs_f64();
    println!(
        "{n} vehicles, {threads} threads: {:.2} M vehicle-steps/s, {:.1} us a step, x0 {:.4}",
        (n * steps) as f64 / secs / 1e6,
        secs / steps as f64 * 1e6,
        plant.state()[0]
    );
}
