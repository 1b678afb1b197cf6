"""The documentation site builds with warnings as errors (mkdocs --strict: every link, every page in
the navigation, every API docstring), and lists every scenario key with its range, generated from
the one field description."""

from __future__ import annotations

import html
import os
import subprocess
import sys
from pathlib import Path

import yaml

from mjquad.scenario.toml import every_key

ROOT = Path(__file__).resolve().parents[1]


def test_the_site_builds_strict_with_every_key_and_the_api(tmp_path):
    site = tmp_path / "site"
    p = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-d", str(site)], cwd=ROOT,
                       capture_output=True, text=True, timeout=300, env={**os.environ, "NO_MKDOCS_2_WARNING": "1"})
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    assert "WARNING" not in p.stderr, p.stderr[-3000:]
    keys = html.unescape((site / "reference" / "keys" / "index.html").read_text())
    missing = [path for path, *_ in every_key() if f"{path}</code>" not in keys]
    assert missing == [] and "a number in [0, 30] m/s" in keys and "MIL-F-8785C" in keys
    api = (site / "reference" / "api" / "index.html").read_text()
    for name in ("mjquad.api.run", "mjquad.api.sweep", "Result", "FleetEnv", "FollowerEnv"):
        assert name in api, name
    nav = yaml.safe_load((ROOT / "mkdocs.yml").read_text(encoding="utf-8").replace("!!", ""))["nav"]

    def pages(item):
        if isinstance(item, str):
            yield item
        elif isinstance(item, dict):
            for v in item.values():
                yield from pages(v)
        else:
            for v in item:
                yield from pages(v)

    for page in pages(nav):
        out = site / (page[:-3] if not page.endswith("index.md") else page[:-8]) / "index.html"
        assert out.is_file() or (site / "index.html").is_file() and page == "index.md", page
