"""`mjquad reproduce --quick` end to end: every table present, no empty cells, figures written."""

import re

import pytest

from mjquad.cli import app as cli

TABLES = ("Tables 5.2-5.4", "ring tau_max for 4-10 agents", "Table 5.5", "Section 5.4.2", "Section 6.2.1",
          "Section 6.2.2", "Section 6.2.3", "Section 6.3", "packet loss", "signal vs packet", "Errata",
          "Beyond the thesis: real vehicles: exact delay margin", "Beyond the thesis: real vehicles: the realism ladder",
          "Beyond the thesis: its future work")
VERDICT = re.compile(r"^(matches|differs|qualitative)")


def _tables(md: str) -> dict[str, list[list[str]]]:
    out, title = {}, None
    for line in md.splitlines():
        if line.startswith("## "):
            title = line[3:]
            out[title] = []
        elif line.startswith("|") and not line.startswith("|---") and title:
            out[title].append([c.strip() for c in line.strip().strip("|").split("|")])
    return out


@pytest.mark.slow
def test_reproduce_quick(tmp_path):
    out = tmp_path / "report"
    # No wall-clock assertion: time belongs in scripts/bench, not in a test.
    assert cli.main(["reproduce", "--out", str(out), "--quick", "-q"]) == 0
    md = (out / "report.md").read_text()
    tables = _tables(md)
    for name in TABLES:
        assert any(name in t for t in tables), f"missing table {name!r}"
    for title, rows in tables.items():
        header, body = rows[0], rows[1:]
        assert body, title
        for row in body:
            assert len(row) == len(header), (title, row)
            assert all(c and c != "-" for c in row), (title, row)
            assert VERDICT.match(row[-1]) or "verdict" not in header[-1], (title, row)
    t52 = next(rows for t, rows in tables.items() if "Tables 5.2-5.4" in t)
    assert len(t52) == 1 + 11 + 1  # header, cases a-k, the trend row
    for img in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md):
        assert (out / img).is_file() and (out / img).stat().st_size > 1000, img
    assert "quick" in md.splitlines()[2]
    _assert_must_match(tables)


def _rows(tables: dict, title_part: str) -> list[list[str]]:
    return next(rows for t, rows in tables.items() if title_part in t)[1:]


def _assert_must_match(tables: dict) -> None:
    """The rows the reproduction claims, even in quick mode: every tau_max of Tables 5.2-5.4 within
    2 ms, ring(4) = case e, and the qualitative claims that hold on MuJoCo and the reference model."""
    t52 = _rows(tables, "Tables 5.2-5.4")
    assert [r[0] for r in t52[:11]] == list("abcdefghijk")
    assert all(r[3] == "matches" for r in t52[:11]), [r[:4] for r in t52[:11]]
    assert t52[11][6] == "qualitative: centralised case d is fastest holds"
    ring = _rows(tables, "ring tau_max")
    assert ring[0][2].startswith("matches")  # ring(4) is case e
    assert all(r[2] == "qualitative: strict decrease from N - 1 holds" for r in ring[1:7])
    assert all(r[-1].endswith(" holds") for r in _rows(tables, "Section 6.2.3"))
    assert all(r[-1].endswith(" holds") for r in _rows(tables, "Section 6.3"))


def test_reproduce_refuses_a_non_empty_dir(tmp_path, capsys):
    (tmp_path / "x").write_text("mine")
    assert cli.main(["reproduce", "--out", str(tmp_path), "--quick"]) == 2
    assert "--force" in capsys.readouterr().err
