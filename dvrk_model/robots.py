"""Proof on robots this project did not write: the UR3, UR5 and UR10 of ``example-robot-data``.

A Newton–Euler that only agrees with a URDF written by the same project could
share its mistakes. Here the hand-written DH recursion (:mod:`dvrk_model.newton_euler`)
is run on the *published* DH tables of three Universal Robots arms, with the
inertials of the URDFs shipped by example-robot-data (maintained by the
Pinocchio team), and compared with Pinocchio on random states:

    python -m dvrk_model.robots ur5            # or: ur3, ur10; no argument runs all three

The URDF frames of these files are not DH frames (each link frame sits on its
joint, rotated by the xacro's ``rpy``), so :func:`dvrk_model.dh_fit.fit_dh` finds
the constant transforms between them, checks them on random configurations and
re-expresses the inertials in DH frames. Beyond what the fit proves, the report
checks that DH frame 0 is the URDF's frame ``base`` (UR's controller base frame)
and DH frame 6 is ``tool0`` (the flange), which pins down the rows the fit cannot
see (d1 moves frame 0 along axis 1; row 6 only places the tool), and that the
joint map is the identity, ``q_DH = q_URDF`` (up to the URDF's rounding of π/2 to
1.57079632679, found as offsets of 4.9e-12 rad on joints 2 and 4).

DH tables (standard DH, docs/model.md §1, ``θ_i = q_i``, ``a1 = a4 = a5 = a6 = 0``,
``d2 = d3 = 0``, ``α = (π/2, 0, 0, π/2, −π/2, 0)``), from Universal Robots,
"Parameters for calculations of kinematics and dynamics",
https://www.universal-robots.com/articles/ur/parameters-for-calculations-of-kinematics-and-dynamics
(the values also used by P. Corke's Robotics Toolbox, ``models/DH/UR3.py`` …;
the UR5's is "UR5 series 3" of the CB3 user manual, appendix "Robot DH parameter").
The URDFs carry the same numbers: ``d4 = shoulder_offset − elbow_offset +
wrist_1_length`` (comment in ``ur5_robot.urdf``).

Upstream bug (example-robot-data 5.0.0): ``example_robot_data.load("ur3")`` returns
the UR5 (``ROBOTS["ur3"]`` is ``UR5Loader``); this module reads each URDF file by
name instead (``tests/test_robots.py`` states the bug). Needs the optional
``robots`` extra: ``pip install 'dvrk-model[robots]'``.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from ._cli import OneLineParser, nonneg_int
from ._report import CheckRow, all_passed, format_table, rows_to_json
from .dh import Chain, DHRow
from .dh_fit import FIT_TOL, DHFit, compare, fit_dh
from .se3 import frame_change

__all__ = ["RobotSpec", "ROBOTS", "ur_chain", "urdf_path", "load_model", "fit_robot", "robot_report", "main"]

TOLERANCE = 1e-10    # N·m, kg·m², m, rad: the agreement claimed (measured ≤ 2e-13 on all three arms)
_ROUNDED_HALF_PI = np.pi / 2 - 1.57079632679   # the xacro-generated URDFs write π/2 with 12 digits
UR_JOINTS = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint",
             "wrist_1_joint", "wrist_2_joint", "wrist_3_joint")


def ur_chain(d1: float, a2: float, a3: float, d4: float, d5: float, d6: float) -> Chain:
    """The DH chain of a Universal Robots arm (CB3 series): rows ``(d, θ, a, α)`` with θ = 0 offsets.

    >>> arm = ur_chain(0.089159, -0.425, -0.39225, 0.10915, 0.09465, 0.0823)   # the UR5
    >>> arm.joints, arm.rows[1].a, round(arm.rows[4].alpha, 6)
    ('RRRRRR', -0.425, -1.570796)
    """
    h = np.pi / 2
    return Chain((DHRow(d1, 0.0, 0.0, h), DHRow(0.0, 0.0, a2, 0.0), DHRow(0.0, 0.0, a3, 0.0),
                  DHRow(d4, 0.0, 0.0, h), DHRow(d5, 0.0, 0.0, -h), DHRow(d6, 0.0, 0.0, 0.0)))


@dataclass(frozen=True)
class RobotSpec:
    """A robot of example-robot-data with its published DH table.

    ``urdf``: path inside example-robot-data's ``robots`` folder; ``joints``: the
    URDF joints in DH order; ``tool``/``base``: URDF frames expected to coincide
    with DH frame n / DH frame 0; ``source``: where the DH table comes from.
    """

    name: str
    urdf: str
    chain: Chain
    joints: tuple[str, ...] = UR_JOINTS
    tool: str = "tool0"
    base: str = "base"
    source: str = ("Universal Robots, 'Parameters for calculations of kinematics and dynamics' "
                   "(universal-robots.com/articles/ur/parameters-for-calculations-of-kinematics-and-dynamics)")


ROBOTS: dict[str, RobotSpec] = {
    # UR3: d1 = 0.1519, a2 = −0.24365, a3 = −0.21325, d4 = 0.11235, d5 = 0.08535, d6 = 0.0819
    # (UR article; ur3_robot.urdf: 0.1198 − 0.0925 + 0.08505 = 0.11235).
    "ur3": RobotSpec("ur3", "ur_description/urdf/ur3_robot.urdf",
                     ur_chain(0.1519, -0.24365, -0.21325, 0.11235, 0.08535, 0.0819)),
    # UR5: d1 = 0.089159, a2 = −0.425, a3 = −0.39225, d4 = 0.10915, d5 = 0.09465, d6 = 0.0823
    # (UR article; CB3 manual "UR5 series 3"; the table; ur5_robot.urdf's comments).
    "ur5": RobotSpec("ur5", "ur_description/urdf/ur5_robot.urdf",
                     ur_chain(0.089159, -0.425, -0.39225, 0.10915, 0.09465, 0.0823)),
    # UR10: d1 = 0.1273, a2 = −0.612, a3 = −0.5723, d4 = 0.163941, d5 = 0.1157, d6 = 0.0922
    # (UR article; ur10_robot.urdf: 0.220941 − 0.1719 + 0.1149 = 0.163941).
    "ur10": RobotSpec("ur10", "ur_description/urdf/ur10_robot.urdf",
                      ur_chain(0.1273, -0.612, -0.5723, 0.163941, 0.1157, 0.0922)),
}


def _spec(name: str) -> RobotSpec:
    if name not in ROBOTS:
        raise ValueError(f"unknown robot {name!r}; choose one of {', '.join(ROBOTS)}")
    return ROBOTS[name]


def urdf_path(name: str) -> str:
    """Path of the robot's URDF in the installed example-robot-data (``ModuleNotFoundError`` if absent)."""
    spec = _spec(name)
    try:
        import example_robot_data
    except ModuleNotFoundError:
        raise ModuleNotFoundError("example-robot-data is not installed: pip install 'dvrk-model[robots]'") from None
    from os.path import join

    return join(example_robot_data.getModelPath(spec.urdf), spec.urdf)


def load_model(name: str) -> Any:
    """The robot's ``pinocchio.Model`` (kinematics and inertias only: no meshes are loaded)."""
    import pinocchio as pin

    return pin.buildModelFromUrdf(urdf_path(name))


def fit_robot(name: str, seed: int = 0) -> tuple[Any, DHFit]:
    """``(pinocchio model, DHFit)`` of the robot's published DH table on its URDF (q_DH = q_URDF expected)."""
    spec = _spec(name)
    model = load_model(name)
    return model, fit_dh(model, spec.chain, spec.joints, spec.tool, seed=seed)


def robot_report(name: str, samples: int = 100, seed: int = 0) -> list[CheckRow]:
    """Rows comparing the hand-written DH Newton–Euler of ``name`` with Pinocchio on ``samples`` random states.

    ``name`` is one of :data:`ROBOTS` (``ValueError`` naming the choices otherwise).
    Rows: the DH table fits the URDF (axes registered, m / rad); the joint map is
    ``q_DH = q_URDF`` (largest |offset| found, or 2 if a sign flips); DH frame 0 is
    the URDF frame ``base`` and DH frame 6 is ``tool0``; then the rows of
    :func:`dvrk_model.dh_fit.compare` (τ, B, g, C q̇, tool FK, constant link frames).
    """
    import pinocchio as pin

    spec = _spec(name)
    if not (isinstance(samples, (int, np.integer)) and not isinstance(samples, bool) and samples >= 1):
        raise ValueError(f"samples must be an integer ≥ 1; got {samples!r}")
    model, fit = fit_robot(name, seed=seed)
    data = model.createData()
    pin.framesForwardKinematics(model, data, pin.neutral(model))
    base = np.array(data.oMf[model.getFrameId(spec.base)].homogeneous)
    d_base = max(frame_change(fit.base, base))
    d_tool = max(frame_change(fit.tool, np.eye(4)))
    s, o = fit.signs, fit.offsets
    rows = [
        CheckRow("DH table fits the URDF (joint axes registered)", float(max(fit.axis_error.max(),
                 fit.axis_distance.max())), FIT_TOL, f"m / rad; {len(fit.joint_names)} joints"),
        CheckRow("joint map q_DH = q_URDF (largest offset found)", float(max(np.abs(s - 1).max(), np.abs(o).max())),
                 TOLERANCE, "rad; offsets " + ", ".join(f"{x:.2g}" for x in o)
                 + f" (the URDF's π/2 − 1.57079632679 = {_ROUNDED_HALF_PI:.2g})"),
        CheckRow(f"DH frame 0 = URDF frame {spec.base!r}", d_base, TOLERANCE, "m / rad"),
        CheckRow(f"DH frame {fit.n} = URDF frame {spec.tool!r}", d_tool, TOLERANCE, "m / rad"),
    ]
    return rows + compare(fit, model, samples=samples, seed=seed, tolerance=TOLERANCE)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m dvrk_model.robots [ROBOT ...] [--samples N] [--seed S] [--json]``; exit 0 pass, 1 fail, 2 error."""
    parser = OneLineParser(prog="python -m dvrk_model.robots",
                                     description="Hand-written DH Newton–Euler vs Pinocchio on robots of "
                                                 "example-robot-data (published DH tables).")
    parser.add_argument("robots", nargs="*", metavar="ROBOT",
                        help=f"robots to check, among {', '.join(ROBOTS)} (default: all)")
    parser.add_argument("--samples", type=nonneg_int, default=100, help="random states per robot (default 100)")
    parser.add_argument("--seed", type=nonneg_int, default=0, help="random seed (default 0)")
    parser.add_argument("--json", action="store_true", help="print the rows as JSON")
    args = parser.parse_args(argv)
    if args.samples < 1:
        parser.error(f"--samples must be ≥ 1; got {args.samples}")
    from ._cli import require
    from ._limits import check_limit
    try:
        check_limit("samples", args.samples, "--samples")
        require("example_robot_data", purpose=parser.prog)
    except ValueError as exc:
        parser.error(str(exc))
    unknown = [r for r in args.robots if r not in ROBOTS]
    if unknown:
        parser.error(f"unknown robot {unknown[0]!r}; choose among {', '.join(ROBOTS)}")
    args.robots = args.robots or list(ROBOTS)
    reports: dict[str, list[CheckRow]] = {}
    try:
        for name in args.robots:
            reports[name] = robot_report(name, samples=args.samples, seed=args.seed)
    except (ModuleNotFoundError, OSError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.json:
        rows = [CheckRow(f"{name}: {r.name}", r.error, r.tolerance, r.detail)
                for name, rs in reports.items() for r in rs]
        print(rows_to_json(rows, robots=list(reports), samples=args.samples, seed=args.seed))
    else:
        for name, rs in reports.items():
            print(format_table(rs, title=f"{name}: hand-written DH Newton–Euler vs Pinocchio "
                                         f"({ROBOTS[name].urdf}, {args.samples} random states)"))
            print()
    return 0 if all(all_passed(rs) for rs in reports.values()) else 1


if __name__ == "__main__":
    from ._cli import run_main

    raise SystemExit(run_main(main))
