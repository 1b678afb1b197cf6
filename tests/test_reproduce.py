"""`mjquad reproduce --quick` end to end: every table present, no empty cells, figures written."""

import re

import pytest

from mjquad.cli import app as cli

TABLES = ("Tables 5.2-5.4", "ring tau_max for 4-10 agents", "Table 5.5", "Section 5.4.2", "Section 6.2.1",
          "Section 6.2.2", "Section 6.2.3", "Section 6.3", "packet loss", "signal vs packet", "Errata")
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


def test_reproduce_refuses_a_non_empty_dir(tmp_path, capsys):
    (tmp_path / "x").write_text("mine")
    assert cli.main(["reproduce", "--out", str(tmp_path), "--quick"]) == 2
    assert "--force" in capsys.readouterr().err
