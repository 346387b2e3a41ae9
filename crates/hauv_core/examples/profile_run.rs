//! Runs the paper simulation many times, for profilers (`perf record`, callgrind).
#![allow(clippy::panic)] // a profiling harness, not library code: failing loudly is right
use hauv_core::{AllocationMethod, ClosedLoop, ControllerSpec, Scenario, SlidingMode};

fn main() {
    let cl = ClosedLoop::new(
        Scenario::paper_simulation(),
        ControllerSpec::SlidingMode(SlidingMode::paper()),
        None,
        std::env::args()
            .nth(2)
            .unwrap_or("exact".into())
            .parse::<AllocationMethod>()
            .unwrap_or_else(|e| panic!("{e}")),
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let runs: u64 = std::env::args().nth(1).and_then(|a| a.parse().ok()).unwrap_or(200);
    let seeds = hauv_core::montecarlo::run_seeds(0, 0, runs as usize);
    let t = std::time::Instant::now();
    let out = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap_or_else(|e| panic!("{e}"))
        .install(|| hauv_core::montecarlo::sweep(&cl, &seeds));
    let secs = t.elapsed().as_secs_f64();
    let steps = runs as f64 * cl.scenario.steps() as f64;
    println!(
        "{} runs, {:.2} M vehicle-steps/s, mean max err {:.4}",
        out.len(),
        steps / secs / 1e6,
        out.iter().map(|r| r.metrics.max_position_error_m).sum::<f64>() / runs as f64
    );
}
