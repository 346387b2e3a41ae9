#!/usr/bin/env python
"""Benchmark: stepping vehicles yourself (`hauv.Plant`, `hauv.gym.StationKeepingVector`)
against the sweep kernel (`hauv.monte_carlo`), in vehicle-steps per second, timed in the same
process on the same scenario (the paper's, 10 s), allocation (exact) and thread count.

1. The kernel: `monte_carlo(sc, runs=n, threads=t)` under `hauv.SlidingMode()`: plant, law,
   allocation and thrusters in Rust, the runs' metrics reduced as they go.
2. `Plant.step(tau)` at n vehicles: one Python call per control step, the force given (a
   fixed (n, 3) array, so the law's cost is not counted on this side: the plant does the
   kernel's work less the law's).
3. `StationKeepingVector(num_envs=n)` under random actions, uniform over the action box
   and drawn in the timed loop: observation, reward, episode ends and autoreset in numpy;
   with body-force actions (the default, allocated exactly) and with thruster commands.

Contenders are interleaved (round r of each before round r + 1 of any) so a slow spell of the
shared machine hits them all; the best round counts.

    python benches/plant.py [--vehicles 4096] [--threads 2] [--repeat 5] [--quick] [--markdown OUT]
"""

from __future__ import annotations

import os
import sys
import time

import numpy as np

import hauv

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))  # this folder: its shared helper
from _machine import parser, write_markdown  # noqa: E402


def kernel(sc, n, threads) -> float:
    t0 = time.perf_counter()
    hauv.monte_carlo(sc, runs=n, threads=threads, progress=False)
    return time.perf_counter() - t0


def plant_steps(sc, n, threads) -> float:
    plant = hauv.Plant(sc, vehicles=n, threads=threads)
    tau = np.tile([5.0, -5.0, 1.0], (n, 1))
    t0 = time.perf_counter()
    for _ in range(sc.steps):
        plant.step(tau)
    return time.perf_counter() - t0


def gym_steps(sc, n, threads, action="force") -> float:
    from hauv.gym import StationKeepingVector

    envs = StationKeepingVector(sc, num_envs=n, threads=threads, action=action)
    envs.reset(seed=0)
    rng = np.random.default_rng(0)
    low, high = envs.single_action_space.low, envs.single_action_space.high
    t0 = time.perf_counter()
    for _ in range(sc.steps):
        # Uniform over the action box, drawn in the loop (Box.sample() does the same draw
        # with more bookkeeping).
        envs.step(low + (high - low) * rng.random((n, low.size)))
    return time.perf_counter() - t0


def gym_phases(sc, n, threads) -> tuple[float, float, int, int]:
    """Median us per environment step with thruster commands before any episode has ended
    and over the last fifth of the run, and the episodes ended by then: the cost of
    restarts, which put vehicles in new packs and leave the old ones part empty."""
    from hauv.gym import StationKeepingVector

    envs = StationKeepingVector(sc, num_envs=n, threads=threads, action="thrust")
    envs.reset(seed=0)
    rng = np.random.default_rng(0)
    low, high = envs.single_action_space.low, envs.single_action_space.high
    times, first_end, ended = [], None, 0
    for k in range(sc.steps):
        a = low + (high - low) * rng.random((n, low.size))
        t0 = time.perf_counter()
        envs.step(a)
        times.append(time.perf_counter() - t0)
        if first_end is None and envs._ended.any():
            first_end = k
        ended += int(envs._ended.sum())
    first_end = sc.steps if first_end is None else first_end
    before = float(np.median(times[:first_end])) * 1e6 if first_end else float("nan")
    return before, float(np.median(times[-max(1, sc.steps // 5):])) * 1e6, ended, first_end


def main() -> int:
    ap = parser(__doc__, quick="a short scenario, one round: a smoke test")
    ap.add_argument("--vehicles", type=int, default=4096)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    duration = 0.5 if args.quick else 10.0
    if args.quick:
        args.repeat, args.vehicles = 1, min(args.vehicles, 256)
    sc = hauv.Scenario(duration=duration)
    n, t = args.vehicles, args.threads
    contenders = {"monte_carlo (kernel)": kernel, "Plant.step": plant_steps, "StationKeepingVector": gym_steps,
                  'StationKeepingVector(action="thrust")': lambda sc, n, t: gym_steps(sc, n, t, "thrust")}
    for f in contenders.values():  # warm up
        f(hauv.Scenario(duration=0.05), min(n, 64), t)
    best = {k: float("inf") for k in contenders}
    for _ in range(args.repeat):
        for k, f in contenders.items():
            best[k] = min(best[k], f(sc, n, t))
    # The fixed cost of one step, whatever the number of vehicles (the workers' round trip and
    # the Python call): Plant.step at 8 vehicles, in microseconds per call.
    fixed = min(plant_steps(sc, 8, t) for _ in range(args.repeat)) / sc.steps * 1e6
    before, late, ended, first_end = gym_phases(sc, n, t)
    base = n * sc.steps / best["monte_carlo (kernel)"]
    lines = ["| contender | vehicles | threads | M vehicle-steps/s | / kernel |", "|---|---:|---:|---:|---:|"]
    for k, s in best.items():
        v = n * sc.steps / s
        lines.append(f"| {k} | {n} | {t} | {v / 1e6:.2f} | {v / base:.2f} |")
    lines += ["", f"Plant.step at 8 vehicles, the fixed cost of a step: {fixed:.0f} us per call "
              f"({t} threads; at {n} vehicles a step takes {best['Plant.step'] / sc.steps * 1e6:.0f} us).",
              "", f"StationKeepingVector(action=\"thrust\"), one round: {before:.0f} us a step (median) before the "
              f"first episode ends (at step {first_end}), {late:.0f} us over the last fifth of the run ({ended} episode ends in the run, "
              "each restarting its vehicle in a new pack)."]
    print(f"hauv {hauv.__version__}; Scenario(duration={duration:g}) ({sc.steps} steps), exact allocation, "
          f"best of {args.repeat}")
    print("\n".join(lines))
    if args.markdown:
        write_markdown(args.markdown, f"Scenario(duration={duration:g}), exact allocation, best of {args.repeat} "
                       "interleaved rounds", lines)
    return 0


if __name__ == "__main__":
    sys.exit(main())
