"""``mjquad report``: one self-contained page of a run or a sweep, opened in headless Chromium."""

import io
import json
import re
import shutil
import subprocess
import sys

import numpy as np
import pytest

from mjquad.cli.app import main

pytestmark = pytest.mark.render


def _mjquad(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "mjquad", *args], capture_output=True, text=True, timeout=timeout)


def _self_contained(page: str) -> None:
    """Nothing the page loads comes from outside it: every src and href is inline or an anchor."""
    refs = re.findall(r'(?:src|href)="([^"]*)"', page)
    assert refs and all(r.startswith(("data:", "#")) for r in refs), [r[:40] for r in refs if not r.startswith("data:")]
    assert "<script" not in page


def _not_blank(png: bytes) -> np.ndarray:
    from PIL import Image

    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(float)
    assert img.std() > 20 and len(np.unique(img.reshape(-1, 3), axis=0)) > 100  # a blank page: one colour
    return img


@pytest.mark.slow
def test_run_page_opens_in_chromium_with_its_video_events_and_figures(tmp_path):
    import browser

    d = tmp_path / "faults"
    p = _mjquad("run", "faults-f", "--out", str(d), "--set", "duration=75", "--set", "physics_rate=200",
                "--set", "control_rate=200", "--set", "record_rate=50")
    assert p.returncode == 0, p.stderr
    before = sorted(x.name for x in d.iterdir())
    p = _mjquad("report", str(d), "--width", "320", "--height", "180", "--speed", "16")
    assert p.returncode == 0, p.stderr
    out = d / "report.html"
    assert p.stdout.strip() == str(out)
    assert sorted(x.name for x in d.iterdir()) == sorted(before + ["report.html"])  # the page only
    page = out.read_text()
    _self_contained(page)
    summary = json.loads((d / "summary.json").read_text())
    kinds = {e["kind"] for e in summary["events"]}
    assert {"link-down", "recovery", "motor-failure"} <= kinds  # faults-f's schedule, in the run's summary
    for kind in kinds:
        assert f">{kind}</text>" in page and f"<td>{kind}</td>" in page  # on the timeline and in its table
    captions = re.findall(r"<figcaption>([^<]*)</figcaption>", page)
    assert page.count("data:image/png;base64,") == len(captions) == 5  # mjquad plot's five figures
    assert {"consensus error", "position profile", "delay signals"} <= {c.split(" (")[0] for c in captions}
    assert 'name = &quot;faults-f&quot;' in page  # the scenario file (escaped)
    shown = browser.load(out.as_uri(), height=1600)
    assert shown.errors == []
    assert shown.title == "mjquad: faults-f"
    v = shown.video
    assert v["error"] is None and v["readyState"] >= 2 and (v["width"], v["height"]) == (320, 180)
    assert v["duration"] == pytest.approx(75 / 16, abs=0.1)  # 75 s of flight at 16x
    x, y, w, h = (int(round(c)) for c in v["rect"])
    frame = _not_blank(shown.screenshot)[y:y + h, x:x + w]
    assert frame.shape[:2] == (180, 320) and len(np.unique(frame.reshape(-1, 3), axis=0)) > 1000  # the fleet's first frame


@pytest.mark.slow
def test_sweep_page_holds_the_table_and_figure(tmp_path):
    import browser
    import pyarrow.parquet as pq

    spec = tmp_path / "sweep.toml"
    spec.write_text('base = "thesis-f"\n[set]\nduration = 2\n[grid]\n"network.delay.tau" = [0.3, 0.6]\nseed = { range = [0, 2] }\n')
    d = tmp_path / "sw"
    p = _mjquad("sweep", str(spec), "--out", str(d), "--plot", "--workers", "1")
    assert p.returncode == 0, p.stderr
    assert _mjquad("report", str(d)).returncode == 0
    page = (d / "report.html").read_text()
    _self_contained(page)
    rows = pq.read_table(d / "runs.parquet").num_rows
    runs = page.split(f"<h2>Runs ({rows})</h2>")[1].split("</table>")[0]
    assert rows == 4 and runs.count("<tr>") == 1 + rows  # the head, then a row per run
    assert runs.count(">completed</td>") == 4
    assert page.count("data:image/png;base64,") == 1 and "network.delay.tau" in page
    shown = browser.load((d / "report.html").as_uri())
    assert shown.errors == [] and shown.video is None
    _not_blank(shown.screenshot)


@pytest.mark.slow
def test_the_console_check_sees_an_error(tmp_path):
    """Control: the browser helper reports a page's console error (so an empty list means none)."""
    import browser

    bad = tmp_path / "bad.html"
    bad.write_text('<!doctype html><title>x</title><body>x<script>console.error("broken page")</script>')
    assert any("broken page" in e for e in browser.load(bad.as_uri()).errors)


def test_bad_report_arguments_are_one_line_exit_2(tmp_path, capsys, thesis_f_3s_dir):
    d = tmp_path / "r"
    shutil.copytree(thesis_f_3s_dir, d)
    cases = [([str(tmp_path / "nothing")], "not a result, sweep or map directory"),
             ([str(d), "--out", str(tmp_path / "page.txt")], "expected an .html file name"),
             ([str(d), "--width", "15"], "width = 15: expected an even number of pixels"),
             ([str(d), "--speed", "0"], "speed = 0.0: expected a number > 0")]
    for args, msg in cases:
        assert main(["report", *args]) == 2
        err = capsys.readouterr().err
        assert msg in err and err.count("\n") == 1, err
    assert not (d / "report.html").exists() and not (tmp_path / "page.txt").exists()
