//! Criterion benches of the core: allocation, one closed-loop step, one run.
//! `cargo bench -p hauv_core` (results in target/criterion).
#![allow(clippy::panic)] // a benchmark harness, not library code: failing loudly is right

use criterion::{criterion_group, criterion_main, Criterion};
use hauv_core::dynamics::Plant;
use hauv_core::lanes::{splat, Pack};
use hauv_core::nalgebra::{Vector2, Vector3, Vector4, Vector6};
use hauv_core::{
    AllocationMethod, Allocator, ClosedLoop, ControllerSpec, Scenario, SlidingMode, ThrusterLayout,
};
use std::hint::black_box;

fn allocation(c: &mut Criterion) {
    let a = Allocator::new(&ThrusterLayout::paper(), None).unwrap_or_else(|e| panic!("{e}"));
    let inside = Vector3::new(30.0, -20.0, 5.0);
    let shifted = a.matrix() * Vector4::new(120.0, -40.0, -40.0, -40.0);
    let beyond = Vector3::new(150.0, 80.0, 400.0);
    for (name, tau) in [("inside", inside), ("null_shift", shifted), ("beyond_limits", beyond)] {
        c.bench_function(&format!("allocate_exact_{name}"), |b| {
            b.iter(|| a.allocate(black_box(&tau), AllocationMethod::Exact))
        });
    }
    c.bench_function("allocate_pinv", |b| b.iter(|| a.allocate(black_box(&inside), AllocationMethod::Pinv)));
}

fn closed_loop(c: &mut Criterion) {
    let cl = ClosedLoop::new(
        Scenario::paper_simulation(),
        ControllerSpec::SlidingMode(SlidingMode::paper()),
        None,
        AllocationMethod::Exact,
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let smc = SlidingMode::paper();
    let plant = cl.plant(&[1.1; 13]).unwrap_or_else(|e| panic!("{e}"));
    // A state near station, heading settling: the common case of a run.
    let x = Vector6::new(0.02, 0.03, 1.5, 0.01, -0.02, 0.05);
    let vc = Vector2::new(0.25, 0.43);
    let nominal = cl.nominal;
    c.bench_function("closed_loop_step_one_vehicle", |b| {
        b.iter(|| cl.step(&smc, nominal.plant(), plant.plant(), black_box(&x), black_box(&vc)))
    });
    // The path every run takes: four vehicles per SIMD pack.
    let (nominal4, plant4) = (Plant::<Pack>::gather(&[&nominal]), Plant::<Pack>::gather(&[&plant]));
    let (x4, vc4) = (x.map(splat::<Pack>), vc.map(splat::<Pack>));
    c.bench_function("closed_loop_step_pack_of_4", |b| {
        b.iter(|| cl.step(&smc, &nominal4, &plant4, black_box(&x4), black_box(&vc4)))
    });
    let mut group = c.benchmark_group("run");
    group.sample_size(20);
    group.bench_function("paper_simulation_6000_steps", |b| b.iter(|| cl.run(black_box(7), &mut ())));
    group.finish();
}

criterion_group!(benches, allocation, closed_loop);
criterion_main!(benches);
