"""What the paper reports (Section IV, Figs. 6-11), as data, and an honest comparison with
hauv's metrics.

The paper gives its results as plots and a few words ("about 4 cm", "within +-1 deg"), so
each claim here carries the rule and tolerance by which a hauv number counts as agreeing:

- "about":    value / tolerance <= x <= value * tolerance
- "at_most":  x <= value * tolerance
- "at_least": x >= value / tolerance
- "worse_than": x >= tolerance * (the same metric of the `versus` run) and x >= value

Metrics are the nested dict of `hauv.reproduce`: metrics[group][run][metric_name].
"""

from __future__ import annotations

import math
import textwrap
from dataclasses import dataclass
from typing import Optional

RULES = ("about", "at_most", "at_least", "worse_than")


@dataclass(frozen=True)
class Claim:
    quantity: str  # what is compared, in plain words
    source: str  # where the paper reports it
    paper: str  # what the paper says
    run: tuple  # (group, run) in the metrics dict
    metric: str  # one of hauv.METRIC_NAMES (or a statistic the run group holds, e.g. heading_lost_share)
    rule: str  # one of RULES
    value: float  # the paper's number (for worse_than: an absolute floor, 0 for none)
    tolerance: float  # see the module docstring
    unit: str
    versus: Optional[tuple] = None  # worse_than: the (group, run) to compare against
    caveat: str = ""  # how hauv's metric differs from what the paper shows; may use {metric} fields

    def __post_init__(self) -> None:
        if self.rule not in RULES:
            raise ValueError(f"claim {self.quantity!r}: unknown rule {self.rule!r}; allowed: {', '.join(RULES)}")
        if (self.rule == "worse_than") != (self.versus is not None):
            raise ValueError(f"claim {self.quantity!r}: 'versus' goes with the rule 'worse_than' only")


CLAIMS: tuple[Claim, ...] = (
    Claim("sim: largest push by the current", "IV-A, Fig. 6a", "about 4 cm along the current",
          ("simulation", "smc"), "max_position_error_m", "about", 0.04, 2.0, "m",
          caveat="hauv measures the largest distance from the target, in any direction"),
    Claim("sim: back at the target", "IV-A, Figs. 6a, 7b", "converges back to (0, 0)",
          ("simulation", "smc"), "final_position_error_m", "at_most", 0.02, 1.0, "m",
          caveat="no number in the paper; accepted: within half the 4 cm push at the end"),
    Claim("sim: heading reaches 90 deg", "IV-A, Fig. 7a", "follows 0 -> 90 deg",
          ("simulation", "smc"), "max_heading_error_deg", "at_most", 1.0, 1.0, "deg",
          caveat="no number in the paper; accepted: within 1 deg over the second half of the run"),
    Claim("sim: largest thruster force", "IV-A, Fig. 8b", "all within +-100 N",
          ("simulation", "smc"), "max_thrust_n", "at_most", 100.0, 1.0 + 1e-9, "N",
          caveat="hauv holds a thruster at the limit in {saturated_fraction:.1%} of steps"),
    Claim("exp SMC: heading error", "IV-B, Fig. 10a", "within +-1 deg",
          ("experiment", "smc"), "max_heading_error_deg", "at_most", 1.0, 1.0, "deg",
          caveat="hauv counts heading errors over the second half of the run (after the turn)"),
    Claim("exp SMC: position error", "IV-B, Fig. 10b", "within about +-0.2 m",
          ("experiment", "smc"), "max_position_error_m", "at_most", 0.2, 1.5, "m"),
    Claim("exp PD: heading error", "IV-B, Fig. 10a", "up to about +-5 deg",
          ("experiment", "pd"), "max_heading_error_deg", "about", 5.0, 2.0, "deg",
          caveat="hauv counts heading errors over the second half of the run (after the turn)"),
    Claim("exp PD: offset along the current", "IV-B, Fig. 10b", "at least 1 m",
          ("experiment", "pd"), "final_position_error_m", "at_least", 1.0, 1.0, "m",
          caveat="the value at the end of the run, where the PD's spring balances the current's drag"),
    Claim("exp: PD position vs SMC", "IV-B, Fig. 10b", "PD >= 1 m, SMC about 0.2 m",
          ("experiment", "pd"), "max_position_error_m", "worse_than", 0.0, 2.0, "m", versus=("experiment", "smc")),
    Claim("Fig. 11 clip: heading error", "IV-B, Fig. 11a", "up to 10 deg",
          ("experiment", "smc_clip"), "max_heading_error_deg", "worse_than", 5.0, 2.0, "deg",
          versus=("experiment", "smc"), caveat="clip holds a thruster at the limit in {saturated_fraction:.1%} of steps"),
    Claim("Fig. 11 clip: position", "IV-B, Fig. 11b", "drifts off the target",
          ("experiment", "smc_clip"), "max_position_error_m", "worse_than", 0.0, 2.0, "m",
          versus=("experiment", "smc")),
    Claim("failure clip: runs losing heading", "Fig. 11's claim, 1 thruster dead", "clipping loses heading",
          ("failure", "clip"), "heading_lost_share", "worse_than", 0.1, 2.0, "of runs", versus=("failure", "exact"),
          caveat="beyond the paper: the share of the failure study's runs (the simulation with thruster 2 dead from "
                 "10 s, known 0.5 s later; the same draws for both) whose heading error exceeds 30 deg"),
    Claim("failure clip: position", "Fig. 11's claim, 1 thruster dead", "clipping loses station",
          ("failure", "clip"), "max_position_error_m", "worse_than", 0.1, 2.0, "m", versus=("failure", "exact"),
          caveat="beyond the paper: the median over the failure study's runs (metrics.json's failure_study)"),
)

# How the comparison rows name the runs a claim is measured against.
RUN_LABELS = {("simulation", "smc"): "sim SMC", ("experiment", "smc"): "exp SMC", ("experiment", "pd"): "exp PD",
              ("experiment", "smc_clip"): "exp SMC clip", ("failure", "exact"): "failure exact",
              ("failure", "clip"): "failure clip"}


def _label(where: tuple) -> str:
    return RUN_LABELS.get(where, ".".join(where))


def _get(metrics: dict, where: tuple) -> Optional[dict]:
    group, run = where
    return (metrics.get(group) or {}).get(run)


def _number(run_metrics: Optional[dict], name: str) -> Optional[float]:
    """The metric as a float, or None when the run is missing or has no value (diverged: NaN/null)."""
    if run_metrics is None or run_metrics.get(name) is None:
        return None
    x = float(run_metrics[name])
    return x if math.isfinite(x) else None


def _fmt(x: float, unit: str) -> str:
    return f"{x:.3g} {unit}"


def _accepts(c: Claim) -> str:
    if c.rule == "about":
        return f"{_fmt(c.value / c.tolerance, c.unit)} .. {_fmt(c.value * c.tolerance, c.unit)}"
    if c.rule == "at_most":
        return f"<= {_fmt(c.value * c.tolerance, c.unit)}"
    if c.rule == "at_least":
        return f">= {_fmt(c.value / c.tolerance, c.unit)}"
    floor = f" and >= {_fmt(c.value, c.unit)}" if c.value > 0 else ""
    return f">= {c.tolerance:g}x {_label(c.versus)}{floor}"


def _judge(c: Claim, x: float, ref: Optional[float]) -> tuple[bool, str]:
    """Whether x satisfies the claim, and in words how hauv differs (or "" if it does not)."""
    paper = _fmt(c.value, c.unit)
    if c.rule == "about":
        lo, hi = c.value / c.tolerance, c.value * c.tolerance
        if lo <= x <= hi:
            return True, ""
        return False, f"hauv is {x / c.value:.2g}x the paper's {paper}, {'below' if x < lo else 'above'} the accepted range"
    if c.rule == "at_most":
        if x > c.value * c.tolerance:
            return False, f"hauv exceeds the paper's {paper} by {x / c.value - 1:.0%}"
        return True, f"{x / c.value - 1:.0%} above the paper's {paper}, within tolerance" if x > c.value else ""
    if c.rule == "at_least":
        if x >= c.value / c.tolerance:
            return True, ""
        return False, f"hauv stays {1 - x / c.value:.0%} short of the paper's {paper}"
    ratio = x / ref if ref > 0 else math.inf
    ok = ratio >= c.tolerance and x >= c.value
    verdict = "as the paper reports" if ok else "the paper's effect does not appear in hauv"
    return ok, f"{ratio:.1f}x {_label(c.versus)} ({_fmt(ref, c.unit)}): {verdict}"


def compare(metrics: dict) -> list[dict]:
    """One row per claim: quantity, source, paper, hauv (formatted), value, accepts
    (the tolerance), agrees (bool) and note (how hauv differs, or how it measures)."""
    rows = []
    for c in CLAIMS:
        run_metrics = _get(metrics, c.run)
        x = _number(run_metrics, c.metric)
        ref = _number(_get(metrics, c.versus), c.metric) if c.versus else None
        missing = x is None or (c.versus is not None and ref is None)
        if missing:
            agrees, note = False, "no value: the run is missing or diverged"
        else:
            agrees, note = _judge(c, x, ref)
            caveat = c.caveat.format(**run_metrics) if c.caveat else ""
            note = "; ".join(p for p in (note, caveat) if p)
        rows.append({
            "quantity": c.quantity,
            "source": c.source,
            "paper": c.paper,
            "hauv": "n/a" if x is None else _fmt(x, c.unit),
            "value": x,
            "metric": f"{'.'.join(c.run)}.{c.metric}",
            "accepts": _accepts(c),
            "agrees": agrees,
            "note": note,
        })
    return rows


def format_table(rows: list[dict], width: int = 100) -> str:
    """A plain-text table of `compare` rows, notes below it, and a line saying how many
    claims hauv does not reproduce."""
    cols = (("#", None), ("source", "source"), ("quantity", "quantity"), ("paper", "paper"),
            ("hauv", "hauv"), ("accepted", "accepts"), ("agrees", "agrees"))
    cells = [[str(i + 1), r["source"], r["quantity"], r["paper"], r["hauv"], r["accepts"],
              "yes" if r["agrees"] else "NO"] for i, r in enumerate(rows)]
    widths = [max(len(h), *(len(row[j]) for row in cells)) for j, (h, _) in enumerate(cols)]

    def line(vals) -> str:
        return "  ".join(v.ljust(w) for v, w in zip(vals, widths)).rstrip()

    out = [line([h for h, _ in cols]), line(["-" * w for w in widths])] + [line(row) for row in cells]
    notes = [(i + 1, r["note"]) for i, r in enumerate(rows) if r["note"]]
    if notes:
        out += ["", "notes:"]
        for i, note in notes:
            prefix = f"  [{i}] "
            out += textwrap.wrap(note, width, initial_indent=prefix, subsequent_indent=" " * len(prefix))
    differ = [str(i + 1) for i, r in enumerate(rows) if not r["agrees"]]
    out.append("")
    out.append(f"hauv differs from the paper on {len(differ)} of {len(rows)} claims"
               + (f": #{', #'.join(differ)}" if differ else "") + ".")
    return "\n".join(out)


def format_markdown(rows: list[dict]) -> str:
    """The `compare` rows as a Markdown table (what `hauv reproduce` writes to
    comparison.md and the documentation's paper page shows), notes below it."""
    esc = lambda t: str(t).replace("|", "\\|")  # noqa: E731
    out = ["| # | source | quantity | paper reports | hauv | accepted | agrees |", "|---|---|---|---|---|---|---|"]
    out += [f"| {i + 1} | {esc(r['source'])} | {esc(r['quantity'])} | {esc(r['paper'])} | {esc(r['hauv'])} | "
            f"{esc(r['accepts'])} | {'yes' if r['agrees'] else '**no**'} |" for i, r in enumerate(rows)]
    notes = [f"{i + 1}. {esc(r['note'])}" for i, r in enumerate(rows) if r["note"]]
    differ = sum(not r["agrees"] for r in rows)
    return "\n".join([*out, "", f"hauv differs from the paper on {differ} of {len(rows)} claims.", "",
                      "Notes, by row:", "", *notes, ""])


__all__ = ["Claim", "CLAIMS", "RULES", "compare", "format_table", "format_markdown"]
