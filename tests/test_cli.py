"""Every command line answers a bad argument with exit 2 and one line naming it (no traceback)."""

from __future__ import annotations

import importlib
import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

CASES = [
    ("dvrk_model.check", ["--seed", "-1"], "--seed: must be an integer >= 0"),
    ("dvrk_model.check", ["--samples", "x"], "--samples: must be an integer >= 0"),
    ("dvrk_model.check", ["--bodies", "wpi"], "argument --bodies: invalid choice: 'wpi'"),
    ("dvrk_model.check", ["--robot", "ur5", "--bodies", "notes"], "--robot cannot be combined"),
    ("dvrk_model.robots", ["ur7"], "unknown robot 'ur7'"),
    ("dvrk_model.robots", ["ur5", "--seed", "-3"], "--seed: must be an integer >= 0"),
    ("dvrk_model.simulate", ["--controller", "ctc", "--trajectory", "quintic", "--move-time", "0"], "--move-time: must be > 0"),
    ("dvrk_model.simulate", ["--duration", "nan"], "--duration: must be finite"),
    ("dvrk_model.simulate", ["--qbar0", "0", "inf", "0"], "--qbar0: must be finite"),
    ("dvrk_model.draw", ["-o", "x.png", "--elev", "nan"], "--elev: must be finite"),
    ("dvrk_model.draw", ["-o", "x.png", "--triad", "-1"], "--triad: must be > 0"),
    ("dvrk_model.symbolic", ["--budget", "nan"], "--budget: must be finite"),
    ("dvrk_model.codegen", ["--bogus"], "unrecognized arguments: --bogus"),
    ("dvrk_model.urdf", [], "required: -o/--output"),
    ("dvrk_model.urdf", ["-o", "x.urdf", "--names", "ros"], "argument --names: invalid choice: 'ros'"),
]


def _main(module: str):
    if module.startswith("scripts/"):
        spec = importlib.util.spec_from_file_location("bench_dynamics_cli", ROOT / module)
        mod = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = mod          # dataclasses look their module up there
        spec.loader.exec_module(mod)
        return mod.main
    return importlib.import_module(module).main


@pytest.mark.parametrize("module, argv, message", CASES + [
    ("scripts/bench_dynamics.py", ["--seed", "-1"], "--seed: must be an integer >= 0"),
])
def test_bad_argument_exits_2_with_one_line(module, argv, message, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    try:
        rc = _main(module)(argv)
    except SystemExit as exc:     # parsers that exit instead of returning
        rc = exc.code
    err = capsys.readouterr().err.strip()
    assert rc == 2, (rc, err)
    assert message in err, err
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert not list(tmp_path.iterdir()), "a failed command left a file behind"


def test_bench_with_unreadable_urdf_exits_2(tmp_path, capsys):
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot")
    rc = _main("scripts/bench_dynamics.py")(["--urdf", str(bad), "--quick", "--quiet", "--no-check"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "Pinocchio cannot read the URDF" in err and len(err.splitlines()) == 1, err
