#!/usr/bin/env python
"""Benchmark: stepping vehicles yourself (`hauv.Plant`, `hauv.gym.StationKeepingVector`)
against the sweep kernel (`hauv.monte_carlo`), in vehicle-steps per second, timed in the same
process on the same scenario (the paper's, 10 s), allocation (exact) and thread count.

1. The kernel: `monte_carlo(sc, runs=n, threads=t)` under `hauv.SlidingMode()`: plant, law,
   allocation and thrusters in Rust, the runs' metrics reduced as they go.
2. `Plant.step(tau)` at n vehicles: one Python call per control step, the force given (a
   fixed (n, 3) array, so the law's cost is not counted on this side: the plant does the
   kernel's work less the law's).
   `Plant.step(thrust=u)` under random thruster commands, and the same on the plant of a
   `StationKeepingVector(action="thrust")`, which also evaluates the environments'
   observations, rewards and episode ends after each step (their difference is its cost).
3. `StationKeepingVector(num_envs=n)` under random actions, uniform over the action box
   and drawn in the timed loop (the observation, reward and episode ends evaluated by the
   plant's threads, the autoreset's bookkeeping in numpy), with body-force actions (the
   default, allocated exactly) and with thruster commands; and one run of three episodes'
   length with thruster commands, step by step: its median step before the first episode
   ends and over its last third, when the environments restart at scattered steps.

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


def thrust_steps(sc, n, threads, task=False) -> float:
    """`Plant.step(thrust=u)` under random commands drawn before the loop (the same for
    every contender); with `task`, the plant of a `StationKeepingVector(action="thrust")`,
    which evaluates the observation, reward and episode ends after each step: the
    difference is what that evaluation costs."""
    if task:
        from hauv.gym import StationKeepingVector

        # A watch circle and an episode no random command leaves: no restarts.
        plant = StationKeepingVector(sc, num_envs=n, threads=threads, action="thrust", watch_radius=1e9,
                                     max_time=1e9).plant
    else:
        plant = hauv.Plant(sc, vehicles=n, threads=threads)
    hi, lo = np.asarray(sc.thrusters.forward_max), np.asarray(sc.thrusters.reverse_max)
    rng = np.random.default_rng(0)
    commands = [-lo + (hi + lo) * rng.random((n, hi.size)) for _ in range(16)]
    t0 = time.perf_counter()
    for k in range(sc.steps):
        plant.step(thrust=commands[k % 16])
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
    """Median us per environment step with thruster commands, over three episodes' length,
    before any episode has ended and over the last third of the run, the episodes ended in
    the run and the step of the first end: what restarts cost (in this loop, without
    failures, a vehicle restarts in its own lane)."""
    from hauv.gym import StationKeepingVector

    envs = StationKeepingVector(sc, num_envs=n, threads=threads, action="thrust")
    envs.reset(seed=0)
    rng = np.random.default_rng(0)
    low, high = envs.single_action_space.low, envs.single_action_space.high
    times, first_end, ended = [], None, 0
    steps = 3 * sc.steps
    for k in range(steps):
        a = low + (high - low) * rng.random((n, low.size))
        t0 = time.perf_counter()
        envs.step(a)
        times.append(time.perf_counter() - t0)
        if first_end is None and envs._ended.any():
            first_end = k
        ended += int(envs._ended.sum())
    first_end = steps if first_end is None else first_end
    before = float(np.median(times[:first_end])) * 1e6 if first_end else float("nan")
    return before, float(np.median(times[-max(1, steps // 3):])) * 1e6, ended, first_end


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
    contenders = {"monte_carlo (kernel)": kernel, "Plant.step": plant_steps,
                  "Plant.step(thrust=u)": thrust_steps,
                  "Plant.step(thrust=u), the environment's plant": lambda sc, n, t: thrust_steps(sc, n, t, task=True),
                  "StationKeepingVector": gym_steps,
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
              "", f"StationKeepingVector(action=\"thrust\"), one run of {3 * sc.steps} steps: {before:.0f} us a step "
              f"(median) before the first episode ends (at step {first_end}), {late:.0f} us over the last third "
              f"({ended} episode ends in the run, each restarting its vehicle in its lane)."]
    print(f"hauv {hauv.__version__}; Scenario(duration={duration:g}) ({sc.steps} steps), exact allocation, "
          f"best of {args.repeat}")
    print("\n".join(lines))
    if args.markdown:
        write_markdown(args.markdown, f"Scenario(duration={duration:g}), exact allocation, best of {args.repeat} "
                       "interleaved rounds", lines)
    return 0


if __name__ == "__main__":
    sys.exit(main())
