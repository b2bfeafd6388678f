"""Symbolic equations of motion (dvrk_model.symbolic), checked against independent computations.

- the symbolic DH table (built from the one definition, dvrk_model.model.psm_bodies, with SymPy
  geometry) against PSM.dh_rows (the numeric Tree.table of the same bodies);
- the symbolic trees, evaluated numerically (sympy.lambdify: its own printer and cse), against the
  hand-written numeric Newton–Euler of PSM (B̄ from unit accelerations, C̄ by polarisation, the
  regressor by the backward pass on columns — no derivatives), on both body sets;
- identities proved exactly with symbolic parameters (canonical trigonometric polynomials):
  B̄ = B̄ᵀ on both trees; Ḃ − 2C̄ skew, C̄ q̄̇ = h̄, τ̄ = B̄ q̄̈ + h̄ + ḡ and Ȳ π = τ̄ on the notes' chain
  (on the eight-body tree each takes 10–20 s, so there they are checked numerically);
- the graph derivative against sympy.diff and against finite differences of PSM.mass_matrix;
- textbook facts: B̄33 is the mass that translates along the tool axis (insertion, plus the stage
  that moves opposite to it on the real tree), ḡ3 = −(m_ins − m_stage) g0ᵀ z5.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
import sympy as sp
from _helpers import EXACT, FD, FD_STEP, assert_close, random_geometry, random_inertial

from dvrk_model import PSM
from dvrk_model import symbolic as S
from dvrk_model.codegen import G0_NAMES, GEOMETRY_NAMES, parameter_names
from dvrk_model.model import BODY_SETS, N_ACTUATED
from dvrk_model.newton_euler import N_BODY_PARAMETERS

SEED = 20260601
N_STATES = 40


def _states(rng, n=N_STATES):
    q = np.column_stack([rng.uniform(-1.6, 1.6, n), rng.uniform(-1.2, 1.2, n), rng.uniform(-0.05, 0.3, n)])
    return q, rng.uniform(-2, 2, (n, 3)), rng.uniform(-5, 5, (n, 3))


def _arms(rng, bodies, k=3):
    """The default arm of a body set plus k random ones (geometry, inertials, gravity), hand-written NE."""
    n = PSM(bodies=bodies, backend="newton-euler").n
    return [PSM(bodies=bodies, backend="newton-euler")] + [
        PSM(random_geometry(rng), [random_inertial(rng, f"b{i}") for i in range(n)], g0=rng.normal(size=3) * 5,
            bodies=bodies, backend="newton-euler") for _ in range(k)]


def _values(arm):
    g = arm.geometry
    return np.array([g.b, g.e, g.sigma, g.gamma, *arm.parameters, *arm.g0])


@pytest.fixture(scope="module", params=BODY_SETS)
def eq(request):
    return S.derive(request.param)


@pytest.fixture(scope="module")
def notes():
    return S.derive("notes")


def _numeric(eq, name):
    """Vectorised numeric evaluation of one symbolic matrix (sympy.lambdify with its own cse)."""
    s = eq.symbols
    f = sp.lambdify((s.qbar, s.qbar_d, s.qbar_dd, s.params), list(getattr(eq, name)), modules="numpy", cse=True)

    def run(q, qd, qdd, p):
        vals = f(q.T, qd.T, qdd.T, p)
        return np.stack(np.broadcast_arrays(*vals, np.zeros(len(q))), axis=-1)[:, :-1]
    return run


def _rel_assert(actual, expected, what):
    scale = max(1.0, float(np.max(np.abs(expected))))
    assert_close(actual, expected, rtol=EXACT, atol=EXACT * scale, what=what)


# ---- the symbols and the table -------------------------------------------------------------------

@pytest.mark.parametrize("bodies", BODY_SETS)
def test_parameter_symbols_follow_psm_parameter_names(bodies):
    s = S.make_symbols(bodies)
    arm = PSM(bodies=bodies, backend="newton-euler")
    assert s.names == parameter_names(bodies) == GEOMETRY_NAMES + arm.parameter_names + G0_NAMES
    assert len(s.linear) == N_BODY_PARAMETERS * arm.n + 4 * N_ACTUATED == len(arm.parameters)
    assert s.n == arm.n and s.joints == arm.tree_model.tree.joints and s.parents == arm.tree_model.tree.parents
    assert np.array_equal(np.array(s.A, dtype=float), arm.A)
    assert s.pi.shape == (arm.n, N_BODY_PARAMETERS) and s.pi[1, 0] == s["pitch_back.m"]
    assert s["yaw.coulomb"].name == "yaw_coulomb" and s.actuation("armature")[2] == s["insertion.armature"]
    assert len(set(s.params)) == len(s.params)
    with pytest.raises(KeyError, match="no parameter"):
        s["nope.m"]
    with pytest.raises(ValueError, match="bodies must be one of"):
        S.make_symbols("wpi")


@pytest.mark.parametrize("bodies", BODY_SETS)
def test_dh_table_equals_psm_dh_rows(bodies):
    """The symbolic table (couplings and offsets applied on symbols) equals PSM.dh_rows numerically."""
    rng = np.random.default_rng(SEED)
    s = S.make_symbols(bodies)
    q_sym = s.qbar
    f = sp.lambdify((q_sym, s.geometry), S.dh_table(s).tolist(), "numpy")
    for arm in _arms(rng, bodies, 4):
        g = arm.geometry
        for q in _states(rng, 5)[0]:
            assert_close(np.array(f(q, (g.b, g.e, g.sigma, g.gamma)), dtype=float), arm.dh_rows(q), atol=EXACT,
                         what=f"{bodies} DH table at {q}")


def test_dh_table_is_exact_at_home():
    """Symbolic home pose: the constraint angles of docs/model.md §4–§5 appear exactly (π/2, σ, γ); floats become
    exact rationals."""
    s = S.make_symbols("dvrk")
    b, _e, sigma, gamma = s.geometry
    tab = S.dh_table(s).tolist()
    home = [[sp.sympify(x).subs(dict.fromkeys(s.qbar, 0)) for x in row] for row in tab]
    assert home[1][1] == sp.pi + gamma and home[2][1] == sigma - gamma - sp.pi / 2 and home[3][1] == -sigma
    assert home[4][0] == b * sp.cos(gamma) and home[0][3] == sp.pi / 2
    assert home[5][0].is_Rational                               # the second loop's offset along the pitch axis
    assert S.exact(0.0295) == sp.Rational(59, 2000)
    for x in (0.0295, 0.1, 1 / 3, np.pi, 1e-300):             # evaluated in float64: the same number again
        assert float(S.exact(x)) == x


def test_angles_are_read_from_the_table():
    s = S.make_symbols()
    assert s.angles == (s.qbar[0], s.qbar[1], s["sigma"], s["gamma"])


# ---- numeric agreement with the hand-written Newton–Euler ----------------------------------------

def test_symbolic_trees_equal_numeric_newton_euler(eq):
    bodies = eq.symbols.body_set
    rng = np.random.default_rng(SEED + 1)
    f = {name: _numeric(eq, name) for name in ("tau", "mass_matrix", "gravity", "velocity_term", "bias",
                                                "coriolis", "regressor")}
    nb = N_BODY_PARAMETERS * eq.symbols.n
    for arm in _arms(rng, bodies, 3):
        p = _values(arm)
        q, qd, qdd = _states(rng)
        n = len(q)
        _rel_assert(f["tau"](q, qd, qdd, p), arm.rnea(q, qd, qdd), "τ̄")
        _rel_assert(f["mass_matrix"](q, qd, qdd, p).reshape(n, 3, 3), arm.mass_matrix(q), "B̄")
        _rel_assert(f["gravity"](q, qd, qdd, p), arm.gravity(q), "ḡ")
        _rel_assert(f["velocity_term"](q, qd, qdd, p), arm.velocity_term(q, qd), "h̄")
        _rel_assert(f["bias"](q, qd, qdd, p), arm.rnea(q, qd, np.zeros(3)), "τ̄(q̄, q̄̇, 0)")
        _rel_assert(f["coriolis"](q, qd, qdd, p).reshape(n, 3, 3), arm.coriolis(q, qd), "C̄")
        _rel_assert(f["regressor"](q, qd, qdd, p).reshape(n, 3, nb), arm.regressor(q, qd, qdd)[..., :nb], "Ȳ")


def test_substituted_equations_equal_psm():
    """Equations.subs with an arm's numbers, then evaluated, equals PSM (gravity, B̄ at a few states)."""
    rng = np.random.default_rng(SEED + 2)
    arm = _arms(rng, "notes", 1)[1]
    eqn = S.derive("notes").subs(S.parameter_values(arm))
    s = eqn.symbols
    assert not (eqn.mass_matrix.free_symbols - set(s.qbar))
    for q in _states(rng, 3)[0]:
        at = dict(zip(s.qbar, q.tolist()))
        B = np.array(eqn.mass_matrix.xreplace(at).evalf(), dtype=float)
        g = np.array(eqn.gravity.xreplace(at).evalf(), dtype=float)[:, 0]
        _rel_assert(B, arm.mass_matrix(q), "B̄ substituted")
        _rel_assert(g, arm.gravity(q), "ḡ substituted")
    with pytest.raises(ValueError, match="psm must be a dvrk_model.PSM"):
        S.parameter_values("arm")


def test_derivation_follows_the_definition(monkeypatch):
    """The cache is keyed by the bodies: a changed DH constant is derived afresh and shows in τ̄."""
    from dvrk_model.arm import load_arm

    before = S.derive("dvrk")
    monkeypatch.setitem(load_arm("classic").constants, "pitch_axis_offset", 0.04)   # the arm's data
    after = S.derive("dvrk")
    assert after is not before and after.symbols.bodies[5].d == 0.04
    assert S.derive("notes").symbols.bodies == S.make_symbols("notes").bodies    # the chain does not have it


# ---- exact identities (fully symbolic parameters) ---------------------------------------------

def test_mass_matrix_is_symmetric_exactly(eq):
    B, bodies = eq.mass_matrix, eq.symbols.body_set
    for i in range(3):
        for j in range(i + 1, 3):
            assert S.is_zero(B[i, j] - B[j, i], bodies), f"B̄[{i},{j}] != B̄[{j},{i}]"
    assert not S.is_zero(B[0, 0], bodies)          # the test can fail: a non-zero entry is recognised


def test_bdot_minus_2c_is_skew_exactly(notes):
    s = notes.symbols
    memos = [{} for _ in range(3)]
    Bdot = notes.mass_matrix.applyfunc(
        lambda x: sp.Add(*[S.dag_diff(x, s.qbar[k], memos[k]) * s.qbar_d[k] for k in range(3)]))
    N = Bdot - 2 * notes.coriolis
    for i in range(3):
        for j in range(i, 3):
            assert S.is_zero(N[i, j] + N[j, i], "notes"), f"(Ḃ − 2C̄) + (Ḃ − 2C̄)ᵀ at [{i},{j}]"
    assert not all(S.is_zero(N[i, j], "notes") for i in range(3) for j in range(3))   # skew, not zero


def test_christoffel_matrix_reproduces_velocity_term_exactly(notes):
    s = notes.symbols
    h = notes.coriolis * sp.Matrix(s.qbar_d)
    for i in range(3):
        assert S.is_zero(h[i] - notes.velocity_term[i], "notes"), f"(C̄ q̄̇)[{i}] != h̄[{i}]"


def test_partition_is_exact(notes):
    """τ̄ = B̄ q̄̈ + h̄ + ḡ and τ̄(q̄, q̄̇, 0) = h̄ + ḡ, identically."""
    s = notes.symbols
    rhs = notes.mass_matrix * sp.Matrix(s.qbar_dd) + notes.velocity_term + notes.gravity
    for i in range(3):
        assert S.is_zero(notes.tau[i] - rhs[i], "notes"), f"τ̄[{i}]"
        assert S.is_zero(notes.bias[i] - notes.velocity_term[i] - notes.gravity[i], "notes"), f"bias[{i}]"


def test_regressor_is_exact(notes):
    """Ȳ π = τ̄ identically (the notes' chain)."""
    s = notes.symbols
    Ypi = notes.regressor * sp.Matrix(list(s.pi.ravel()))
    for i in range(3):
        assert S.is_zero(Ypi[i] - notes.tau[i], "notes"), f"(Ȳ π)[{i}] != τ̄[{i}]"


def test_regressor_is_free_of_the_parameters(eq):
    assert not eq.regressor.free_symbols & set(eq.symbols.pi.ravel())
    assert eq.regressor.shape == (3, N_BODY_PARAMETERS * eq.symbols.n)


def test_mass_matrix_textbook_entries(eq):
    """B̄33 is the mass translating along z4: the shaft, and on the real tree also the stage moving opposite to it
    ((−1)² m); ḡ3 = −(m_ins − m_stage) g0ᵀ z5."""
    s, bodies = eq.symbols, eq.symbols.body_set
    expected = s["insertion.m"] + (s["insertion_stage.m"] if bodies == "dvrk" else 0)
    assert sp.simplify(eq.mass_matrix[2, 2] - expected) == 0
    rng = np.random.default_rng(SEED + 3)
    names = [b.name for b in s.bodies]
    for arm in _arms(rng, bodies, 3):
        q = _states(rng, 5)[0]
        z5 = arm.fk(q)[:, :3, 2]
        m = arm.links[names.index("insertion")].mass - (arm.links[names.index("insertion_stage")].mass
                                                       if bodies == "dvrk" else 0.0)
        assert_close(arm.gravity(q)[:, 2], -m * z5 @ arm.g0, atol=EXACT, what="ḡ3")
        vals = S.parameter_values(arm)
        g3 = sp.lambdify(s.qbar, eq.gravity[2].xreplace(vals), "numpy")
        assert_close(g3(*q.T), -m * z5 @ arm.g0, atol=EXACT, what="symbolic ḡ3")


# ---- derivatives --------------------------------------------------------------------------------

def test_dag_diff_equals_sympy_diff():
    s = S.make_symbols()
    q1, q2, q3 = s.qbar
    b, e, sigma, gamma = s.geometry
    exprs = [q3**3 * sp.sin(q2 + gamma) * sp.cos(q1 - sigma) ** 2, (b * sp.cos(q2) + e) * (q3 - b) ** 2 * sp.sin(q1)]
    for ex in exprs:
        for x in (q1, q2, q3, b):
            assert sp.expand(S.dag_diff(ex, x) - sp.diff(ex, x)) == 0
    with pytest.raises(TypeError, match="cannot differentiate"):
        S.dag_diff(sp.exp(q1), q1)


def test_graph_derivative_of_tree_equals_sympy_diff_of_canonical_form(notes):
    """∂B̄/∂q̄_k on the tree (dag_diff) vs sympy.diff of the canonical polynomial: two routes, one result."""
    s = notes.symbols
    for (i, j) in ((0, 0), (0, 1), (1, 1)):
        c = S.canonical(notes.mass_matrix[i, j], "notes")
        for k in range(3):
            assert S.is_zero(S.dag_diff(notes.mass_matrix[i, j], s.qbar[k]) - sp.diff(c, s.qbar[k]), "notes"), (i, j, k)
    for i in range(3):                                      # gravity vs sympy.diff on the tree itself
        assert S.is_zero(S.dag_diff(notes.gravity[i], s.qbar[1]) - sp.diff(notes.gravity[i], s.qbar[1]), "notes")


def test_bdot_matches_finite_differences_of_numeric_mass_matrix(eq):
    """Ḃ = Σ_k ∂B̄/∂q̄_k q̄̇_k (exact graph derivatives) vs a central difference of PSM.mass_matrix."""
    s = eq.symbols
    memos = [{} for _ in range(3)]
    Bdot = eq.mass_matrix.applyfunc(
        lambda x: sp.Add(*[S.dag_diff(x, s.qbar[k], memos[k]) * s.qbar_d[k] for k in range(3)]))
    f = sp.lambdify((s.qbar, s.qbar_d, s.params), list(Bdot), "numpy", cse=True)
    rng = np.random.default_rng(SEED + 4)
    for arm in _arms(rng, s.body_set, 2):
        p = _values(arm)
        q, qd, _ = _states(rng, 10)
        exact = np.stack(np.broadcast_arrays(*f(q.T, qd.T, p), np.zeros(len(q))), -1)[:, :-1].reshape(-1, 3, 3)
        fd = (arm.mass_matrix(q + FD_STEP * qd) - arm.mass_matrix(q - FD_STEP * qd)) / (2 * FD_STEP)
        assert_close(exact, fd, atol=FD, what="Ḃ vs finite differences")


# ---- canonical forms ------------------------------------------------------------------------------

def test_canonical_form_recognises_trig_identities():
    s = S.make_symbols()
    q1, q2 = s.qbar[:2]
    sigma = s["sigma"]
    assert S.is_zero(sp.sin(q2) ** 2 + sp.cos(q2) ** 2 - 1)
    assert S.is_zero(sp.cos(2 * q2 - sigma) - sp.cos(q2) ** 2 * sp.cos(sigma) + sp.sin(q2) ** 2 * sp.cos(sigma)
                     - 2 * sp.sin(q2) * sp.cos(q2) * sp.sin(sigma))
    assert S.is_zero(sp.cos(q1 + sp.pi / 2) + sp.sin(q1))
    assert not S.is_zero(sp.cos(q1) - sp.cos(q2))
    with pytest.raises(TypeError):
        S.canonical(sp.cos(q1 / 2))


# ---- readable closed forms (on the notes' chain: the eight-body tree takes ~15 s) -------------------

def _eval_entries(forms, q, qd, qdd, p=None):
    s = S.make_symbols(forms.bodies)
    out = {}
    for label, ex in forms.entries.items():
        f = sp.lambdify((s.qbar, s.qbar_d, s.qbar_dd, s.params), ex, "numpy")
        out[label] = np.broadcast_to(f(q.T, qd.T, qdd.T, p if p is not None else np.zeros(len(s.params))), len(q))
    return out


def _expected(arm, label, q, qd):
    quantity, idx = label.split("[")
    ij = tuple(int(k) for k in idx.rstrip("]").split(","))
    val = {"mass_matrix": lambda: arm.mass_matrix(q), "gravity": lambda: arm.gravity(q),
           "velocity_term": lambda: arm.velocity_term(q, qd), "coriolis": lambda: arm.coriolis(q, qd)}[quantity]()
    return val[(slice(None),) + ij]


def test_numeric_closed_forms_equal_psm():
    rng = np.random.default_rng(SEED + 5)
    arm = _arms(rng, "notes", 1)[1]
    forms = S.closed_forms(arm, quantities=("mass_matrix", "gravity", "velocity_term", "coriolis"))
    assert all(forms.simplified.values()) and forms.bodies == "notes"
    q, qd, qdd = _states(rng, 20)
    for label, val in _eval_entries(forms, q, qd, qdd).items():
        _rel_assert(val, _expected(arm, label, q, qd), f"closed form {label}")
    text = forms.pretty()
    assert "B̄[1, 1] =" in text and "sin(2⋅q₂)" in text
    tex = forms.latex()
    assert tex.startswith("\\begin{align*}") and "\\bar{B}_{1,1} &=" in tex and "\\bar{q}_{2}" in tex


def test_numeric_closed_forms_power_form_equal_psm():
    rng = np.random.default_rng(SEED + 6)
    arm = PSM(bodies="notes", backend="newton-euler")
    forms = S.closed_forms(arm, quantities=("mass_matrix",), fourier=False)
    q, qd, qdd = _states(rng, 20)
    for label, val in _eval_entries(forms, q, qd, qdd).items():
        _rel_assert(val, _expected(arm, label, q, qd), f"power form {label}")
    assert "2⋅q₂" not in forms.pretty()


def test_symbolic_closed_forms_bounded_and_correct():
    """Symbolic coefficients: simplification is bounded by the budget, and the result stays exact."""
    rng = np.random.default_rng(SEED + 7)
    t = time.perf_counter()
    forms = S.closed_forms(None, bodies="notes", quantities=("gravity",), budget=0.5)
    n_coeffs = sum(len(v) for v in forms.terms.values())
    assert time.perf_counter() - t < 5 + 2 * 0.5 * n_coeffs
    tight = S.closed_forms(None, bodies="notes", quantities=("mass_matrix",), budget=1e-3)
    assert not all(tight.simplified.values())          # the budget was hit, the canonical form kept
    for arm in _arms(rng, "notes", 2):
        p = _values(arm)
        q, qd, qdd = _states(rng, 10)
        for f in (forms, tight):
            for label, val in _eval_entries(f, q, qd, qdd, p).items():
                _rel_assert(val, _expected(arm, label, q, qd), f"symbolic closed form {label}")
    assert "m^{\\mathrm{insertion}}" in forms.latex()


def test_closed_forms_rejects_unknown_quantity_and_body_set_mismatch():
    with pytest.raises(ValueError, match="quantities must be among"):
        S.closed_forms(PSM(bodies="notes"), quantities=("inertia",))
    with pytest.raises(ValueError, match="the arm's body set 'notes'"):
        S.closed_forms(PSM(bodies="notes"), bodies="dvrk")


# ---- command line ---------------------------------------------------------------------------------

def test_cli_prints_forms_and_timings(capsys):
    assert S.main(["--bodies", "notes", "--quantities", "gravity"]) == 0
    out, err = capsys.readouterr()
    assert "ḡ[3] =" in out and "cos(q₁)⋅cos(q₂)" in out
    assert "derive: newton_euler" in err and "canonical forms" in err and "total" in err


def test_cli_latex_to_file(tmp_path, capsys):
    target = tmp_path / "forms.tex"
    assert S.main(["--bodies", "notes", "--quantities", "mass_matrix", "--latex", "--quiet", "-o", str(target)]) == 0
    assert target.read_text().startswith("\\begin{align*}")
    assert capsys.readouterr().err == ""


@pytest.mark.parametrize("argv", [["--quantities", "nope"], ["--digits", "0"], ["--bodies", "wpi"],
                                  ["-o", "/nonexistent-dir/x.txt", "--quiet"], ["--budget", "x"]])
def test_cli_bad_arguments_exit_2(argv, capsys):
    try:
        code = S.main(argv)
    except SystemExit as exc:          # argparse's own type errors
        code = exc.code
    assert code == 2
    assert "Traceback" not in capsys.readouterr().err
