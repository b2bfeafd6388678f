"""``python -m dvrk_model <command> [arguments]``: one entry point for every command of the package.

Each command is a module with a ``main(argv)``; this dispatcher imports the module named in
:data:`COMMANDS` (the first of its candidate paths that exists, so a module split into a package
keeps its command) and runs its ``main`` in :func:`dvrk_model._cli.run_main` (one-line errors,
the package's exit codes). ``python -m dvrk_model.check`` and the other module entry points keep
working. The shared model arguments (``--arm``, ``--params``, ``--tool``, ``--tool-length``) are
in :func:`dvrk_model._cli.add_arm_arguments`.

    python -m dvrk_model                 # the list of commands
    python -m dvrk_model check --samples 50
    python -m dvrk_model urdf --help
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
from typing import Sequence

from ._cli import EXIT_BAD_INPUT, EXIT_OK, run_main

__all__ = ["COMMANDS", "main", "available_commands"]

#: command → (candidate module paths, one line of what it does)
COMMANDS: dict[str, tuple[tuple[str, ...], str]] = {
    "check": (("dvrk_model.check",), "cross-check the model against Pinocchio, yourdfpy, MuJoCo and the identities of docs/model.md"),
    "urdf": (("dvrk_model.urdf",), "write the arm's URDF (inertials, mimic joints)"),
    "mjcf": (("dvrk_model.mujoco", "dvrk_model.mjcf"), "write the arm's MJCF for MuJoCo"),
    "identify": (("dvrk_model.identify",), "identify the dynamic parameters from a recording"),
    "simulate": (("dvrk_model.simulate",), "simulate the arm (forward dynamics)"),
    "estimate": (("dvrk_model.estimate",), "estimate forces from a recording"),
    "draw": (("dvrk_model.draw",), "draw the arm at a pose"),
    "codegen": (("dvrk_model.codegen",), "generate the closed-form dynamics code"),
    "symbolic": (("dvrk_model.symbolic",), "derive the dynamics symbolically"),
    "robots": (("dvrk_model.robots",), "check the algorithms on other robots (example-robot-data)"),
    "arms": ((), "list the shipped arms"),
}


def _module_of(command: str) -> str | None:
    for path in COMMANDS[command][0]:
        try:
            if importlib.util.find_spec(path) is not None:
                return path
        except ModuleNotFoundError:
            continue
    return None


def available_commands() -> tuple[str, ...]:
    """The commands whose module is installed (``arms`` always)."""
    return tuple(c for c in COMMANDS if c == "arms" or _module_of(c) is not None)


def _usage() -> str:
    lines = ["usage: python -m dvrk_model <command> [arguments]   (python -m dvrk_model <command> --help)", "",
             "commands:"]
    lines += [f"  {c:<10} {COMMANDS[c][1]}" for c in available_commands()]
    return "\n".join(lines)


def _arms(argv: Sequence[str]) -> int:
    from ._validate import quote
    from .arm import available_arms, load_arm

    if argv:                                  # each argument quoted: a newline or \r in one stays on this line
        print(f"python -m dvrk_model arms: error: takes no arguments; got {' '.join(quote(a) for a in argv)}",
              file=sys.stderr)
        return EXIT_BAD_INPUT
    for name in available_arms():
        arm = load_arm(name)
        print(f"{name:<10} {len(arm.body_rows)} bodies, joints {', '.join(arm.joint_names)}; {arm.description}")
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    """Dispatch ``argv`` (default ``sys.argv[1:]``): the first item names the command."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(_usage(), file=sys.stdout if argv else sys.stderr)
        return EXIT_OK if argv else EXIT_BAD_INPUT
    command, rest = argv[0], argv[1:]
    if command not in COMMANDS:
        print(f"python -m dvrk_model: error: unknown command {command!r}; commands: "
              f"{', '.join(available_commands())}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if command == "arms":
        return run_main(_arms, rest, prog="python -m dvrk_model arms")
    path = _module_of(command)
    if path is None:
        print(f"python -m dvrk_model: error: the command {command!r} is not installed "
              f"({' or '.join(COMMANDS[command][0])} is missing)", file=sys.stderr)
        return EXIT_BAD_INPUT
    module = importlib.import_module(path)
    entry = getattr(module, "main", None)
    if entry is None:
        print(f"python -m dvrk_model: error: {path} has no main()", file=sys.stderr)
        return EXIT_BAD_INPUT
    return run_main(entry, rest, prog=f"python -m dvrk_model {command}")


if __name__ == "__main__":
    raise SystemExit(main())
