"""Capability envelopes: the strongest current a vehicle can hold its station in, per
direction, intact and with each single thruster failed (docs/model.md §11).

In the spirit of DP capability plots (DNV-ST-0111) with the ocean current in place of the
wind: `method="static"` is Level 1, a static balance of the current's load on the vehicle
at rest against what the thrusters can deliver; `method="simulate"` is Level 3, a Monte
Carlo of the closed loop at each probed current.

Directions are those the current flows toward, relative to the bow, measured from the bow
toward starboard (body x toward body y), in degrees. With the vehicle at heading 0 this is
also the current's earth-frame direction (from north toward east), as hauv.Current has it.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Optional, Union

import numpy as np

from .._optional import require
from .._validate import HauvTypeError, ParameterError, angle_rad, choice, count, flag, instance, real
from ..model.control import LAW_NAMES, LAW_TYPES, Law, SlidingMode
from ..model.current import Current
from ..model.measured_current import MeasuredCurrent
from ..model.faults import ThrusterFault
from ..model.scenario import Scenario
from ..model.thrusters import ThrusterLayout, allocate
from ..model.vehicle import Vehicle, VehicleParams
from ..results.capability import Capability, HoldingPower
from .montecarlo import monte_carlo

METHODS = ("static", "simulate")
ALLOCATIONS = ("exact", "clip")
# Relative force mismatch below which the exact allocator's answer counts as delivering
# the holding force (its solve is exact to rounding).
FEASIBILITY_RTOL = 1e-9
# More directions than this is a typo (0.1 deg steps give 3600).
MAX_DIRECTIONS = 3600
# The strongest current asked about, m/s (max_speed, holding_power's speed).
MAX_SPEED = 100.0


def holding_force(vehicle: Vehicle, speed: float, direction_deg: float) -> np.ndarray:
    """The body force [X, Y, N] that keeps the vehicle at rest (nu = 0, heading 0) in a
    current of `speed` m/s flowing toward `direction_deg` relative to the bow: with nu_r =
    -nu_c the plant's M nu_dot = tau - C_A(nu_r) nu_r - D(nu_r) nu_r vanishes for tau =
    C_A(nu_r) nu_r + D(nu_r) nu_r. Read off the plant itself: tau = -M nu_dot at tau = 0."""
    instance("vehicle", vehicle, Vehicle, "a hauv.Vehicle")
    speed = real("speed", speed)
    if not (speed >= 0.0 and math.isfinite(speed)):
        raise ParameterError(f"speed = {speed!r} is invalid: must be finite and >= 0 m/s")
    a = angle_rad("direction_deg", math.radians(real("direction_deg", direction_deg)))
    nu_dot = vehicle.derivative(np.zeros(6), np.zeros(3), (speed * math.cos(a), speed * math.sin(a)))[3:]
    return -vehicle.mass_matrix() @ nu_dot


def _box(layout: ThrusterLayout, failed: Optional[int], margin: float) -> tuple[np.ndarray, np.ndarray]:
    """Each thruster's limits less the margin, and [0, 0] for a failed one."""
    keep = 1.0 - margin
    lo, hi = -keep * layout.reverse_max, keep * layout.forward_max
    if failed is not None:
        lo[failed] = hi[failed] = 0.0
    return lo, hi


def clip_thrusts(layout: ThrusterLayout, tau: np.ndarray, dead: np.ndarray, weights=None) -> Optional[np.ndarray]:
    """The thrusts with which clipping holds tau in steady state, or None if none does.

    The allocator clips T_W^+ tau' (T_W^+ the weighted pseudo-inverse of the whole layout;
    a dead thruster's share is lost, nothing is redistributed) and a controller's feedback
    raises its command tau' until the thrusters deliver tau: T P T_W^+ tau' = tau, with P
    zeroing the dead thrusters. Where T P T_W^+ is invertible this gives one command, and
    its thrusts U = P T_W^+ (T P T_W^+)^-1 tau; intact, U = T_W^+ tau itself. Where it is
    singular (a failure leaves too few thrusters for every direction), tau is held if it lies
    in its range: every command tau' that solves the loop then gives the same thrusts (the
    live thrusters' columns are independent), and the least-squares one is taken."""
    pinv = np.column_stack([allocate(e, layout, method="pinv", weights=weights) for e in np.eye(3)])
    keep = np.diag((~np.asarray(dead, dtype=bool)).astype(float))
    loop = layout.matrix() @ keep @ pinv
    if np.linalg.cond(loop) <= 1e12:
        return keep @ pinv @ np.linalg.solve(loop, tau)
    command, *_ = np.linalg.lstsq(loop, tau, rcond=1e-12)
    if np.max(np.abs(loop @ command - tau)) > FEASIBILITY_RTOL * max(1.0, float(np.max(np.abs(tau)))):
        return None  # beyond what the live thrusters can push in any amount
    return keep @ pinv @ command


def steady_thrusts(layout: ThrusterLayout, tau: np.ndarray, lo: np.ndarray, hi: np.ndarray, allocation: str,
                   weights=None, dead=None) -> Optional[np.ndarray]:
    """The thrusts (N,) with which the thrusters within [lo, hi] deliver tau in steady state
    under the `allocation`'s rule, or None where they do not. "exact": the exact allocator's
    U within the box (the least U^T W U with T U = tau), where T U = tau. "clip": the thrusts
    clipping settles on (`clip_thrusts`; `dead` marks failed thrusters, default those with
    lo = hi = 0), where they already lie in the box, since clipping them further bends the
    force away from tau."""
    choice("allocation", allocation, ALLOCATIONS)
    if allocation == "clip":
        dead = (np.asarray(lo) == 0.0) & (np.asarray(hi) == 0.0) if dead is None else dead
        u = clip_thrusts(layout, tau, dead, weights)
        if u is None:
            return np.zeros(len(layout)) if np.all(tau == 0.0) else None
        slack = FEASIBILITY_RTOL * max(1.0, float(np.max(np.abs(u))))
        return u if np.all(u >= lo - slack) and np.all(u <= hi + slack) else None
    u = allocate(tau, layout, method="exact", weights=weights, bounds=(lo, hi))
    miss = np.max(np.abs(layout.matrix() @ u - tau))
    return u if miss <= FEASIBILITY_RTOL * max(1.0, float(np.max(np.abs(tau)))) else None


def can_deliver(layout: ThrusterLayout, tau: np.ndarray, lo: np.ndarray, hi: np.ndarray, allocation: str,
                weights=None, dead=None) -> bool:
    """Whether the thrusters within [lo, hi] deliver tau in steady state. "exact": some U in
    the box has T U = tau (the exact allocator returns tau itself whenever one exists).
    "clip": the thrusts clipping settles on (`clip_thrusts`; `dead` marks failed
    thrusters, default those with lo = hi = 0) already lie in the box, since clipping
    them further bends the force away from tau (see `steady_thrusts`)."""
    return steady_thrusts(layout, tau, lo, hi, allocation, weights, dead) is not None


def _electric(layout: ThrusterLayout, thrust: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each thruster's command, current (A) and electrical power (W) delivering `thrust`:
    the curve's inverse (`ThrusterCurve.command_for`, the rule of the kernel's energy
    metrics), then its current and power there. NaN for a thruster without a curve."""
    n = len(layout)
    command, amps, watts = np.full(n, math.nan), np.full(n, math.nan), np.full(n, math.nan)
    for i, t in enumerate(layout.thrusters):
        if t.curve is None:
            continue
        # Within the curve's limits: an allocator's answer at a limit may pass it by rounding.
        f = min(max(float(thrust[i]), -t.curve.reverse_max), t.curve.forward_max)
        command[i] = t.curve.command_for(f)
        amps[i], watts[i] = t.curve.current(command[i]), t.curve.power(command[i])
    return command, amps, watts


def _total_power(layout: ThrusterLayout, watts: np.ndarray) -> float:
    """The power of the thrusters with curves together, W (NaN without any)."""
    return float(np.sum(watts[~np.isnan(watts)])) if layout.has_curves else math.nan


def holding_power(vehicle: VehicleParams, thrusters: ThrusterLayout, speed: float, direction_deg: float, *,
                  allocation: str = "exact", margin: float = 0.0, failed: Optional[int] = None,
                  weights=None) -> HoldingPower:
    """The electrical power it costs to hold station in a steady current (docs/model.md §11,
    "Holding power").

    The holding force of `speed` m/s toward `direction_deg` (`holding_force`: the vehicle
    at rest, heading 0) goes to the thrusters as the capability envelope's static balance
    has it (`allocation` "exact": the exact allocator's thrusts, the least U^T W U within
    the limits less `margin`; "clip": the thrusts clipping settles on). Each thruster with
    a `hauv.ThrusterCurve` then runs at the command of least magnitude that gives its
    thrust (`ThrusterCurve.command_for`, flat in the dead band) and draws volts x current
    there: the rule of the runs' energy metrics (`energy_wh`, `mean_power_w`).

    Parameters
    ----------
    vehicle : hauv.VehicleParams
        The vehicle.
    thrusters : hauv.ThrusterLayout
        Its thrusters; those with curves count (a layout without any gives NaN power).
    speed : float
        The current's speed, m/s, in [0, 100].
    direction_deg : float
        Where the current flows toward, relative to the bow, toward starboard, deg.
    allocation : {"exact", "clip"}, default "exact"
        How the holding force is shared, as in `hauv.capability`.
    margin : float, default 0.0
        The fraction in [0, 1) of every thruster's limits held in reserve.
    failed : int, optional
        A thruster dead from the start (delivering 0 N), known to the allocator.
    weights : sequence of float, optional
        The allocator's thruster weights (as `hauv.allocate`'s).

    Returns
    -------
    hauv.HoldingPower
        The holding force, each thruster's thrust, command, current and power, and the
        total power `power_w` (W) and `energy_wh_per_hour` (Wh).

    Raises
    ------
    hauv.HauvTypeError
        A value of the wrong kind (a string for a speed, a bool for a thruster index, ...).
    hauv.ParameterError
        A value out of range, or a current the thrusters cannot hold (`speed`: beyond the
        envelope in that direction).

    Examples
    --------
    >>> import hauv
    >>> rov = hauv.ThrusterLayout.bluerov2_heavy(curve=hauv.ThrusterCurve.t200(16.0))
    >>> hold = hauv.holding_power(hauv.VehicleParams.bluerov2_heavy(), rov, 0.3, 180.0)
    >>> round(hold.power_w, 1), hold.energy_wh_per_hour == hold.power_w
    (59.8, True)
    """
    vehicle = instance("vehicle", vehicle, VehicleParams, "a hauv.VehicleParams")
    thrusters = instance("thrusters", thrusters, ThrusterLayout, "a hauv.ThrusterLayout")
    speed = real("speed", speed)
    if not 0.0 <= speed <= MAX_SPEED:
        raise ParameterError(f"speed = {speed!r} is invalid: must be in [0, {MAX_SPEED:g}] m/s")
    direction = real("direction_deg", direction_deg)
    choice("allocation", allocation, ALLOCATIONS)
    margin = _margin(margin)
    if failed is not None:
        failed = count("failed", failed, 0, len(thrusters) - 1)
    plant = Vehicle(vehicle)
    tau = holding_force(plant, speed, direction)
    lo, hi = _box(thrusters, failed, margin)
    dead = np.arange(len(thrusters)) == failed
    u = steady_thrusts(thrusters, tau, lo, hi, allocation, weights, dead)
    if u is None:
        raise ParameterError(f"speed = {speed!r} m/s is invalid toward {direction:g} deg: the thrusters cannot hold it "
                             f"(allocation {allocation!r}, margin {margin:g}"
                             + ("" if failed is None else f", thruster {failed} failed")
                             + "; hauv.capability gives the strongest current held)")
    command, amps, watts = _electric(thrusters, u)
    return HoldingPower(speed=speed, direction_deg=direction, force=tau, thrust=u, command=command, current_a=amps,
                        thruster_power_w=watts, power_w=_total_power(thrusters, watts), allocation=allocation,
                        margin=margin, failed=failed)


def _margin(margin) -> float:
    margin = real("margin", margin)
    if not 0.0 <= margin < 1.0:
        raise ParameterError(f"margin = {margin!r} is invalid: must be a fraction in [0, 1)")
    return margin


def _largest_speed(holds, max_speed: float, tolerance: float, scan: int) -> float:
    """The largest V in [0, max_speed] with holds(v) for every v up to V, to `tolerance`.

    The holding force is not a ray in V (linear and quadratic drag point in different
    directions off the axes), so feasibility need not be one interval in V: a coarse scan
    of `scan` speeds finds the first speed that fails, and bisection then narrows the
    step before it. max_speed itself is returned when every speed scanned holds."""
    grid = np.linspace(0.0, max_speed, scan + 1)[1:]
    lo = 0.0
    for v in grid:
        if not holds(float(v)):
            hi = float(v)
            break
        lo = float(v)
    else:
        return max_speed
    # The iteration cap only matters if tolerance is near the spacing of doubles at V.
    for _ in range(200):
        if hi - lo <= tolerance:
            break
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if holds(mid) else (lo, mid)
    return lo


def check_directions(directions_deg) -> np.ndarray:
    """`directions_deg` as a float array of finite angles in degrees (at least one), or a
    HauvTypeError/ParameterError naming it (capability and recovery sweep directions)."""
    if isinstance(directions_deg, (str, bytes, dict, set, frozenset)):
        raise HauvTypeError(f"directions_deg must be a sequence of angles in degrees, got {type(directions_deg).__name__}")
    try:
        seq = list(directions_deg)
    except TypeError as exc:
        raise HauvTypeError(f"directions_deg must be a sequence of angles in degrees, "
                            f"got {type(directions_deg).__name__}") from exc
    d = np.array([real("directions_deg", x) for x in seq], dtype=float)
    if d.size == 0:
        raise ParameterError("directions_deg is empty: give at least one direction")
    if not np.all(np.isfinite(d)):
        raise ParameterError(f"directions_deg = {d[~np.isfinite(d)][0]!r} is invalid: must be finite")
    if np.any(np.abs(d) > 36000.0):
        raise ParameterError("directions_deg is invalid: every direction must be within +-36000 deg")
    if d.size > MAX_DIRECTIONS:
        raise ParameterError(f"directions_deg has {d.size} directions: at most {MAX_DIRECTIONS}")
    return d


def _failures(failed, n: int) -> list:
    """Which single failures to compute: "all" (default), None (intact only), one thruster
    index or a list of them (each once, in the order given)."""
    if failed is None:
        return []
    if isinstance(failed, str):
        if failed != "all":
            raise ParameterError(f"failed = {failed!r} is invalid: must be 'all', None, a thruster index or a list of them")
        return list(range(n))
    if isinstance(failed, (list, tuple)) or (isinstance(failed, np.ndarray) and failed.ndim == 1):
        if len(failed) == 0:
            raise ParameterError("failed = [] is invalid: give None for the intact vehicle only")
        return list(dict.fromkeys(count(f"failed[{i}]", f, 0, n - 1) for i, f in enumerate(failed)))
    return [count("failed", failed, 0, n - 1)]


def capability(
    vehicle: Optional[VehicleParams] = None,
    thrusters: Optional[ThrusterLayout] = None,
    directions_deg=range(0, 360, 10),
    method: str = "static",
    *,
    allocation: str = "exact",
    margin: float = 0.0,
    max_speed: float = 3.0,
    tolerance: Optional[float] = None,
    failed="all",
    weights=None,
    controller: Optional[Law] = None,
    runs: Optional[int] = None,
    radius: Optional[float] = None,
    duration: Optional[float] = None,
    dt: Optional[float] = None,
    uncertainty: Optional[float] = None,
    current: Optional[Union[Current, MeasuredCurrent]] = None,
    seed: Optional[int] = None,
    threads: Optional[int] = None,
    progress: bool = False,
) -> Capability:
    """The capability envelope of a vehicle and its thrusters.

    method "static": per direction, the largest current speed (to `tolerance`, default
    1e-4 m/s, at most `max_speed`) whose holding force (see `holding_force`) the thrusters
    deliver within their limits less `margin` (a fraction in [0, 1) of every limit held in
    reserve), by the `allocation`'s rule ("exact": any force in the thrusters' reach;
    "clip": where the thrusts clipping settles on lie within the limits, see clip_thrusts).

    method "simulate": per direction, the largest mean current speed (to `tolerance`,
    default 0.01 m/s) at which a Monte Carlo of `runs` closed-loop runs (the `controller`,
    default the sliding mode; `allocation`; +-`uncertainty`; a Gauss-Markov current with
    `current`'s statistics, default the paper's, around that mean, or a measured
    `hauv.MeasuredCurrent` rotated and scaled to that mean; the vehicle holding
    heading 0 at the origin for `duration` s) keeps the 95th percentile of the maximum
    position error within `radius` m. A diverged run counts as not holding. Every probe
    uses the same `seed`, so the same seed gives the same envelope.

    failed: "all" (every single failure, the default), None (intact only), one thruster
    index or a list of them (the single failures to compute). A failed thruster is dead from the start and known to the allocator.

    The time-domain options default to runs 100, radius 1 m, duration 60 s, dt 0.01 s,
    uncertainty 0.35, the paper's current statistics and seed 0; given with
    method="static", which does not use them, they are refused.

    Examples
    --------
    >>> import hauv
    >>> cap = hauv.capability(directions_deg=[0.0, 90.0, 180.0, 270.0])
    >>> cap.speed.shape, cap.speed_failed.shape
    ((4,), (4, 4))
    """
    vehicle = VehicleParams() if vehicle is None else instance("vehicle", vehicle, VehicleParams,
                                                               "a hauv.VehicleParams")
    thrusters = ThrusterLayout() if thrusters is None else instance("thrusters", thrusters, ThrusterLayout,
                                                                    "a hauv.ThrusterLayout")
    directions = check_directions(directions_deg)
    choice("method", method, METHODS)
    choice("allocation", allocation, ALLOCATIONS)
    margin = _margin(margin)
    max_speed = real("max_speed", max_speed)
    if not (0.0 < max_speed <= MAX_SPEED):
        raise ParameterError(f"max_speed = {max_speed!r} is invalid: must be in (0, {MAX_SPEED:g}] m/s")
    default_tol = 1e-4 if method == "static" else 0.01
    tolerance = default_tol if tolerance is None else real("tolerance", tolerance)
    if not (1e-9 <= tolerance <= max_speed / 2):
        raise ParameterError(f"tolerance = {tolerance!r} is invalid: must be in [1e-9, max_speed / 2] m/s")
    failures = _failures(failed, len(thrusters))
    progress = flag("progress", progress)

    simulate_only = dict(controller=controller, runs=runs, radius=radius, duration=duration, dt=dt,
                         uncertainty=uncertainty, current=current, seed=seed, threads=threads)
    # Kinds first, whatever the method: a wrong kind is a TypeError, not an unused option.
    for name, kind, what in (("controller", LAW_TYPES, LAW_NAMES),
                             ("current", (Current, MeasuredCurrent), "a hauv.Current or a hauv.MeasuredCurrent")):
        if simulate_only[name] is not None:
            instance(name, simulate_only[name], kind, what)
    for name in ("runs", "seed", "threads"):
        if simulate_only[name] is not None:
            count(name, simulate_only[name], 0)
    for name in ("radius", "duration", "dt", "uncertainty"):
        if simulate_only[name] is not None:
            real(name, simulate_only[name])
    if method == "static":
        given = [name for name, value in simulate_only.items() if value is not None]
        if given:
            raise ParameterError(f"{given[0]} = {simulate_only[given[0]]!r} is invalid with method='static': "
                                 f"{', '.join(given)} belong to method='simulate'")
        holds_at, power_at = _static_probe(vehicle, thrusters, allocation, margin, weights)
        options, law, template = {}, None, None
        scan = 64
    else:
        defaults = dict(runs=100, radius=1.0, duration=60.0, dt=0.01, uncertainty=0.35, seed=0)
        chosen = {k: (defaults[k] if simulate_only[k] is None else simulate_only[k]) for k in defaults}
        holds_at, power_at, options, law, template = _simulated_probe(
            vehicle, thrusters, allocation, margin, weights, controller, current=current, threads=threads, **chosen)
        scan = 8

    configurations = [None, *failures]
    bar = None
    if progress:
        tqdm = require("tqdm.auto", "a progress bar (progress=True)").tqdm

        bar = tqdm(total=len(configurations) * len(directions), unit="direction", desc=f"capability {method}")
    speeds, powers = {}, {}
    try:
        for fail in configurations:
            row, watts = [], []
            for d in directions:
                row.append(_largest_speed(lambda v: holds_at(v, float(d), fail), max_speed, tolerance, scan))
                # What holding that current costs; nothing where no current is held.
                held = thrusters.has_curves and row[-1] > 0.0
                watts.append(power_at(row[-1], float(d), fail) if held else math.nan)
                if bar:
                    bar.update()
            speeds[fail], powers[fail] = np.array(row), np.array(watts)
    finally:
        if bar:
            bar.close()
    failed_rows = np.full((len(thrusters), len(directions)), np.nan)
    failed_power = np.full((len(thrusters), len(directions)), np.nan)
    for i in failures:
        failed_rows[i], failed_power[i] = speeds[i], powers[i]
    return Capability(directions_deg=directions, speed=speeds[None], speed_failed=failed_rows, method=method,
                      allocation=allocation, margin=margin, max_speed=max_speed, tolerance=tolerance,
                      vehicle=vehicle, thrusters=thrusters, options=options,
                      weights=None if weights is None else np.asarray(weights, dtype=float), controller=law,
                      current=template, power_w=powers[None], power_failed_w=failed_power)


def _static_probe(vehicle, thrusters, allocation, margin, weights):
    plant = Vehicle(vehicle)
    boxes = {fail: _box(thrusters, fail, margin) for fail in [None, *range(len(thrusters))]}

    def holds_at(v: float, d: float, fail: Optional[int]) -> bool:
        lo, hi = boxes[fail]
        dead = np.arange(len(thrusters)) == fail
        return can_deliver(thrusters, holding_force(plant, v, d), lo, hi, allocation, weights, dead)

    def power_at(v: float, d: float, fail: Optional[int]) -> float:
        """The power of holding v toward d (a current holds_at found held), W."""
        lo, hi = boxes[fail]
        dead = np.arange(len(thrusters)) == fail
        u = steady_thrusts(thrusters, holding_force(plant, v, d), lo, hi, allocation, weights, dead)
        assert u is not None, "power_at is asked only at a speed that holds"
        return _total_power(thrusters, _electric(thrusters, u)[2])

    return holds_at, power_at


def _simulated_probe(vehicle, thrusters, allocation, margin, weights, controller, runs, radius, duration, dt,
                     uncertainty, current, seed, threads):

    controller = SlidingMode() if controller is None else instance("controller", controller, LAW_TYPES,
                                                                   LAW_NAMES)
    runs = count("runs", runs, 1)
    radius = real("radius", radius)
    if not (radius > 0.0 and math.isfinite(radius)):
        raise ParameterError(f"radius = {radius!r} is invalid: must be finite and > 0 m")
    template = Current.gauss_markov() if current is None else instance(
        "current", current, (Current, MeasuredCurrent), "a hauv.Current or a hauv.MeasuredCurrent")
    if margin and thrusters.has_curves:
        raise ParameterError(f"margin = {margin!r} is invalid with method='simulate' and thrusters with curves: a "
                             "curve sets its thruster's limits, which a margin cannot derate in the time domain")
    if margin:
        # The margin derates every thruster in the time domain too.
        keep = 1.0 - margin
        thrusters = ThrusterLayout.from_thrusters(
            [replace(t, forward_max=keep * t.forward_max, reverse_max=keep * t.reverse_max) for t in thrusters.thrusters])
    base = Scenario(duration=duration, dt=dt, start=(0.0, 0.0, 0.0), target=(0.0, 0.0, 0.0),
                    current=template, uncertainty=uncertainty, vehicle=vehicle, thrusters=thrusters)
    if isinstance(template, MeasuredCurrent):
        template.scaled(1.0, 0.0, over=base.duration)  # refused here, before any probe, if it cannot be scaled

    # Each holding probe's median mean power (energy_wh x 3600 / duration over its completed
    # runs), W, for power_at: the held speed is always one that was probed.
    held_power: dict = {}

    def holds_at(v: float, d: float, fail: Optional[int]) -> bool:
        if isinstance(template, MeasuredCurrent):
            # The record's fluctuations, rotated and scaled so that its mean over the run is
            # this probe's.
            cur = template.scaled(v, d, over=base.duration)
        else:
            # Bounds None follow the mean: the template's statistics around this probe's mean.
            cur = replace(template, speed=v, direction_deg=d, speed_bounds=None, direction_bounds_deg=None)
        faults = () if fail is None else (ThrusterFault(fail, at=0.0, remaining=0.0, known_after=0.0),)
        res = monte_carlo(base.replace(current=cur, faults=faults), runs=runs, controller=controller,
                          allocation=allocation, seed=seed, threads=threads, progress=False, weights=weights)
        # A run that diverged (or whose law failed) holds nothing: the largest double, not inf,
        # so that the percentile's interpolation never meets inf * 0.
        err = np.where(res.completed, res.metrics["max_position_error_m"], np.finfo(float).max)
        holds = bool(np.percentile(err, 95) <= radius)
        if holds and "energy_wh" in res.metrics:
            per_run = res.metrics["energy_wh"][res.completed] * 3600.0 / base.duration
            held_power[(v, d, fail)] = float(np.median(per_run))
        return holds

    def power_at(v: float, d: float, fail: Optional[int]) -> float:
        return held_power.get((v, d, fail), math.nan)

    options = {"runs": runs, "radius_m": radius, "duration_s": base.duration, "dt_s": base.dt,
               "uncertainty": base.uncertainty, "seed": seed, "controller": type(controller).__name__}
    return holds_at, power_at, options, controller, template


__all__ = ["Capability", "HoldingPower", "capability", "holding_force", "holding_power", "can_deliver",
           "clip_thrusts", "steady_thrusts", "METHODS"]
