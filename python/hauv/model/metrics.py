"""What a run is measured by: the metric names the core computes, their labels and units."""

from __future__ import annotations

from .. import _hauv

METRIC_NAMES: tuple[str, ...] = tuple(_hauv.METRIC_NAMES)
#: What a run whose layout has thruster curves reports besides (docs/guides/thrusters.md):
#: electrical energy (Wh), peak and mean power (W) over its thrusters with curves; each
#: thruster's own follow as "thruster_<i>_energy_wh" and so on (`energy_names`).
ENERGY_METRIC_NAMES: tuple[str, ...] = tuple(_hauv.ENERGY_METRIC_NAMES)
#: What a run whose law does not see the truth (sensors, an estimator) reports besides
#: (docs/guides/sensors.md): the largest and RMS distance between the position its law used
#: and the true one (m), and the largest heading error of the same (deg).
ESTIMATION_METRIC_NAMES: tuple[str, ...] = tuple(_hauv.ESTIMATION_METRIC_NAMES)
#: What a run whose loop has a failure (a listed `ThrusterFault` or a `RandomFault`) reports
#: besides (docs/guides/failures.md): of the commanded body force tau less the force the
#: thrusters delivered, T f, at each step's start, the largest horizontal norm (N), the
#: largest |yaw moment| (N m) and the time integral of that norm (N s).
WRENCH_METRIC_NAMES: tuple[str, ...] = tuple(_hauv.WRENCH_METRIC_NAMES)
# The metrics a one-line summary shows, with their units split off the name.
HEADLINE_METRICS = ("max_position_error_m", "final_position_error_m", "max_heading_error_deg", "max_thrust_n")


def energy_names(thrusters: int) -> tuple[str, ...]:
    """The energy metrics of a layout of `thrusters` thrusters with curves, in the core's
    order: the run's totals (ENERGY_METRIC_NAMES), then each thruster's."""
    return ENERGY_METRIC_NAMES + tuple(f"thruster_{i}_{n}" for i in range(thrusters) for n in ENERGY_METRIC_NAMES)


def has_failures(scenario, random_fault=None) -> bool:
    """Whether the runs of `scenario` (with a Monte Carlo's `random_fault`) have failures,
    and so report the WRENCH_METRIC_NAMES."""
    return bool(scenario.faults) or random_fault is not None


def optional_names(scenario, random_fault=None) -> tuple[str, ...]:
    """The metrics the runs of `scenario` (and a Monte Carlo's `random_fault`) report besides
    METRIC_NAMES, in order: the energy metrics where the thrusters have curves, the
    WRENCH_METRIC_NAMES where there are failures, the ESTIMATION_METRIC_NAMES where the law
    does not see the truth (sensors or an estimator)."""
    return ((energy_names(len(scenario.thrusters)) if scenario.thrusters.has_curves else ())
            + (WRENCH_METRIC_NAMES if has_failures(scenario, random_fault) else ())
            + (ESTIMATION_METRIC_NAMES if scenario.estimates else ()))


def metric_names(metrics) -> tuple[str, ...]:
    """The metrics `metrics` (a dict) holds, in order: METRIC_NAMES, then the energy
    metrics where the run's thrusters have curves, the unallocated wrench's where it has
    failures, the estimation metrics where its law does not see the truth."""
    energy = tuple(n for n in metrics if n.endswith(ENERGY_METRIC_NAMES)) if ENERGY_METRIC_NAMES[0] in metrics else ()
    return (METRIC_NAMES + energy + (WRENCH_METRIC_NAMES if WRENCH_METRIC_NAMES[0] in metrics else ())
            + tuple(n for n in ESTIMATION_METRIC_NAMES if n in metrics))


def metric_label(name: str) -> tuple[str, str]:
    """("max position error", "m") from "max_position_error_m"; unitless metrics get ""."""
    words = name.split("_")
    units = {"m": "m", "deg": "deg", "n": "N", "n2s": "N²s", "wh": "Wh", "w": "W", "nm": "N m", "ns": "N s"}
    if words[-1] in units:
        return " ".join(words[:-1]), units[words[-1]]
    return " ".join(words), ""


def headline(value) -> str:
    """The HEADLINE_METRICS as "label value unit, ...", `value(name)` giving each value's text."""
    parts = []
    for name in HEADLINE_METRICS:
        label, unit = metric_label(name)
        parts.append(f"{label} {value(name)}{' ' + unit if unit else ''}")
    return ", ".join(parts)


def summary_html(title: str, header: tuple[str, ...], rows) -> str:
    """A small HTML table for notebooks (the `_repr_html_` of Run and MonteCarloResult);
    rows are (metric name, values...) with the values already formatted."""
    import html

    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in row) + "</tr>" for row in rows
    )
    return f"<div><b>{html.escape(title)}</b><table><tr>{head}</tr>{body}</table></div>"
