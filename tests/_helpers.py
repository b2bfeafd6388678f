"""Shared tolerances, random draws and one assert helper for the test suite.

Tolerance tiers (absolute for quantities of order 1 in SI units; pass them as rtol=/atol=):

- ``EXACT``   1e-12: two exact float64 algorithms (Newton–Euler vs Pinocchio, identities of docs/model.md).
- ``EXACT_LOOSE`` 1e-10: exact algorithms on long chains or larger magnitudes (UR10 masses ~10 kg).
- ``FD_STEP`` 1e-6 and ``FD`` ~ sqrt(FD_STEP) scaled: central finite differences (error O(h²) plus
  rounding eps/h ≈ 1e-10), so 1e-7 is a comfortable bound for order-1 quantities.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from dvrk_model import PSM, Geometry, LinkInertial
from dvrk_model.model import N_ACTUATED, Body, psm_bodies
from dvrk_model.psm import Actuation

EXACT = 1e-12
EXACT_LOOSE = 1e-10
FD_STEP = 1e-6
FD = 1e-7


def assert_close(actual, expected, *, rtol: float = 0.0, atol: float = EXACT, what: str = "value") -> float:
    """Assert ``|actual − expected| ≤ atol + rtol |expected|`` elementwise; return the max abs error.

    The failure message says what differed, at which index, and by how much.
    """
    a, e = np.asarray(actual, dtype=float), np.asarray(expected, dtype=float)
    assert a.shape == e.shape, f"{what}: shape {a.shape} != expected {e.shape}"
    err = np.abs(a - e)
    bound = atol + rtol * np.abs(e)
    if not np.all(err <= bound):  # NaN fails too
        idx = np.unravel_index(int(np.nanargmax(np.where(np.isnan(err), np.inf, err - bound))), err.shape)
        raise AssertionError(
            f"{what}: max error {np.nanmax(err):.3e} at index {tuple(int(i) for i in idx)} "
            f"(actual {a[idx]!r}, expected {e[idx]!r}; atol={atol:g}, rtol={rtol:g})")
    return float(err.max()) if err.size else 0.0


def random_geometry(rng: np.random.Generator) -> Geometry:
    """A valid, dVRK-like but random geometry."""
    return Geometry(b=rng.uniform(0.05, 0.3), e=rng.uniform(0.2, 0.8),
                    sigma=rng.uniform(-0.3, 0.3), gamma=rng.uniform(0.05, 1.4))


def random_inertial(rng: np.random.Generator, name: str = "") -> LinkInertial:
    """A physically valid random link inertial: random principal moments obeying the triangle
    inequality, rotated by a random rotation; random CoM within 0.3 m; mass in [0.1, 3] kg."""
    while True:
        p = rng.uniform(1e-4, 1e-2, 3)
        if p.max() <= p.sum() - p.max():
            break
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return LinkInertial(rng.uniform(0.1, 3.0), rng.uniform(-0.3, 0.3, 3), Q @ np.diag(p) @ Q.T, name)


def random_links(rng: np.random.Generator, n: int = 5) -> tuple[LinkInertial, ...]:
    return tuple(random_inertial(rng, f"link{i + 1}") for i in range(n))


def random_tree(rng: np.random.Generator, geometry: Geometry, extra: int = 3) -> tuple[Body, ...]:
    """The notes' chain for ``geometry`` plus ``extra`` random bodies: random parents (any earlier
    body or the base), random joint types, random DH constants and random couplings in {−1, 0, 1, 2}³
    (a zero row: a body fixed to its parent)."""
    bodies = list(psm_bodies(geometry, "notes"))
    for k in range(extra):
        coupling = tuple(int(x) for x in rng.choice([-1, 0, 0, 1, 2], N_ACTUATED))
        bodies.append(Body(f"extra{k}", int(rng.integers(-1, len(bodies))), str(rng.choice(["R", "P"])),
                           *rng.uniform(-0.3, 0.3, 2), rng.uniform(-0.3, 0.3), rng.uniform(-np.pi, np.pi),
                           coupling, float(rng.uniform(-1, 1))))
    return tuple(bodies)


def random_actuation(rng: np.random.Generator) -> Actuation:
    """Random friction (Coulomb, viscous ≥ 0, offset of either sign) and rotor inertia."""
    return Actuation(rng.uniform(0, 0.5, N_ACTUATED), rng.uniform(0, 0.5, N_ACTUATED),
                     rng.uniform(-0.3, 0.3, N_ACTUATED), rng.uniform(0, 0.05, N_ACTUATED))


def random_states(rng: np.random.Generator, n: int, dof: int = 3, scale: float = 1.0):
    """``(q, qd, qdd)`` each (n, dof) with entries of order ``scale``."""
    return tuple(rng.uniform(-scale, scale, (n, dof)) for _ in range(3))


def reference_psm(*args, **kw) -> PSM:
    """The oracle: a PSM evaluated by the hand-written Newton–Euler, whatever the default backend."""
    arm = PSM(*args, backend="newton-euler", **kw)
    assert arm.backend == "newton-euler"
    return arm


def random_arms(rng: np.random.Generator, k: int = 5, backend: str = "newton-euler",
                actuation: bool = False) -> list[PSM]:
    """The default arm, the notes' chain, plus ``k`` random arms with random geometry, inertials and gravity
    (|g0| ~ 5 m/s² per axis), cycling through the body sets: the notes' chain, the dVRK tree and a
    random tree (:func:`random_tree`). With ``actuation``, the random arms get random friction and
    rotor inertia (:func:`random_actuation`)."""
    arms = [PSM(backend=backend), PSM(bodies="notes", backend=backend)]
    for i in range(k):
        g = random_geometry(rng)
        bodies = ("notes", "dvrk", None)[i % 3]
        bodies = random_tree(rng, g) if bodies is None else bodies
        n = 5 if bodies == "notes" else 8 if bodies == "dvrk" else len(bodies)
        act = random_actuation(rng) if actuation else None
        arms.append(PSM(g, random_links(rng, n), g0=rng.normal(size=3) * 5, bodies=bodies, actuation=act,
                        backend=backend))
    assert all(a.backend == backend for a in arms)
    return arms


# ---- files the tests read: vendored reference data and the recordings (outside the repository) ------------
DATA = Path(__file__).resolve().parent / "data"
RECORDINGS_ENV = "DVRK_MODEL_RECORDINGS"


def vendored(name: str) -> Path:
    """Path of a reference file vendored in ``tests/data/`` (e.g. ``"dvrk-classic-psm1.urdf"``; MIT
    licence, see ``tests/data/LICENSE-dvrk_model``). A missing file is an error, never a skip."""
    path = DATA / name
    if not path.is_file():
        raise FileNotFoundError(f"vendored test file {name!r} is not in {DATA}")
    return path


def recordings_dir() -> Path:
    """The directory holding the recordings (``dvrk-psm-recording/``, ``dvrk-psm2-recording/``): the
    environment variable ``DVRK_MODEL_RECORDINGS`` when set, else ``<repository>/../shared/data``."""
    env = os.environ.get(RECORDINGS_ENV)
    if env:
        return Path(env).expanduser().resolve()
    return Path(__file__).resolve().parents[2] / "shared" / "data"


def recording(name: str) -> Path:
    """Path of a recording below :func:`recordings_dir`, e.g.
    ``recording("dvrk-psm-recording/one_results.csv")``. The file may not exist (the recordings are not
    part of the repository): tests check ``.exists()`` and skip with the path in the reason."""
    return recordings_dir() / name
