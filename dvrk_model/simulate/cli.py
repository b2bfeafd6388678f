"""``python -m dvrk_model.simulate``: the command line."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence

import numpy as np

from ..backends import BACKENDS as PSM_BACKENDS
from ..model import ACTUATED, BODY_SETS, N_ACTUATED, UNITS
from ..psm import DEFAULT_G0, PSM
from ..sim_result import SimulationResult
from .backends import BackendUnavailable, Dynamics, dynamics_backend
from .common import BACKENDS, CONTROLLERS, METHODS
from .controllers import (
    DEFAULT_KD,
    DEFAULT_KP,
    ComputedTorque,
    Controller,
    GravityCompensation,
    PDGravity,
    Quintic,
    Sinusoid,
    Trajectory,
    ZeroTorque,
)
from .integrate import simulate
from .plot import plot_result

CLI_DEFAULTS = {
    "qbar0": {"yaw": 0.0, "pitch": 0.0, "insertion": 0.1},
    "target": {"yaw": 0.4, "pitch": 0.3, "insertion": 0.15},
    "amplitude": {"yaw": 0.4, "pitch": 0.3, "insertion": 0.05},
}


def _defaults(key: str) -> list[float]:
    return [CLI_DEFAULTS[key][name] for name in ACTUATED]


def _build_controller(args: argparse.Namespace, model: Dynamics, qbar0: Sequence[float]) -> Controller:
    """The controller of ``--controller``; its reference starts at the run's initial q̄ (``--qbar0`` or the
    mapped ``--q0``)."""
    if args.controller == "none":
        return ZeroTorque()
    if args.controller == "gravity":
        return GravityCompensation(model)
    target = np.array(args.target)
    if args.controller == "pd":
        return PDGravity(model, target, kp=args.kp, kd=args.kd)
    if args.trajectory == "sine":
        traj: Trajectory = Sinusoid(qbar0, args.amplitude, args.frequency)
    else:
        traj = Quintic(qbar0, target, duration=args.duration / 2 if args.move_time is None else args.move_time)
    return ComputedTorque(model, traj, omega=args.omega)


def _joint_metavar(prefix: str) -> tuple[str, ...]:
    return tuple(f"{prefix}{j + 1}" for j in range(N_ACTUATED))


def _units(per_unit: str) -> str:
    return ", ".join(per_unit.format(u) for u in UNITS)


def _fmt(values: Sequence[float]) -> str:
    return " ".join(f"{x:g}" for x in values)


def _parser() -> argparse.ArgumentParser:
    from .._cli import OneLineParser, add_arm_arguments, finite_float, positive_float

    joints = ", ".join(f"{n} [{u}]" for n, u in zip(ACTUATED, UNITS))
    p = OneLineParser(prog="python -m dvrk_model.simulate",
                      description="Simulate the PSM (without wrist) under a controller; print a summary, "
                                  "optionally plot it. Joint-limit violations are reported, not prevented.")
    p.add_argument("--controller", choices=CONTROLLERS, default="none",
                   help="none: zero torque; gravity: gravity compensation; pd: PD + gravity compensation to "
                        "--target; ctc: computed torque tracking --trajectory (default: none)")
    p.add_argument("--duration", type=positive_float, default=2.0, help="simulated time [s] (default 2)")
    start = p.add_mutually_exclusive_group()
    start.add_argument("--qbar0", type=finite_float, nargs=N_ACTUATED, default=_defaults("qbar0"),
                   metavar=_joint_metavar("Q"), help=f"initial q̄: {joints} (default {_fmt(_defaults('qbar0'))})")
    rate = p.add_mutually_exclusive_group()
    rate.add_argument("--qbar-d0", type=finite_float, nargs=N_ACTUATED, default=[0.0] * N_ACTUATED,
                   metavar=_joint_metavar("V"), help=f"initial q̄̇ [{_units('{}/s')}] (default 0)")
    start.add_argument("--q0", type=finite_float, nargs=N_ACTUATED, default=None, metavar=("YAW", "PITCH", "INSERTION"),
                       help="initial pose in the dVRK controller's joint values instead of --qbar0 (rad, rad, m; the "
                            "arm's signs and its instrument's insertion offset, dvrk_model.dvrk.joints_from_dvrk)")
    rate.add_argument("--qd0", type=finite_float, nargs=N_ACTUATED, default=None, metavar=("V1", "V2", "V3"),
                      help="initial joint rates in the dVRK controller's values instead of --qbar-d0 (rad/s, rad/s, m/s)")
    p.add_argument("--target", type=finite_float, nargs=N_ACTUATED, default=_defaults("target"),
                   metavar=_joint_metavar("Q"),
                   help=f"pd set point, or end of the ctc quintic (default {_fmt(_defaults('target'))})")
    p.add_argument("--kp", type=finite_float, nargs=N_ACTUATED, default=list(DEFAULT_KP), metavar=_joint_metavar("K"),
                   help=f"pd stiffness [{', '.join(f'N·m/{u}' if u == 'rad' else f'N/{u}' for u in UNITS)}] "
                        f"(default {_fmt(DEFAULT_KP)})")
    p.add_argument("--kd", type=finite_float, nargs=N_ACTUATED, default=list(DEFAULT_KD), metavar=_joint_metavar("D"),
                   help=f"pd damping (default {_fmt(DEFAULT_KD)})")
    p.add_argument("--trajectory", choices=("sine", "quintic"), default="sine",
                   help="ctc reference: sine about --qbar0, or quintic from --qbar0 to --target (default sine)")
    p.add_argument("--amplitude", type=finite_float, nargs=N_ACTUATED, default=_defaults("amplitude"),
                   metavar=_joint_metavar("A"),
                   help=f"sine amplitudes [{', '.join(UNITS)}] (default {_fmt(_defaults('amplitude'))})")
    p.add_argument("--frequency", type=positive_float, default=0.5, help="sine frequency [Hz] (default 0.5)")
    p.add_argument("--move-time", type=positive_float, default=None, help="quintic duration [s] (default duration/2)")
    p.add_argument("--omega", type=positive_float, default=10.0,
                   help="ctc error bandwidth: Kp = ω², Kd = 2ω (default 10 rad/s)")
    p.add_argument("--backend", choices=BACKENDS, default="auto",
                   help="dynamics backend (default auto: the fastest the installation has, PSM(backend='auto'))")
    p.add_argument("--bodies", choices=BODY_SETS, default=None,
                   help="the arm's bodies: dvrk (the real mechanism, default) or notes (the notes' 5-link chain)")
    add_arm_arguments(p)   # --arm, --params (a file: geometry, bodies, inertials, friction, limits, g0), --tool(-length)
    p.add_argument("--no-gravity", action="store_true", help="g0 = 0")
    p.add_argument("--g0", type=finite_float, nargs=3, default=None, metavar=("GX", "GY", "GZ"),
                   help=f"gravity in frame 0 [m/s²] (default: the parameter file's, else {_fmt(DEFAULT_G0)})")
    p.add_argument("--method", choices=METHODS, default="DOP853", help="solve_ivp method (default DOP853)")
    p.add_argument("--rtol", type=positive_float, default=1e-10, help="relative tolerance (default 1e-10)")
    p.add_argument("--atol", type=positive_float, default=1e-12, help="absolute tolerance (default 1e-12)")
    p.add_argument("--tight", action="store_true", help="rtol 1e-12, atol 1e-14")
    p.add_argument("--sample-rate", type=positive_float, default=200.0, help="output samples per second (default 200)")
    p.add_argument("--plot", metavar="PNG", help="write the plot there")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--csv", metavar="PATH", help="also write the trajectory there (CSV, one row per output sample: "
                                                 "t [s], q̄, q̄̇, τ̄ and the reference if the controller has one)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def _plant(args: argparse.Namespace) -> PSM:
    """The simulated arm from ``--arm``, ``--params``, ``--tool``/``--tool-length``, ``--bodies``, ``--g0``, ``--no-gravity``."""
    from .._cli import arm_from_args

    backend = args.backend if args.backend in PSM_BACKENDS else "auto"
    arm = arm_from_args(args, backend=backend, bodies=args.bodies or (None if args.arm else "dvrk"))
    if args.no_gravity or args.g0 is not None:
        g0 = (0.0, 0.0, 0.0) if args.no_gravity else args.g0
        arm = arm._replace(g0=g0, backend=backend)
    return arm


def _start(args: argparse.Namespace, psm: PSM) -> tuple[list[float], list[float]]:
    """The initial q̄, q̄̇: --qbar0/--qbar-d0, or --q0/--qd0 in the dVRK's values mapped with the arm's own
    signs and instrument offset; the defaults where neither is given."""
    qbar0, qbar_d0 = list(args.qbar0), list(args.qbar_d0)
    if args.q0 is not None or args.qd0 is not None:
        from ..dvrk import joints_from_dvrk, joints_to_dvrk

        q0 = args.q0 if args.q0 is not None else joints_to_dvrk(qbar0, arm=psm, tool_length=psm.tool_length)[0]
        mapped, rates, _ = joints_from_dvrk(q0, args.qd0, arm=psm, tool_length=psm.tool_length)
        qbar0 = mapped.tolist()
        if rates is not None:
            qbar_d0 = rates.tolist()
    return qbar0, qbar_d0


def write_trajectory_csv(result: SimulationResult, path: str) -> str:
    """Write ``result``'s samples to ``path`` (atomically) as CSV: ``t`` [s], then per joint ``qbar_<joint>``,
    ``qbar_d_<joint>``, ``tau_<joint>`` (and ``reference_<joint>`` if the controller has a reference) in the
    home coordinates' units (rad, m; rad/s, m/s; N·m, N), one row per output sample. Returns ``path``."""
    from .._io import atomic_write_text

    cols = [("t", result.t[:, None], "s")]
    units = {"rad": ("rad", "rad/s", "N m"), "m": ("m", "m/s", "N")}
    for key, arr in (("qbar", result.qbar), ("qbar_d", result.qbar_d), ("tau", result.tau),
                     ("reference", result.reference)):
        if arr is None:
            continue
        for j, (name, unit) in enumerate(zip(ACTUATED, UNITS)):
            u = units[unit][{"qbar": 0, "reference": 0, "qbar_d": 1, "tau": 2}[key]]
            cols.append((f"{key}_{name}", arr[:, j:j + 1], u))
    header = ",".join(f"{name} [{u}]" for name, _, u in cols)
    data = np.hstack([c for _, c, _ in cols])
    lines = [header] + [",".join(repr(float(x)) for x in row) for row in data]
    atomic_write_text(path, "\n".join(lines) + "\n")
    return path


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point; exit 0 on a completed run, 2 on bad arguments, 1 if the solver failed."""
    parser = _parser()
    args = parser.parse_args(argv)
    if args.tight:
        args.rtol, args.atol = 1e-12, 1e-14
    if args.no_gravity and args.g0 is not None:
        parser.error("--no-gravity and --g0 exclude each other")
    if args.params is not None and args.bodies is not None:
        parser.error("--params and --bodies exclude each other (the file has a bodies key)")
    try:
        from .._io import IMAGE_SUFFIXES, check_outputs

        check_outputs(("--plot", args.plot, IMAGE_SUFFIXES), ("--csv", args.csv, ".csv"),
                      inputs=[args.params] if args.params else [])
        psm = _plant(args)
        qbar0, qbar_d0 = _start(args, psm)
        # the controllers get a perfect model: the plant in the same backend (MuJoCo: the package's own)
        model = psm if args.backend == "mujoco" else dynamics_backend(psm, args.backend)
        controller = _build_controller(args, model, qbar0)
        result = simulate(psm, controller, qbar0, qbar_d0, args.duration, backend=args.backend,
                          method=args.method, rtol=args.rtol, atol=args.atol, sample_rate=args.sample_rate,
                          progress=False if args.quiet else None)
        if args.plot:
            plot_result(result, args.plot)
        if args.csv:
            write_trajectory_csv(result, args.csv)
    except (ValueError, BackendUnavailable, OSError) as exc:
        parser.error(str(exc).splitlines()[0])
    except FloatingPointError as exc:          # the motion itself broke down (e.g. a singular B̄)
        print(f"{parser.prog}: simulation failed: {str(exc).splitlines()[0]}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(result.summary(), indent=2))
    else:
        print(result.format_summary())
        if args.plot:
            print(f"plot written to {args.plot}")
        if args.csv:
            print(f"trajectory written to {args.csv}")
    return 0 if result.success else 1
