"""Test configuration: make tests/_helpers.py importable as ``_helpers``, and mark the slow proofs.

**The slow marker.** ``python -m pytest`` (README command 2) deselects the tests marked ``slow``
(``addopts = "-m 'not slow'"`` in pyproject.toml) so that the default run stays within a few minutes on
2 cores; ``python -m pytest -m slow`` runs them, and CI (``.ci/run``) runs both. A test is slow when it
is listed in :data:`SLOW` below — the ONE place, so the test files of every module stay as they are —
or carries ``@pytest.mark.slow`` itself. An entry is a node id relative to the repository root:
``tests/test_x.py::test_name`` marks every parametrization of that test, ``tests/test_x.py::test_name[id]``
one of them, ``tests/test_x.py`` a whole file. The list was made from ``python -m pytest
--durations=0`` on a loaded 2-core machine: everything that took more than ~2.5 s, most of it
symbolic derivations on the tree, long simulations, subprocess-heavy command-line tests, the big fuzz
runs and the other URDF loaders. An entry that matches no test is reported once per run (a renamed test
must be renamed here too).
"""

from __future__ import annotations

import signal
import sys
import warnings
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

# A test run started in the background of a non-interactive shell (`nohup pytest &`, some CI runners)
# inherits SIGINT *ignored*; the Ctrl-C tests (tests/test_hardening.py) need Python's default handler in
# this process and in the subprocesses it starts (an ignored signal stays ignored across exec).
if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

# node ids (see the module docstring); keep them sorted by file
SLOW: tuple[str, ...] = (
    "tests/test_batched.py::test_bench_script_quick_run_writes_consistent_json",
    "tests/test_check.py::test_mujoco_rows_join_the_check_and_the_urdf_route_is_reported_apart",
    "tests/test_check.py::test_mujoco_rows_on_given_rigid_and_coupled_exports",
    "tests/test_check.py::test_subprocess_run",
    "tests/test_check.py::test_subprocess_urdf_pinocchio_rejects_gives_one_line",
    "tests/test_codegen.py::test_c_code_equals_newton_euler",
    "tests/test_codegen.py::test_committed_files_are_current",
    "tests/test_codegen.py::test_install_without_a_compiler_succeeds",
    "tests/test_codegen.py::test_regenerating_changes_nothing_under_another_hash_seed",
    "tests/test_codegen.py::test_the_generated_code_reads_the_one_definition",
    "tests/test_draw.py::test_cli_writes_the_drawing",
    "tests/test_draw.py::test_committed_arm_picture_is_what_the_documented_command_draws",
    "tests/test_draw.py::test_saved_png_is_a_real_picture",
    "tests/test_dvrk.py::test_only_the_chosen_signs_put_both_pivots_in_place",
    "tests/test_hardening.py::test_check_json_into_a_closed_pipe_exits_quietly",
    "tests/test_hardening.py::test_limits_that_exclude_or_touch_home_do_not_fail_the_mujoco_rows",
    "tests/test_hardening.py::test_random_documents_are_read_exactly_or_refused_for_a_stated_reason",
    "tests/test_identify.py::test_cli_excite",
    "tests/test_identify.py::test_cli_fit_writes_a_parameter_file_load_params_reads",
    "tests/test_identify.py::test_cli_predict_contract",
    "tests/test_identify.py::test_excitation_lowers_cond_and_keeps_every_limit",
    "tests/test_identify.py::test_identified_defaults_predict_the_recording",
    "tests/test_identify.py::test_identified_defaults_regenerate",
    "tests/test_identify.py::test_least_squares_recovers_base_parameters_within_their_std",
    "tests/test_identify.py::test_poor_excitation_warns",
    "tests/test_identify.py::test_predict_with_the_true_parameters_gives_the_simulated_efforts",
    "tests/test_identify.py::test_processing_recovers_the_analytic_states",
    "tests/test_identify.py::test_random_excitation_within_limits",
    "tests/test_mjcf.py::test_computed_torque_sticks_at_velocity_reversal_in_mujoco_with_the_default_friction",
    "tests/test_mjcf.py::test_controllers_drive_the_mjcf_through_the_motors",
    "tests/test_mjcf.py::test_default_arm_coasting_to_rest_under_friction_matches_the_package",
    "tests/test_mjcf.py::test_default_arm_zero_torque_with_gravity_two_seconds_match_the_package",
    "tests/test_mjcf.py::test_render_offscreen_or_skip_cleanly",
    "tests/test_mjcf.py::test_two_seconds_zero_torque_at_mujocos_defaults_match_the_package[identified]",
    "tests/test_mjcf.py::test_two_seconds_zero_torque_at_mujocos_defaults_match_the_package[representative]",
    "tests/test_mjcf.py::test_with_gravity_the_difference_is_the_integrator[representative]",
    "tests/test_readme.py::test_readme_figures_rows_are_current",
    "tests/test_simulate.py::test_backends_give_the_same_trajectory",
    "tests/test_simulate.py::test_cli_json_and_plot",
    "tests/test_simulate.py::test_committed_simulation_plot_is_what_the_documented_command_draws",
    "tests/test_simulate.py::test_computed_torque_error_follows_the_closed_form[dvrk-None]",
    "tests/test_simulate.py::test_power_balance_with_coulomb_friction[notes]",
    "tests/test_symbolic.py",
    "tests/test_tree.py::test_regressor_columns_are_newton_euler_of_unit_parameters",
)


def _matches(nodeid: str, entry: str) -> bool:
    if nodeid == entry:
        return True
    base = nodeid.split("[", 1)[0]
    return base == entry or (("::" not in entry) and nodeid.startswith(entry + "::"))


@pytest.hookimpl(tryfirst=True)        # before the -m selection of pytest's mark plugin
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    used: set[str] = set()
    slow = pytest.mark.slow
    for item in items:
        for entry in SLOW:
            if _matches(item.nodeid, entry):
                item.add_marker(slow)
                used.add(entry)
                break
    # only when the whole suite was collected can an unused entry be called stale
    args = [a for a in config.args if not a.startswith("-")]
    whole = all(Path(a).resolve() in (Path(config.rootpath).resolve(), Path(config.rootpath, "tests").resolve(),
                                      Path(config.rootpath, "dvrk_model").resolve()) for a in args)
    stale = sorted(set(SLOW) - used)
    if whole and stale and not config.getoption("-k") and not config.getoption("--lf", False):
        warnings.warn(f"tests/conftest.py SLOW lists {len(stale)} node id(s) that match no test: {stale[:5]}",
                      pytest.PytestWarning, stacklevel=1)
