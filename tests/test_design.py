"""LMI design (Theorems 1 and 2, full-size (4.18)) checked by residuals and against the thesis."""

from __future__ import annotations

import numpy as np
import pytest

from mjquad.design import lmi as design
from mjquad.design import margin
from mjquad.network import topology
from mjquad.cli.app import main
from mjquad.core.errors import ConfigError, DesignError, TopologyError

# Tables 5.2-5.4 of the thesis, tau_max [ms] with theta_i = 1 (copied from the thesis text).
THESIS_TAU_MAX_MS = dict(a=608, b=732, c=863, d=999, e=636, f=768, g=863, h=636, i=797, j=909, k=767)

# A directed follower graph: 2 -> 3 -> 4 -> 2 one way round, the leader sends to 2.
DIRECTED = np.array([[0, 0, 0, 0], [1, 0, 0, 1], [0, 1, 0, 0], [0, 0, 1, 0]], dtype=float)


@pytest.fixture(scope="module")
def catalog_tau_max():
    return {c: design.tau_max(c) for c in THESIS_TAU_MAX_MS}


def test_local_gains_from_poles():
    assert tuple(design.place_local_gain([0, -1])) == (0.0, -1.0)
    assert tuple(design.place_local_gain([0, -1, -2, -3])) == (0.0, -6.0, -11.0, -6.0)
    acl, _ = design.XY.closed_loop()
    assert np.allclose(np.sort(np.linalg.eigvals(acl).real), [-3, -2, -1, 0])


@pytest.mark.parametrize("theorem", [1, 2])
@pytest.mark.parametrize("method", ["decomposed", "full"])
def test_problems_are_dpp(theorem, method):
    kw = dict(gamma=0.01, s=0.1) if theorem == 2 else {}
    prob = design.problem("e", design.XY, theorem=theorem, method=method, **kw)
    assert prob.lmi().problem.is_dpp()


def test_solve_is_optimal_and_residual_negative():
    prob = design.problem("f", design.XY)
    r = prob.solve(0.5)
    assert r.feasible and r.status == "optimal"
    # Residual, independently of the solver: rebuild every block from the values.
    lmi = prob.lmi()
    num = lmi.values(0.5, prob.theta, prob.topology.extreme_eigenvalues(), None, None, prob.margin)
    assert max(np.linalg.eigvalsh(m)[-1] for m in lmi.numeric_blocks(num)) < 0
    assert r.max_eig < 0


def test_infeasible_point_is_reported():
    r = design.problem("e", design.XY).solve(2.0)
    assert not r.feasible and r.reason and r.k is None


def test_full_size_block_diagonalises_to_decomposed():
    """(4.18) rotated by U (L = U^T diag(lambda) U) is block diagonal with the (4.11) blocks."""
    top = topology.case("a")
    rng = np.random.default_rng(0)
    n, m = 2, top.n_agents - 1
    vals = {k: rng.standard_normal((n, n)) for k in ("N1", "N2", "N3", "N4", "N5", "X")}
    vals.update({k: (lambda a: a + a.T)(rng.standard_normal((n, n))) for k in design._SYM})
    vals["Y"] = rng.standard_normal((1, n))
    th = np.array([1.1, 0.7, 1.0, 1.3, 0.9])
    full = design._lmi(design._spec(top, design.Z.local_gain, 1, "full"))
    num = full.values(0.4, th, (0, 0), None, None, 0.0)
    big = design._block_matrices(full.spec, vals, num, "numpy")[0]
    lam, vecs = np.linalg.eigh(top.thesis_L)
    w = np.kron(np.eye(5), np.kron(vecs.T, np.eye(n)))
    rot = w @ big @ w.T
    dec = design._lmi(design._spec(top, design.Z.local_gain, 1, "decomposed"))
    for i, li in enumerate(lam):
        numi = dec.values(0.4, th, (li, li), None, None, 0.0)
        hi = design._block_matrices(dec.spec, vals, numi, "numpy")[0]
        idx = np.concatenate([b * m * n + i * n + np.arange(n) for b in range(5)])
        assert np.allclose(rot[np.ix_(idx, idx)], hi, atol=1e-12)


@pytest.mark.parametrize("case", sorted(THESIS_TAU_MAX_MS))
def test_tau_max_matches_thesis(catalog_tau_max, case):
    r = catalog_tau_max[case]
    assert abs(r.tau_max * 1000 - THESIS_TAU_MAX_MS[case]) <= 3
    assert r.tau_max == min(r.z.tau_max, r.xy.tau_max)
    assert r.z.tau_infeasible == pytest.approx(r.z.tau_max + 1e-3)


def test_tau_max_insensitive_to_strictness_margin():
    ref = design.tau_max("e")
    for eps in (1e-7, 1e-5):
        r = design.tau_max("e", margin=eps)
        assert abs(r.z.tau_max - ref.z.tau_max) <= 1e-3 + 1e-12
        assert abs(r.xy.tau_max - ref.xy.tau_max) <= 1e-3 + 1e-12


def test_ring4_is_case_e(catalog_tau_max):
    r = design.tau_max("ring:4")
    assert (r.z.tau_max, r.xy.tau_max) == (catalog_tau_max["e"].z.tau_max, catalog_tau_max["e"].xy.tau_max)


@pytest.mark.slow
def test_ring_tau_max_decreases_with_n():
    values = [design.tau_max(f"ring:{n}").tau_max for n in range(4, 11)]
    assert all(a > b for a, b in zip(values, values[1:])), values


@pytest.mark.parametrize("case", ["a", "e", "ring:5"])
def test_decomposed_equals_full(catalog_tau_max, case):
    dec = catalog_tau_max.get(case) or design.tau_max(case)
    full = design.tau_max(case, method="full")
    assert abs(dec.z.tau_max - full.z.tau_max) <= 1e-3 + 1e-12
    assert abs(dec.xy.tau_max - full.xy.tau_max) <= 1e-3 + 1e-12


@pytest.mark.slow
@pytest.mark.parametrize("case", ["b", "c", "d", "f", "g", "h", "i", "j", "k", "ring:6", "ring:7"])
def test_decomposed_equals_full_slow(case):
    dec, full = design.tau_max(case), design.tau_max(case, method="full")
    assert abs(dec.tau_max - full.tau_max) <= 1e-3 + 1e-12


def test_same_input_same_bits():
    a, b = design.design_gains("f", 0.5), design.design_gains("f", 0.5)
    assert a.k2 == b.k2 and a.k4 == b.k4


@pytest.mark.parametrize("case,tau", [("f", 0.5), ("e", 0.1), ("e", 0.6), ("ring:6", 0.3), ("d", 0.9)])
def test_designed_gains_have_exact_margin_above_tau(case, tau):
    top = topology.resolve(case)
    g = design.design_gains(top, tau)
    assert g.provenance["theorem"] == 1 and g.provenance["tau"] == tau
    assert g.provenance["solver"] == design.SOLVER and g.provenance["margin"] == design.STRICTNESS_MARGIN
    m = margin.delay_margin(top, g)
    assert m.z.stable_at_zero and m.xy.stable_at_zero
    assert m.margin >= tau


def test_design_infeasible_raises_one_line():
    with pytest.raises(DesignError) as exc:
        design.design_gains("e", 1.5)
    assert "\n" not in str(exc.value) and "taumax" in str(exc.value)


def test_directed_needs_full_method():
    top = topology.from_adjacency(DIRECTED, "directed-ring")
    with pytest.raises(TopologyError, match="--method full"):
        design.tau_max(top, method="decomposed")
    r = design.tau_max(top, method="full")  # beyond the thesis: (4.18) does not need symmetric L
    assert r.method == "full" and r.tau_max > 0
    g = design.design_gains(top, r.tau_max * 0.9)
    assert g.provenance["method"] == "full"
    assert margin.delay_margin(top, g).margin >= r.tau_max * 0.9


def test_bad_values_raise():
    with pytest.raises(ConfigError):
        design.tau_max("e", theta=(1, 1, 0, 1, 1))
    with pytest.raises(ConfigError):
        design.design_gains("e", 0.0)
    with pytest.raises(ConfigError):
        design.design_gains("e", 0.1, theorem=2, gamma=0.0, s=0.1)
    with pytest.raises(ConfigError):
        design.design_gains("e", 0.1, theorem=2, gamma=0.01, s=-0.1)


def _cli(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_cli_taumax_json(capsys):
    import json

    code, out, _ = _cli(capsys, "taumax", "--topology", "e", "--json")
    d = json.loads(out)
    assert code == 0 and d["tau_max"] == min(d["tau_max_z"], d["tau_max_xy"])
    assert abs(d["tau_max"] - 0.636) <= 3e-3


def test_cli_design_json(capsys):
    import json

    code, out, _ = _cli(capsys, "design", "--topology", "f", "--tau", "0.5", "--json")
    d = json.loads(out)
    assert code == 0 and len(d["k2"]) == 2 and len(d["k4"]) == 4 and d["l4"] == [0, -6, -11, -6]
    assert d["provenance"]["theorem"] == 1


def _write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


@pytest.mark.parametrize(
    "argv_fn, needle",
    [
        (lambda t: ["taumax", "--topology", _write(t, "miss.txt", "0 0 0\n1 0 0\n0 0 0\n")], "agent(s) 3"),
        (lambda t: ["taumax", "--topology", _write(t, "dir.txt", "0 0 0 0\n1 0 0 1\n0 1 0 0\n0 0 1 0\n")], "--method full"),
        (lambda t: ["taumax", "--topology", _write(t, "rect.txt", "0 0\n1 0 0\n")], "square"),
        (lambda t: ["taumax", "--topology", _write(t, "loop.txt", "0 0 0\n1 1 0\n0 1 0\n")], "self-loop"),
        (lambda t: ["design", "--topology", "e", "--tau", "0"], "tau"),
        (lambda t: ["design", "--topology", "e", "--tau", "-1"], "tau"),
        (lambda t: ["taumax", "--topology", "e", "--theta", "1,1,0,1,1"], "theta_3"),
        (lambda t: ["taumax", "--topology", "e", "--theta", "1,1,1"], "theta"),
        (lambda t: ["design", "--topology", "e", "--tau", "0.1", "--time-varying", "--gamma", "0", "--s", "0.1"], "gamma"),
        (lambda t: ["design", "--topology", "e", "--tau", "0.1", "--time-varying", "--gamma", "0.01", "--s", "-1"], "--s"),
        (lambda t: ["margin", "--topology", "e", "--gains", "nonsense"], "gains"),
    ],
)
def test_cli_bad_input_one_line_exit_2(capsys, tmp_path, argv_fn, needle):
    code, _, err = _cli(capsys, *argv_fn(tmp_path))
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and needle in err


def test_theta_scan_small_grid(tmp_path):
    from mjquad.design import scans

    top = topology.case("e")
    scan = scans.theta_scan(top, values=(0.8, 1.0), pairs=((0, 1),), workers=2)
    assert scan.tau_max.shape == (1, 2, 2)
    ref = design.tau_max(top)
    assert scan.tau_max[0, 1, 1] == ref.tau_max  # theta = 1: the plain tau_max, bit for bit
    npz, png = scan.save(tmp_path)
    data = np.load(npz)
    assert np.array_equal(data["values"], [0.8, 1.0]) and png.stat().st_size > 0


def test_gamma_s_scan_and_largest_s(tmp_path):
    from mjquad.design import scans

    top = topology.case("e")
    scan = scans.gamma_s_scan(top, 0.1, gammas=(0.01, 1.0), ss=(0.0, 0.2, 1.0), workers=1)
    assert scan.feasible[0, 0] and not scan.feasible_xy[1, 2]
    npz, png = scan.save(tmp_path)
    assert set(np.load(npz).files) >= {"gammas", "ss", "feasible_z", "feasible_xy"}
    s_xy = scans.largest_s(top, design.XY, 0.1, 0.01)
    assert design.problem(top, design.XY, theorem=2, gamma=0.01, s=s_xy).solve(0.1).feasible
    assert not design.problem(top, design.XY, theorem=2, gamma=0.01, s=s_xy + 2 * scans.S_RESOLUTION).solve(0.1).feasible


def test_theorem2_design_has_margin_above_tau():
    top = topology.case("e")
    g = design.design_gains(top, 0.1, theorem=2, gamma=0.01, s=0.18)
    assert g.provenance["theorem"] == 2 and g.provenance["gamma"] == 0.01 and g.provenance["s"] == 0.18
    assert margin.delay_margin(top, g).margin >= 0.1


def test_cli_scan_and_margin(capsys, tmp_path):
    import json

    code, out, _ = _cli(capsys, "margin", "--topology", "e", "--gains", "thesis-e-0.5", "--json")
    d = json.loads(out)
    assert code == 0 and d["margin"] == min(d["margin_z"], d["margin_xy"]) and d["omega_z"] > 0
    code, out, _ = _cli(capsys, "scan", "gamma-s", "--topology", "e", "--out", str(tmp_path),
                        "--gammas", "0.01", "--ss", "0,0.1", "--workers", "1")
    assert code == 0 and (tmp_path / "gamma_s_scan.npz").exists()
    again = ("scan", "gamma-s", "--topology", "e", "--out", str(tmp_path), "--gammas", "0.01", "--ss", "0", "--workers", "1")
    assert _cli(capsys, *again)[0] == 0  # a folder of earlier scans is rewritten
    (tmp_path / "notes.txt").write_text("mine")
    code, _, err = _cli(capsys, *again)
    assert code == 2 and "--out" in err and (tmp_path / "notes.txt").read_text() == "mine"  # the user's file stays


def test_every_command_help_has_example(capsys):
    for cmd in ("taumax", "design", "margin", "scan"):
        with pytest.raises(SystemExit):
            main([cmd, "--help"])
        assert "example:" in capsys.readouterr().out


# --------------------------------------------------------------------------- sparse graphs, large fleets
SHORTCUT_CASES = [*sorted(THESIS_TAU_MAX_MS), *(f"ring:{n}" for n in range(4, 11))]


@pytest.mark.parametrize("case", SHORTCUT_CASES)
def test_extreme_eigenvalues_give_the_all_eigenvalue_tau_max(catalog_tau_max, case):
    """The LMIs are affine in lambda: feasible at the two extremes is feasible at every eigenvalue
    between, so one LMI per distinct eigenvalue gives the same tau_max (to the 1 ms grid)."""
    ext = catalog_tau_max.get(case) or design.tau_max(case)
    every = design.tau_max(case, eigenvalues="all")
    assert abs(ext.z.tau_max - every.z.tau_max) <= 1e-3 + 1e-12
    assert abs(ext.xy.tau_max - every.xy.tau_max) <= 1e-3 + 1e-12


def test_all_eigenvalue_problem_poses_one_lmi_per_distinct_eigenvalue():
    prob = design.problem("e", design.XY, eigenvalues="all")
    assert prob.lambdas() == pytest.approx(np.linalg.eigvalsh(topology.case("e").thesis_L))
    assert len(prob.lmi().problem.constraints) == 3 + len(design._SYM)
    assert len(design.problem("d", design.XY, eigenvalues="all").lambdas()) == 1  # L = -I
    with pytest.raises(ConfigError, match="eigenvalues"):
        design.problem("e", design.XY, eigenvalues="some")


def test_taumax_ring_100000_answers_in_seconds():
    """Extreme eigenvalues in closed form, an LMI whose size does not grow with N: no N x N array."""
    import json
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-m", "mjquad", "taumax", "--topology", "ring:100000", "--json"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    d = json.loads(proc.stdout)
    assert d["eigenvalues_complete"] is False and d["method"] == "decomposed"
    assert d["eigenvalues"] == pytest.approx(topology.ring_extreme_eigenvalues(100_000), rel=1e-12)
    assert d["eigenvalues"][0] == pytest.approx(-(2 + np.sqrt(5)), rel=1e-9)
    assert d["tau_max"] == min(d["tau_max_z"], d["tau_max_xy"])
    # The ring's trend: tau_max falls like 1/N (about 5.6 / N s: ring:200 gives 27 ms), so at N = 100000
    # it is about 0.06 ms, below the 1 ms grid: the search reports 0 (1 ms already infeasible).
    r200 = design.tau_max("ring:200")
    assert 4.0 < r200.tau_max * 200 < 7.0
    assert r200.tau_max * 200 / 100_000 < 1e-3 and d["tau_max"] == 0.0


def test_full_method_refused_for_large_fleets():
    with pytest.raises(TopologyError, match=rf"{design.FULL_MAX_AGENTS} agents") as exc:
        design.tau_max("ring:500", method="full")
    assert "\n" not in str(exc.value) and "decomposed" in str(exc.value)
