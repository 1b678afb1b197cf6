"""The thesis's qualitative claims, tested on a map's rows: a verdict computed from the data.

A map file's optional ``[claim]`` table names what its map tests (the delay axis is
``network.delay.tau``; the other axis gives the rows)::

    [claim]
    kind = "most-delay"        # the row `row` tolerates the most delay (>= every other row)
    row = "d"
    threshold = 0.5            # a cell converges when at least this fraction of its runs do
    lmi = true                 # also report each row's Theorem-1 tau_max (topology rows)

    kind = "decreasing-delay"  # the tolerated delay falls along the rows (non-increasing, last < first)

    kind = "insensitive"       # per delay column, the metrics' relative spread over the rows < tolerance
    metrics = ["median_tc", "median_l2"]
    tolerance = 0.10

The *tolerated delay* of a row is the largest delay d such that every cell of the row at a delay
<= d converges: a run that is stable again beyond the margin (a stability switch) does not count.
:func:`report` re-aggregates each map's ``runs.parquet`` and writes the measured numbers and a
verdict, "holds" or "does not hold", per claim.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Sequence

import numpy as np

from mjquad.core.errors import ConfigError

KINDS = ("most-delay", "decreasing-delay", "insensitive")
_KEYS = {"most-delay": {"row", "threshold", "lmi"}, "decreasing-delay": {"threshold", "lmi"},
         "insensitive": {"threshold", "metrics", "tolerance"}}
METRICS = ("median_tc", "median_l2", "median_tilt")
DELAY_KEY = "network.delay.tau"


def check(claim: dict, x: str, y: str) -> None:
    """Refuse a bad ``[claim]`` table (one line); an empty one is no claim."""
    if not claim:
        return
    kind = claim.get("kind")
    if kind not in KINDS:
        raise ConfigError(f"claim.kind = {kind!r}: expected one of {', '.join(KINDS)}")
    for k in claim:
        if k != "kind" and k not in _KEYS[kind]:
            raise ConfigError(f"claim.{k}: unknown for kind {kind!r}; it takes {', '.join(sorted(_KEYS[kind]))}")
    if kind == "most-delay" and "row" not in claim:
        raise ConfigError("claim.row: missing; kind \"most-delay\" names the row expected to tolerate the most delay")
    if DELAY_KEY not in (x, y):
        raise ConfigError(f"claim: a claim needs a {DELAY_KEY} axis; this map's axes are {x!r} and {y!r}")
    t = claim.get("threshold", 0.5)
    if isinstance(t, bool) or not isinstance(t, (int, float)) or not 0 < t <= 1:
        raise ConfigError(f"claim.threshold = {t!r}: expected a fraction in (0, 1]")
    tol = claim.get("tolerance", 0.1)
    if isinstance(tol, bool) or not isinstance(tol, (int, float)) or not tol > 0:
        raise ConfigError(f"claim.tolerance = {tol!r}: expected a relative spread > 0")
    bad = [m for m in claim.get("metrics", ["median_tc"]) if m not in METRICS]
    if bad or not isinstance(claim.get("metrics", []), list):
        raise ConfigError(f"claim.metrics = {claim.get('metrics')!r}: expected a list of {', '.join(METRICS)}")


@dataclasses.dataclass(frozen=True)
class Rows:
    """A map turned so that each row is one value of the non-delay axis: ``grid[attr][row, delay]``."""

    labels: tuple  # the values of the non-delay axis
    delays: tuple  # the delay values [s], ascending
    grid: dict  # attr -> (rows, delays) array
    margins: tuple  # the exact margin [s] per row (None: none)


def rows_of(x: str, x_values: Sequence, y_values: Sequence, cells: dict, margins: Sequence) -> Rows:
    """Cells (``(len(y), len(x))`` arrays) oriented row = non-delay value, column = delay, ascending."""
    delays, labels = (x_values, y_values) if x == DELAY_KEY else (y_values, x_values)
    order = np.argsort(np.asarray(delays, float))
    turn = (lambda a: a) if x == DELAY_KEY else (lambda a: a.T)
    grid = {k: turn(np.asarray(v, float))[:, order] for k, v in cells.items()}
    return Rows(tuple(labels), tuple(float(delays[i]) for i in order), grid, tuple(margins))


def tolerated(r: Rows, threshold: float) -> list[float | None]:
    """Per row, the largest delay [s] up to which every cell converges (None: not even the first)."""
    out = []
    for ok in r.grid["converged"] >= threshold:
        k = int(np.argmin(ok)) if not ok.all() else len(ok)
        out.append(r.delays[k - 1] if k > 0 else None)
    return out


@dataclasses.dataclass(frozen=True)
class Verdict:
    """A claim's outcome: the statement, whether it holds, and the numbers behind it (markdown)."""

    claim: str
    holds: bool
    table: str  # a markdown table of the measured numbers
    why: str

    def markdown(self) -> str:
        word = "holds" if self.holds else "does not hold"
        return f"**Claim:** {self.claim}\n\n{self.table}\n\n**Verdict: {word}.** {self.why}\n"


def _num(v, fmt="{:.3g}") -> str:
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else fmt.format(v)


def _table(header: Sequence[str], rows: Sequence[Sequence]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return "\n".join(lines + ["| " + " | ".join(str(c) for c in row) + " |" for row in rows])


def _margin_check(r: Rows, tol: Sequence) -> str:
    """A sentence: whether every row's tolerated delay lies below its exact margin (linear theory)."""
    pairs = [(lab, t, m) for lab, t, m in zip(r.labels, tol, r.margins) if t is not None and m is not None and math.isfinite(t)]
    above = [f"{lab} ({_num(t)} > {_num(m, '{:.4g}')} s)" for lab, t, m in pairs if t > m]
    if not pairs:
        return ""
    return (" Every tolerated delay lies below its row's exact margin." if not above
            else f" Converged above the exact margin: {', '.join(above)}.")


def most_delay(r: Rows, row, threshold: float, lmi: Sequence | None = None) -> Verdict:
    """``row`` tolerates at least as much delay as every other row."""
    if row not in r.labels:
        raise ConfigError(f"claim.row = {row!r}: not a value of the map's rows ({', '.join(map(str, r.labels))})")
    tol = tolerated(r, threshold)
    mine = tol[r.labels.index(row)]
    others = [t for lab, t in zip(r.labels, tol) if lab != row]
    holds = mine is not None and all(t is None or t <= mine for t in others)
    beaten = [f"{lab} ({_num(t)} s)" for lab, t in zip(r.labels, tol) if lab != row and t is not None and (mine is None or t > mine)]
    body = [[lab, _num(t), _num(m, "{:.4g}"), *([_num(lmi[i], "{:.3f}")] if lmi else [])]
            for i, (lab, t, m) in enumerate(zip(r.labels, tol, r.margins))]
    header = ["row", "tolerated delay [s]", "exact margin [s]", *(["LMI tau_max [s]"] if lmi else [])]
    why = (f"{row}: {_num(mine)} s" + (f"; more: {', '.join(beaten)}" if beaten else "; no row tolerates more")
           + f" (delay grid {_num(r.delays[0])}..{_num(r.delays[-1])} s, {len(r.delays)} values)." + _margin_check(r, tol))
    return Verdict(f"row {row!r} tolerates the most delay", holds, _table(header, body), why)


def decreasing_delay(r: Rows, threshold: float, lmi: Sequence | None = None) -> Verdict:
    """The tolerated delay is non-increasing along the rows and lower at the last than the first."""
    tol = [t if t is not None else -math.inf for t in tolerated(r, threshold)]
    steps = [b <= a for a, b in zip(tol, tol[1:])]
    holds = all(steps) and len(tol) > 1 and tol[-1] < tol[0]
    rises = [f"{r.labels[i]} -> {r.labels[i + 1]}" for i, ok in enumerate(steps) if not ok]
    body = [[lab, _num(t if math.isfinite(t) else None), _num(m, "{:.4g}"), *([_num(lmi[i], "{:.3f}")] if lmi else [])]
            for i, (lab, t, m) in enumerate(zip(r.labels, tol, r.margins))]
    header = ["row", "tolerated delay [s]", "exact margin [s]", *(["LMI tau_max [s]"] if lmi else [])]
    if rises:
        why = f"rises at {', '.join(rises)}"
    elif holds:
        why = f"non-increasing along the rows and lower at {r.labels[-1]} than at {r.labels[0]}"
    else:
        why = f"non-increasing, but no lower at {r.labels[-1]} than at {r.labels[0]}"
    why += f" (delay grid step {_num(r.delays[1] - r.delays[0]) if len(r.delays) > 1 else '-'} s)."
    why += _margin_check(r, [t if math.isfinite(t) else None for t in tol])
    return Verdict("the tolerated delay decreases along the rows", holds, _table(header, body), why)


def _spread(v: np.ndarray) -> float:
    return float((v.max() - v.min()) / abs(np.median(v)))


def insensitive(r: Rows, threshold: float, metrics: Sequence[str], tolerance: float) -> Verdict:
    """Per delay column where every row converges, each metric's (max - min) / median < tolerance."""
    cols = [j for j in range(len(r.delays)) if (r.grid["converged"][:, j] >= threshold).all()]
    spreads = {m: [_spread(r.grid[m][:, j]) for j in cols] for m in metrics}
    holds = bool(cols) and all(s < tolerance for m in metrics for s in spreads[m])
    body = [[_num(r.delays[j]), *[f"{_num(np.nanmin(r.grid[m][:, j]))}..{_num(np.nanmax(r.grid[m][:, j]))}"
                                  f" ({spreads[m][i] * 100:.1f} %)" for m in metrics]] for i, j in enumerate(cols)]
    header = ["delay [s]", *[f"{m} over the rows (spread)" for m in metrics]]
    worst = max((s for m in metrics for s in spreads[m]), default=math.nan)
    why = (f"largest relative spread {worst * 100:.1f} % against the tolerance {tolerance * 100:.0f} %, over {len(cols)} "
           f"delay columns where every row converges (of {len(r.delays)})." if cols else "no delay column where every row converges.")
    return Verdict(f"{', '.join(metrics)} insensitive to the rows (relative spread < {tolerance * 100:.0f} %)", holds,
                   _table(header, body), why)


def lmi_tau_max(labels: Sequence) -> list[float | None]:
    """Theorem 1's tau_max [s] of each topology label (None where it cannot be computed)."""
    from mjquad.design import lmi

    out = []
    for lab in labels:
        try:
            out.append(float(lmi.tau_max(str(lab)).tau_max))
        except Exception:  # a label that is not a topology: no LMI column entry
            out.append(None)
    return out


def evaluate(claim: dict, r: Rows, other: str) -> Verdict:
    """The :class:`Verdict` of ``claim`` (a checked [claim] table) on the rows ``r``."""
    t = float(claim.get("threshold", 0.5))
    lmi = lmi_tau_max(r.labels) if claim.get("lmi") and other.startswith("topology") else None
    if claim["kind"] == "most-delay":
        return most_delay(r, claim["row"], t, lmi)
    if claim["kind"] == "decreasing-delay":
        return decreasing_delay(r, t, lmi)
    return insensitive(r, t, claim.get("metrics", ["median_tc"]), float(claim.get("tolerance", 0.1)))
