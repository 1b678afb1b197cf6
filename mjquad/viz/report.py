"""Self-contained HTML pages: a run's (``mjquad report RESULT_DIR``) and a sweep's or map's.

One file, everything inline: the video as a base64 ``data:video/mp4`` URI, the figures as base64
PNGs, the events as an inline SVG timeline, the scenario file as text. No script and no request
leaves the file, so it opens offline, from an e-mail or a CI artifact, in any browser.
"""

from __future__ import annotations

import base64
import html
import json
import math
import os
import tempfile
from pathlib import Path
from typing import Mapping, Sequence

from mjquad.core.result import Result

_CSS = """
body { font: 15px/1.45 system-ui, sans-serif; margin: 2em auto; max-width: 1100px; color: #222; padding: 0 1em; }
h1 { font-size: 1.6em; margin-bottom: 0.2em; } h2 { margin-top: 1.6em; border-bottom: 1px solid #ddd; }
.status { display: inline-block; padding: 0 0.5em; border-radius: 4px; color: #fff; }
.completed { background: #2a7d3b; } .diverged, .failed, .collided { background: #b3261e; } .interrupted { background: #8a6d00; }
table { border-collapse: collapse; font-size: 0.92em; } td, th { padding: 2px 10px; border-bottom: 1px solid #eee; text-align: left; }
th { background: #f6f6f6; } td.num { text-align: right; font-variant-numeric: tabular-nums; }
figure { margin: 1em 0; } figure img { max-width: 100%; width: 820px; border: 1px solid #eee; } figcaption { color: #555; }
pre { background: #f6f6f6; padding: 1em; overflow-x: auto; font-size: 0.85em; }
video { max-width: 100%; background: #000; } .muted { color: #666; }
"""

# Summary fields shown first, with their units.
_FACTS = (("status", ""), ("t_c", "s"), ("final_error", "m"), ("max_error", "m"), ("l2_norm", "m s^1/2"),
          ("max_tilt_deg", "deg"), ("late_max_tilt_deg", "deg"), ("min_separation", "m"), ("peak_thrust", "N"),
          ("sim_time", "s"), ("wall_time", "s"), ("n_agents", ""), ("topology", ""), ("controller", ""),
          ("vehicle", ""), ("plant", ""), ("delay_model", ""), ("delay", "s"), ("semantics", ""),
          ("loss_model", ""), ("leader_motion", ""), ("seed", ""), ("started", ""))


def _esc(v) -> str:
    return html.escape(str(v), quote=True)


def _num(v) -> str:
    if isinstance(v, float):
        return "-" if not math.isfinite(v) else f"{v:.4g}"
    if isinstance(v, list):
        return ", ".join(_num(x) for x in v)
    return "-" if v is None else str(v)


def _data_uri(data: bytes, mime: str) -> str:
    return f"data:{mime};base64,{base64.b64encode(data).decode('ascii')}"


def page(title: str, body: Sequence[str]) -> str:
    """A whole HTML document: ``title`` and the ``body`` sections, the style inline."""
    return ("<!doctype html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<meta name=\"viewport\" content=\"width=device-width\"><title>{_esc(title)}</title>"
            f"<link rel=\"icon\" href=\"data:,\"><style>{_CSS}</style></head><body>\n" + "\n".join(body) + "\n</body></html>\n")


def facts_table(summary: Mapping) -> str:
    rows = []
    for key, unit in _FACTS:
        if key in summary:
            v = summary[key]
            cell = f'<span class="status {_esc(v)}">{_esc(v)}</span>' if key == "status" else _esc(_num(v))
            rows.append(f"<tr><th>{_esc(key)}</th><td class=\"num\">{cell}</td><td class=\"muted\">{_esc(unit)}</td></tr>")
    return "<table>" + "".join(rows) + "</table>"


def events(summary: Mapping) -> list[dict]:
    """The run's events in time order: its faults and graph changes, the settling time (t_c), a
    stop (divergence, collision, interruption) and the end."""
    out = [{"time": 0.0, "kind": "start", "what": ""}]
    for e in summary.get("events") or []:
        what = ", ".join(f"{k} {v}" for k, v in e.items() if k not in ("time", "kind"))
        out.append({"time": float(e["time"]), "kind": e["kind"], "what": what})
    if summary.get("t_c") is not None:
        out.append({"time": float(summary["t_c"]), "kind": "settled",
                    "what": f"consensus error below {summary.get('cutoff', 0.1):g} m from here on"})
    if summary.get("status_time") is not None:
        out.append({"time": float(summary["status_time"]), "kind": summary["status"], "what": summary.get("reason", "")})
    out.append({"time": float(summary.get("sim_time", 0.0)), "kind": "end", "what": summary.get("status", "")})
    return sorted(out, key=lambda e: e["time"])


_KIND_COLOUR = {"start": "#555", "end": "#555", "settled": "#2a7d3b", "diverged": "#b3261e", "collided": "#b3261e",
                "failed": "#b3261e", "interrupted": "#8a6d00"}


def timeline(evts: Sequence[Mapping], duration: float, width: int = 1000) -> str:
    """An SVG time axis [0, duration] s with a labelled marker per event (stacked where close)."""
    duration = max(duration, 1e-9)
    left, right, row_h = 20, width - 20, 16
    x = [left + (right - left) * min(max(e["time"] / duration, 0.0), 1.0) for e in evts]
    rows, ends = [], []  # each label goes on the first row whose last label ends before it
    for xi in x:
        r = next((i for i, end in enumerate(ends) if xi > end + 4), len(ends))
        if r == len(ends):
            ends.append(0.0)
        ends[r] = xi + 84  # about twelve characters of 11 px text
        rows.append(r)
    height = 40 + row_h * (max(rows, default=0) + 1)
    parts = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" role="img" '
             f'aria-label="events timeline"><line x1="{left}" y1="24" x2="{right}" y2="24" stroke="#999"/>']
    for t in range(0, 11):
        xt = left + (right - left) * t / 10
        parts.append(f'<text x="{xt:.1f}" y="14" font-size="10" text-anchor="middle" fill="#777">{duration * t / 10:.4g}</text>')
    for e, xi, r in zip(evts, x, rows):
        c = _KIND_COLOUR.get(e["kind"], "#1f5fa8")
        y = 40 + row_h * r
        parts.append(f'<g><title>{_esc(e["time"])} s: {_esc(e["kind"])} {_esc(e["what"])}</title>'
                     f'<line x1="{xi:.1f}" y1="20" x2="{xi:.1f}" y2="{y - 10}" stroke="{c}"/>'
                     f'<circle cx="{xi:.1f}" cy="24" r="4" fill="{c}"/>'
                     f'<text x="{xi + 3 if xi < right - 84 else xi - 3:.1f}" y="{y}" font-size="11" fill="{c}" '
                     f'text-anchor="{"start" if xi < right - 84 else "end"}">{_esc(e["kind"])}</text></g>')
    return "".join(parts) + "</svg>"


def events_table(evts: Sequence[Mapping]) -> str:
    rows = "".join(f'<tr><td class="num">{e["time"]:.4g}</td><td>{_esc(e["kind"])}</td><td>{_esc(e["what"])}</td></tr>'
                   for e in evts)
    return f"<table><tr><th>time [s]</th><th>event</th><th>detail</th></tr>{rows}</table>"


def figure(png: bytes, caption: str) -> str:
    return (f'<figure><img alt="{_esc(caption)}" src="{_data_uri(png, "image/png")}">'
            f"<figcaption>{_esc(caption)}</figcaption></figure>")


def video_tag(mp4: bytes, width: int) -> str:
    return (f'<video controls loop muted playsinline preload="auto" width="{width}" '
            f'src="{_data_uri(mp4, "video/mp4")}"></video>')


def channels_table(channels: Mapping) -> str:
    keys = [k for k in ("receivers", "senders", "sent", "delivered", "dropped", "reordered", "blocked") if k in channels]
    if not keys:
        return ""
    n = len(channels[keys[0]])
    head = "".join(f"<th>{_esc(k)}</th>" for k in keys)
    body = "".join("<tr>" + "".join(f'<td class="num">{_num(channels[k][i])}</td>' for k in keys) + "</tr>"
                   for i in range(min(n, 200)))
    more = f'<p class="muted">{n - 200} more channels in trajectory.npz</p>' if n > 200 else ""
    return f"<table><tr>{head}</tr>{body}</table>{more}"


def _plots(result: Result) -> list[tuple[bytes, str]]:
    from mjquad.viz import plots

    with tempfile.TemporaryDirectory(prefix="mjquad-report-") as tmp:
        return [(p.read_bytes(), p.stem.replace("_", " ")) for p in plots.plot_all(result, tmp)]


def run_page(result_dir: str | os.PathLike, *, video: bytes | None, video_width: int = 640) -> str:
    """The page of one saved run: summary, video (``video``: mp4 bytes, or None for none), figures,
    events, channels and the scenario file."""
    d = Path(result_dir)
    result = Result.load(d)
    summary = json.loads((d / "summary.json").read_text())
    name = summary.get("scenario", d.name)
    evts = events(summary)
    body = [f"<h1>{_esc(name)}</h1>",
            f'<p class="muted">mjquad {_esc(summary.get("versions", {}).get("mjquad", ""))} run of '
            f"{_esc(summary.get('started', ''))}, {_esc(d.resolve())}</p>",
            "<h2>Summary</h2>", facts_table(summary)]
    if summary.get("reason"):
        body.append(f"<p>reason: {_esc(summary['reason'])}</p>")
    for key, value in summary.items():  # the sections a feature adds (network_faults, formation, safety, ...)
        if isinstance(value, dict) and value and key not in ("channels", "versions"):
            rows = "".join(f"<tr><th>{_esc(k)}</th><td class=\"num\">{_esc(_num(v))}</td></tr>" for k, v in value.items()
                           if not isinstance(v, (dict, list)) or (isinstance(v, list) and len(v) <= 12))
            if rows:
                body += [f"<h3>{_esc(key)}</h3>", f"<table>{rows}</table>"]
    if video is not None:
        body += ["<h2>Video</h2>", video_tag(video, video_width)]
    body += ["<h2>Events</h2>", timeline(evts, float(summary.get("sim_time", 0.0))), events_table(evts)]
    body += ["<h2>Figures</h2>", *(figure(png, cap) for png, cap in _plots(result))]
    if summary.get("channels"):
        body += ["<h2>Channels</h2>", channels_table(summary["channels"])]
    toml = d / str(summary.get("scenario_file") or "scenario.toml")
    if toml.is_file():
        body += ["<h2>Scenario</h2>", f"<pre>{_esc(toml.read_text())}</pre>"]
    return page(f"mjquad: {name}", body)


def table_html(columns: Sequence[str], rows: Sequence[Sequence], max_rows: int = 2000) -> str:
    head = "".join(f"<th>{_esc(c)}</th>" for c in columns)
    body = "".join("<tr>" + "".join(f'<td class="num">{_esc(_num(v))}</td>' for v in r) + "</tr>" for r in rows[:max_rows])
    more = f'<p class="muted">{len(rows) - max_rows} more rows in runs.parquet</p>' if len(rows) > max_rows else ""
    return f"<table><tr>{head}</tr>{body}</table>{more}"


def sweep_page(title: str, facts: Mapping[str, str], columns: Sequence[str], rows: Sequence[Sequence],
               figures: Sequence[tuple[bytes, str]], files: Mapping[str, str]) -> str:
    """The page of a sweep or map folder: its facts, figures (maps), the table of runs, and its
    description files (``files``: name -> text)."""
    body = [f"<h1>{_esc(title)}</h1>", "<table>" + "".join(f"<tr><th>{_esc(k)}</th><td>{_esc(v)}</td></tr>"
                                                         for k, v in facts.items()) + "</table>"]
    if figures:
        body += ["<h2>Maps and figures</h2>", *(figure(png, cap) for png, cap in figures)]
    body += [f"<h2>Runs ({len(rows)})</h2>", table_html(columns, rows)]
    for name, text in files.items():
        body += [f"<h2>{_esc(name)}</h2>", f"<pre>{_esc(text)}</pre>"]
    return page(f"mjquad: {title}", body)


def write(text: str, out: str | os.PathLike) -> Path:
    """``text`` to ``out`` through a hidden sibling renamed into place (never half a page)."""
    out = Path(out)
    tmp = out.with_name(f".{out.name}.{os.getpid()}.tmp")
    try:
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, out)
    finally:
        tmp.unlink(missing_ok=True)
    return out
