//! solve() against the brute-force 3^n oracle and the KKT conditions on random problems.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, clippy::needless_range_loop)]

mod common;
use common::*;
use hauv_core::allocation::{Facets, QpStatus};
use hauv_core::lanes::{Lanes, Mask, Real, Wide};
use hauv_core::MAX_THRUSTERS;
use nalgebra::{SVector, Vector3};
use proptest::prelude::*;

/// Relative agreement required with the oracle (of the box scale).
const TOL: f64 = 1e-9;

fn check(seed: u64, n: usize) -> Result<(), TestCaseError> {
    let c = random_case(seed, n);
    let a = c.alloc();
    let (u, info) = a.solve_with_info(&c.tau, &c.lo, &c.hi);
    prop_assert!(
        info.stage1_status != QpStatus::IterationLimit && info.stage2_status != QpStatus::IterationLimit
    );
    verify(&c, &u, &format!("{info:?}"))
}

/// U against the oracle: within the box, zero beyond n, the oracle's force and U, KKT.
fn verify(c: &Case, u: &V8, info: &str) -> Result<(), TestCaseError> {
    let n = c.n();
    for i in 0..n {
        prop_assert!(u[i] >= c.lo[i] && u[i] <= c.hi[i], "outside box at {i}: {u:?}");
    }
    for &x in u.iter().skip(n) {
        prop_assert_eq!(x, 0.0);
    }
    let o = oracle(c);
    let s = c.box_scale();
    // Rounding at tau's scale is all that can be asked once |tau| >> |Z|.
    let tau_mag = c.tau.iter().fold(0.0f64, |m, t| m.max(t.abs()));
    let tol_u = TOL * s + 1e-13 * tau_mag;
    // Stage 1: the delivered force (unique) and objective.
    let (f, fo) = (c.force(u), c.force(&o));
    let fs = c.col_scale() * s;
    let df = (0..3).fold(0.0f64, |m, r| m.max((f[r] - fo[r]).abs()));
    prop_assert!(
        df <= TOL * fs + 1e-13 * tau_mag * c.col_scale(),
        "force {f:?} vs oracle {fo:?} (diff {df:e}) case {c:?} info {info:?}"
    );
    // Stage 2: U itself (unique).
    let du = max_abs_diff(u, &o, n);
    prop_assert!(du <= tol_u, "U {u:?} vs oracle {o:?} (diff {du:e}) case {c:?} info {info:?}");
    let (k1, k2) = kkt(c, u);
    prop_assert!(k1 <= 1e-9 && k2 <= 1e-8, "KKT {k1:e} {k2:e} for {u:?}, case {c:?}");
    Ok(())
}

/// The lane-parallel closed form for forces beyond reach (`Facets`) on one case: whether it
/// served it, having checked its U against the oracle where it did.
fn check_facets(seed: u64, n: usize) -> Result<bool, TestCaseError> {
    let c = random_case(seed, n);
    let Some(facets) = Facets::new(&c.alloc()) else { return Ok(false) };
    let tau = Vector3::from(c.tau);
    let (u, served) = facets.project::<f64, MAX_THRUSTERS>(&tau, &SVector::from(c.lo), &SVector::from(c.hi));
    if served {
        verify(&c, &u.into(), "facets")?;
    }
    Ok(served)
}

/// Wherever the closed form serves a case its answer is the oracle's; and it serves a good
/// share of the cases (forces beyond reach on layouts in general position), so this test
/// does exercise it.
#[test]
fn facets_agree_with_the_oracle() {
    for n in 3..=8usize {
        let cases = if n <= 6 { 400 } else { 120 } * cases(1) as u64;
        let mut served = 0;
        for seed in 0..cases {
            if check_facets(seed * 7919 + n as u64, n).unwrap_or_else(|e| panic!("n = {n}, seed {seed}: {e}")) {
                served += 1;
            }
        }
        println!("n = {n}: the closed form served {served} of {cases} cases");
        assert!(served * 5 >= cases, "n = {n}: the closed form served {served} of {cases} cases");
    }
}

/// Each lane of a pack is its own vehicle: the closed form on 8 portable lanes gives each lane
/// the bits it gives that lane's case alone, whatever the other lanes ask (which facets they
/// make the pack look at). Layouts of 4 and 5 thrusters, 300 packs each.
#[test]
fn facets_lanes_are_independent() {
    // The paper's layout, and the first random 5-thruster layout in general position.
    let five = (0..).map(|seed| random_case(seed, 5)).find(|c| Facets::new(&c.alloc()).is_some()).map(|c| c.cols);
    for (n, cols) in [(4, paper_cols()), (5, five.unwrap_or_default())] {
        let base = Case { cols, w: vec![1.0; n], q: [1.0, 1.0, 4.0], ..random_case(11, n) };
        let Some(facets) = Facets::new(&base.alloc()) else { panic!("the {n}-thruster layout is not in general position") };
        let mut served_lanes = 0;
        for pack in 0..300u64 {
            // Each lane its own box and force (the columns, weights and priorities are the layout's).
            let lanes: Vec<Case> = (0..8u64)
                .map(|i| Case { cols: base.cols.clone(), w: base.w.clone(), q: base.q, ..random_case(1000 * pack + i, n) })
                .collect();
            let lane = |f: &dyn Fn(&Case) -> f64| Lanes::<8>::from_array(std::array::from_fn(|l| f(&lanes[l])));
            let tau = Vector3::new(lane(&|c| c.tau[0]), lane(&|c| c.tau[1]), lane(&|c| c.tau[2]));
            let lo = SVector::<Lanes<8>, 8>::from_fn(|i, _| lane(&|c| c.lo[i]));
            let hi = SVector::<Lanes<8>, 8>::from_fn(|i, _| lane(&|c| c.hi[i]));
            let (u, served) = facets.project(&tau, &lo, &hi);
            for (l, c) in lanes.iter().enumerate() {
                let (u1, s1) = facets.project(&Vector3::from(c.tau), &SVector::from(c.lo), &SVector::from(c.hi));
                assert_eq!(served.bitmask() >> l & 1 == 1, s1, "n = {n}, pack {pack}, lane {l}");
                if s1 {
                    served_lanes += 1;
                    for i in 0..n {
                        assert_eq!(u[i].extract(l).to_bits(), u1[i].to_bits(), "n = {n}, pack {pack}, lane {l}, thruster {i}");
                    }
                }
            }
        }
        assert!(served_lanes >= 300, "n = {n}: only {served_lanes} lanes were beyond reach");
    }
}

/// Boxes and forces scaled by 1e-300 .. 1e300 (an exact symmetry of the problem): wherever the
/// closed form serves a scaled case its U is the scalar solver's, scaled back; it serves none
/// whose squared residuals would overflow or underflow (it answered 0 there before it refused
/// them); and a non-finite force or bound is never served.
#[test]
fn facets_at_extreme_scales() {
    let mut served = 0;
    for seed in 0..300u64 {
        let c = random_case(seed, 4);
        let a = c.alloc();
        let Some(facets) = Facets::new(&a) else { continue };
        let reference = a.solve(&c.tau, &c.lo, &c.hi);
        for e in [-300, -200, -160, -100, 100, 155, 200, 300] {
            let s = 10f64.powi(e);
            let (tau, lo, hi) = (c.tau.map(|x| x * s), c.lo.map(|x| x * s), c.hi.map(|x| x * s));
            let (u, ok) = facets.project::<f64, MAX_THRUSTERS>(&Vector3::from(tau), &SVector::from(lo), &SVector::from(hi));
            if ok {
                served += 1;
                let scale = c.box_scale() * s;
                for i in 0..4 {
                    assert!((u[i] - reference[i] * s).abs() <= 1e-9 * scale, "seed {seed}, 1e{e}: {u:?} vs {reference:?}");
                }
            }
        }
        for bad in [f64::NAN, f64::INFINITY, -f64::INFINITY] {
            let tau = Vector3::new(bad, c.tau[1], c.tau[2]);
            assert!(!facets.project::<f64, MAX_THRUSTERS>(&tau, &SVector::from(c.lo), &SVector::from(c.hi)).1);
            let mut hi = c.hi;
            hi[1] = bad;
            assert!(!facets.project::<f64, MAX_THRUSTERS>(&Vector3::from(c.tau), &SVector::from(c.lo), &SVector::from(hi)).1);
        }
    }
    assert!(served > 100, "served {served}");
}

/// `ORACLE_SCALE=k` multiplies the number of cases (for long runs).
fn cases(base: u32) -> u32 {
    base * std::env::var("ORACLE_SCALE").ok().and_then(|s| s.parse().ok()).unwrap_or(1)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: cases(400), .. ProptestConfig::default() })]
    #[test]
    fn oracle_n3_to_6(seed in any::<u64>(), n in 3usize..=6) {
        check(seed, n)?;
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: cases(120), .. ProptestConfig::default() })]
    #[test]
    fn oracle_n7_8(seed in any::<u64>(), n in 7usize..=8) {
        check(seed, n)?;
    }
}

/// Deterministic sweep that reports the worst errors (run with --nocapture to see them).
#[test]
fn worst_error_report() {
    let per_n = 150 * cases(1) as u64;
    let mut worst_u = 0.0f64;
    let mut worst_f = 0.0f64;
    let mut worst_k = (0.0f64, 0.0f64);
    let mut max_steps = (0usize, 0usize, 0usize);
    let mut not_optimal = 0;
    let mut total = 0;
    for n in 3..=8usize {
        for seed in 0..per_n {
            let c = random_case(seed * 1000 + n as u64, n);
            let (u, info) = c.alloc().solve_with_info(&c.tau, &c.lo, &c.hi);
            let o = oracle(&c);
            let tau_mag = c.tau.iter().fold(0.0f64, |m, t| m.max(t.abs()));
            let s = c.box_scale();
            // Errors in units of the allowed tolerance scale (box, or tau's rounding when huge).
            let unit = s + 1e-4 * tau_mag;
            worst_u = worst_u.max(max_abs_diff(&u, &o, n) / unit);
            let (f, fo) = (c.force(&u), c.force(&o));
            let df = (0..3).fold(0.0f64, |m, r| m.max((f[r] - fo[r]).abs()));
            worst_f = worst_f.max(df / (c.col_scale() * unit));
            let k = kkt(&c, &u);
            worst_k = (worst_k.0.max(k.0), worst_k.1.max(k.1));
            max_steps = (
                max_steps.0.max(info.rounds),
                max_steps.1.max(info.stage1_steps),
                max_steps.2.max(info.stage2_steps),
            );
            if info.stage1_status != QpStatus::Optimal || info.stage2_status != QpStatus::Optimal {
                not_optimal += 1;
            }
            total += 1;
        }
    }
    println!(
        "{total} cases: worst |U - oracle| / box = {worst_u:.2e}, worst |TU - TU_oracle| / (|T| box) = {worst_f:.2e}, \
         worst KKT (stage 1, stage 2) = ({:.1e}, {:.1e}), max rounds {}, max stage-1 steps {}, max stage-2 steps {}, \
         non-optimal QP exits {not_optimal}",
        worst_k.0, worst_k.1, max_steps.0, max_steps.1, max_steps.2
    );
    assert!(worst_u <= 1e-9 && worst_f <= 1e-9 && worst_k.0 <= 1e-9 && worst_k.1 <= 1e-8);
}
