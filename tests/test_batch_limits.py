"""Issue 23: a batch of 1e9 broadcast states is refused up front, in one named ValueError, before allocating.

Every public batched call (each method of :class:`~dvrk_model.PSM` that takes states, the ``dvrk`` joint,
effort and frame maps, ``compensation``, ``TreeModel``) validates through
:func:`dvrk_model._validate.batched_states`: the broadcast batch shape is computed from the arguments'
shapes alone and checked against the limits ``batch_states`` and ``batch_bytes`` of
:mod:`dvrk_model._limits` before anything is converted, scanned or computed. Before, such a call ended in a
``MemoryError`` after 11–34 s. The refusal is shown to come before any allocation by tracemalloc's peak
(a few kB, against the gigabytes the call would need), not by timing.
"""

from __future__ import annotations

import inspect
import tracemalloc

import numpy as np
import pytest

from dvrk_model import PSM, compensation, dvrk
from dvrk_model._limits import LIMITS, MiB

BIG = 10**9                      # states: 24 GB per (..., 3) float64 array, far beyond this machine's memory
MAX_PEAK = 1 * MiB               # bytes tracemalloc may see while a call is refused (the 1e9 call needs ≥ 24 GB)
DEFAULT_STATES = 10_000_000      # the documented defaults (README's limits table), restated independently
DEFAULT_BYTES = 2 * 1024**3
F64 = 8                          # bytes per float64

ARM = PSM()
M = 3                            # actuated joints of the PSM
N_BODIES = 8                     # bodies of the dVRK tree (README's body table)
P = 10 * N_BODIES + 4 * M        # 92 parameters (README: p = 10 n + 12)

#: every public PSM method that takes states, with its number of state arguments
PSM_METHODS = {"rnea": 3, "gravity": 1, "velocity_term": 2, "mass_matrix": 1, "coriolis": 2, "regressor": 3,
               "actuator_forces": 3, "forward_dynamics": 3, "potential_energy": 1, "kinetic_energy": 2,
               "dissipated_power": 1, "holding_forces": 1, "feedforward": 3, "joint_map": 1, "dh_rows": 1,
               "body_frames": 1, "frames": 1, "fk": 1, "polar_fk": 1, "jacobian": 1, "rcm": 1, "within_limits": 1}
DVRK_FUNCTIONS = {"joints_from_dvrk": (dvrk.joints_from_dvrk, 3), "joints_to_dvrk": (dvrk.joints_to_dvrk, 3),
                  "efforts_from_dvrk": (dvrk.efforts_from_dvrk, 1), "efforts_to_dvrk": (dvrk.efforts_to_dvrk, 1),
                  "tool_pose": (dvrk.tool_pose, 1), "frames": (dvrk.frames, 1)}
TREE_METHODS = {"rnea": 3, "gravity": 1, "velocity_term": 2, "mass_matrix": 1, "coriolis": 2, "forward_dynamics": 3,
                "potential_energy": 1, "kinetic_energy": 2, "regressor": 3}


def _view(batch: tuple[int, ...], width: int = M, dtype=float) -> np.ndarray:
    """A zero-stride view of ``batch`` states: no memory, whatever the size."""
    return np.broadcast_to(np.full(width, 0.1, dtype=dtype), (*batch, width))


def _refused(call, *args) -> str:
    """The one-line message of the ValueError ``call(*args)`` raises, asserting that it allocated < MAX_PEAK."""
    tracemalloc.start()
    try:
        with pytest.raises(ValueError) as info:
            call(*args)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    msg = str(info.value)
    assert "\n" not in msg and peak < MAX_PEAK, (peak, msg)
    return msg


def _state_names(f) -> list[str]:
    return [p.name for p in inspect.signature(f).parameters.values()
            if p.default is inspect.Parameter.empty and p.kind is inspect.Parameter.POSITIONAL_OR_KEYWORD]


def test_the_defaults_are_the_documented_ones():
    assert LIMITS["batch_states"].default == DEFAULT_STATES and LIMITS["batch_bytes"].default == DEFAULT_BYTES


def test_every_public_batched_psm_method_is_listed():
    """A new PSM method that takes states must join PSM_METHODS (so that it is tested below)."""
    state_args = {"qbar", "qbar_d", "qbar_dd", "tau"}
    found = {name: len(_state_names(f)) - 1 for name, f in inspect.getmembers(PSM, inspect.isfunction)
             if not name.startswith("_") and set(_state_names(f)[1:]) & state_args}
    assert found == PSM_METHODS


@pytest.mark.parametrize("name", sorted(PSM_METHODS))
def test_psm_refuses_a_billion_states_of_one_argument(name):
    k = PSM_METHODS[name]
    args = [_view((BIG,))] + [np.zeros(M)] * (k - 1)
    msg = _refused(getattr(ARM, name), *args)
    assert msg.startswith(f"PSM.{name}: the batch of ") and f"shape ({BIG},)" in msg, msg
    assert f"states = {BIG} exceeds the limit of {DEFAULT_STATES}" in msg and "DVRK_MODEL_MAX_BATCH_STATES" in msg


@pytest.mark.parametrize("name", sorted(PSM_METHODS))
def test_psm_refuses_a_billion_states_broadcast_from_small_arrays(name):
    """(1e5, 1, 3) with (1, 1e4, 3): each argument is small (2.4 MB, 240 kB), their broadcast is 1e9 states."""
    k = PSM_METHODS[name]
    if k == 1:                                    # one argument: its own broadcast view of (1e5, 1e4)
        args = [_view((10**5, 10**4))]
        shown = "shape (100000, 10000)"
    else:
        args = [np.full((10**5, 1, M), 0.1), np.full((1, 10**4, M), 0.1)] + [np.zeros(M)] * (k - 2)
        shown = "shape (100000, 10000) broadcast from "
    tracemalloc.start()
    try:
        with pytest.raises(ValueError) as info:
            getattr(ARM, name)(*args)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    msg = str(info.value)
    # the finiteness check of the given arrays themselves (3e5 entries) is all that may be allocated
    assert "\n" not in msg and peak < MAX_PEAK + sum(a.size for a in args), (peak, msg)
    assert msg.startswith(f"PSM.{name}: the batch of ") and shown in msg, msg
    assert f"states = {BIG} exceeds the limit" in msg


@pytest.mark.parametrize("dtype", [np.float32, np.int64, object])
def test_the_batch_is_checked_before_the_conversion_to_float64(dtype):
    """A float32/int/object view of 1e9 states would be copied to 24 GB of float64 by the conversion itself."""
    msg = _refused(ARM.gravity, _view((BIG,), dtype=dtype))
    assert f"states = {BIG} exceeds the limit" in msg


def test_a_masked_view_is_checked_before_its_mask_is_read():
    q = np.ma.MaskedArray(_view((BIG,)), mask=False)
    assert "exceeds the limit" in _refused(ARM.gravity, q)


@pytest.mark.parametrize("name, per_state", [("regressor", M * P), ("mass_matrix", M * M), ("fk", 16 * (N_BODIES + 1)),
                                             ("rnea", M)])
def test_the_result_bytes_limit(name, per_state, monkeypatch):
    """``batch_bytes`` bounds states × entries per state × 8: exactly at the limit runs, one state more is refused.

    The regressor's 1e6 states are only 1e6 states (below ``batch_states``) but 2.2 GB of result."""
    k = PSM_METHODS[name]
    if name == "regressor":
        n = 10**6
        assert n * per_state * F64 > DEFAULT_BYTES and n <= DEFAULT_STATES
        msg = _refused(ARM.regressor, *[_view((n,))] * 3)
        assert f"result bytes ({n} states x {per_state} float64) = {n * per_state * F64} exceeds the limit of " \
               f"{DEFAULT_BYTES}" in msg and "DVRK_MODEL_MAX_BATCH_BYTES" in msg
    states = 7
    monkeypatch.setenv("DVRK_MODEL_MAX_BATCH_BYTES", str(states * per_state * F64))
    f = getattr(ARM, name)
    out = f(*[_view((states,))] * k)
    if name in ("regressor", "mass_matrix", "rnea"):          # the limit is the size of what the call returns
        assert out.nbytes == states * per_state * F64
    else:                                                      # fk: the frames of every body it computes
        assert ARM.body_frames(_view((states,))).nbytes == states * per_state * F64
    msg = _refused(f, *[_view((states + 1,))] * k)
    assert f"result bytes ({states + 1} states x {per_state} float64)" in msg


def test_the_states_limit_follows_its_environment_variable(monkeypatch):
    monkeypatch.setenv("DVRK_MODEL_MAX_BATCH_STATES", "12")
    q = np.linspace(-0.2, 0.2, 12 * M).reshape(3, 4, M)
    g = ARM.gravity(q)                                            # 12 states: at the limit
    assert np.allclose(g, np.array([ARM.gravity(x) for x in q.reshape(-1, M)]).reshape(3, 4, M), rtol=0, atol=1e-12)
    assert "states = 13 exceeds the limit of 12" in _refused(ARM.gravity, _view((13,)))
    msg = _refused(ARM.rnea, np.zeros((3, 1, M)), np.zeros((1, 5, M)), np.zeros(M))
    assert "shape (3, 5) broadcast from qbar (3, 1), qbar_d (1, 5), qbar_dd (): states = 15" in msg
    monkeypatch.setenv("DVRK_MODEL_MAX_BATCH_STATES", "abc")
    with pytest.raises(ValueError, match="DVRK_MODEL_MAX_BATCH_STATES must be a number > 0"):
        ARM.gravity(np.zeros((2, M)))        # a batch (one state on the compiled extension never needs a limit)


def test_a_raised_limit_lets_a_big_broadcast_batch_through(monkeypatch):
    """The control: the refusal is the limit, not the shape — raised, the same kind of call runs and equals the
    single-state result (the compiled or numpy path over 2e5 identical states)."""
    monkeypatch.setenv("DVRK_MODEL_MAX_BATCH_STATES", "200000")
    q = np.array([0.3, -0.2, 0.1])
    g = ARM.gravity(np.broadcast_to(q, (2 * 10**5, M)))
    assert g.shape == (2 * 10**5, M) and np.array_equal(g, np.broadcast_to(ARM.gravity(q), g.shape))
    assert "exceeds the limit of 200000" in _refused(ARM.gravity, _view((2 * 10**5 + 1,)))


@pytest.mark.parametrize("name", sorted(DVRK_FUNCTIONS))
def test_dvrk_maps_refuse_a_billion_states(name):
    f, k = DVRK_FUNCTIONS[name]
    msg = _refused(f, _view((BIG,)))
    assert msg.startswith(f"dvrk.{name}: the batch of ") and f"states = {BIG} exceeds the limit" in msg, msg
    if k > 1:
        msg = _refused(f, np.zeros((10**5, 1, M)), np.zeros((1, 10**4, M)))
        assert f"dvrk.{name}: the batch of shape (100000, 10000) broadcast from " in msg


def test_compensation_refuses_a_billion_states():
    assert "exceeds the limit" in _refused(compensation.holding_efforts, _view((BIG,)))
    assert "exceeds the limit" in _refused(compensation.feedforward_efforts, np.zeros((10**5, 1, M)),
                                           np.zeros((1, 10**4, M)), np.zeros(M))


@pytest.mark.parametrize("name", sorted(TREE_METHODS))
def test_tree_model_refuses_a_billion_states(name):
    n = ARM.tree_model.n
    k = TREE_METHODS[name]
    msg = _refused(getattr(ARM.tree_model, name), _view((BIG,), width=n), *[np.zeros(n)] * (k - 1))
    assert msg.startswith(f"TreeModel.{name}: the batch of ") and f"states = {BIG} exceeds the limit" in msg, msg
