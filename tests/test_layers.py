"""The layer contracts of pyproject.toml hold (import-linter), and they do catch a violation."""

import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LINT = Path(sys.executable).with_name("lint-imports")


def _lint(cwd: Path) -> subprocess.CompletedProcess:
    # PYTHONPATH first: import-linter imports the package from cwd, not from the installed copy.
    return subprocess.run([str(LINT), "--no-cache"], cwd=cwd, capture_output=True, text=True, timeout=300,
                          env={"PYTHONPATH": str(cwd), "PATH": "/usr/bin:/bin"})


def test_layer_contracts_are_kept():
    r = _lint(ROOT)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert "3 kept, 0 broken" in r.stdout


def test_a_control_module_importing_mujoco_breaks_the_contract(tmp_path):
    shutil.copytree(ROOT / "mjquad", tmp_path / "mjquad", symlinks=True, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", tmp_path)
    bad = tmp_path / "mjquad" / "control" / "leaders.py"
    bad.write_text("import mujoco  # a physics import in a pure layer\nfrom mjquad.sim import loop\n" + bad.read_text())
    r = _lint(tmp_path)
    assert r.returncode == 1
    assert "BROKEN" in r.stdout
    assert "mjquad.control.leaders -> mujoco" in r.stdout
    assert "mjquad.control.leaders -> mjquad.sim.loop" in r.stdout


def _import_graph(root: Path, package: str) -> dict[str, set[str]]:
    """Module -> the package's modules it imports, anywhere in its source (function-level too)."""
    import ast

    mods = {}
    for f in root.rglob("*.py"):
        parts = f.relative_to(root.parent).with_suffix("").parts
        mods[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = f
    graph = {m: set() for m in mods}

    def owner(name: str) -> str | None:
        while name and name not in mods:
            name = name.rpartition(".")[0]
        return name or None

    for m, f in mods.items():
        pkg = m if f.name == "__init__.py" else m.rpartition(".")[0]
        for node in ast.walk(ast.parse(f.read_text(encoding="utf-8"))):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    base = ".".join(pkg.split(".")[: len(pkg.split(".")) - node.level + 1] + ([base] if base else []))
                names = [f"{base}.{a.name}" if f"{base}.{a.name}" in mods else base for a in node.names]
            graph[m] |= {o for o in map(owner, names) if o is not None and o != m and o.startswith(package)}
    return graph


def _circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    return out


def test_no_import_circle_in_mjquad(tmp_path):
    """No module imports itself through others, counting imports inside functions (import-linter's
    layers allow circles within a layer). The finder is shown to find one first."""
    pkg = tmp_path / "circ"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from circ import b\n")
    (pkg / "b.py").write_text("def f():\n    from circ.c import g\n")
    (pkg / "c.py").write_text("import circ.a\n")
    assert _circles(_import_graph(pkg, "circ")) == [["circ.a", "circ.b", "circ.c"]]
    root = Path(__file__).resolve().parents[1] / "mjquad"
    assert _circles(_import_graph(root, "mjquad")) == []
