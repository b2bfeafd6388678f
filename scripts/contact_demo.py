"""Write a simulated recording with contacts, for ``python -m dvrk_model.estimate`` (the README's picture).

The default arm tracks a slow sweep in MuJoCo under the package's feed-forward plus PD while a known
force is pushed on the tool tip: 1.5 N along the shaft from 3 s to 5 s, then 3 N across it from 7 s
to 9 s (dVRK base frame). The recording (dVRK conventions: positions, velocities, the motors'
efforts, 200 Hz, csv with a t column) is what a dVRK would log; the applied force is printed.

    python scripts/contact_demo.py -o push.csv
    python -m dvrk_model.estimate --data push.csv --format csv -o forces.csv --plot docs/contact.png
"""

from __future__ import annotations

import sys

import numpy as np

from dvrk_model import PSM, dvrk
from dvrk_model._cli import OneLineParser, run_main

RATE = 200.0          # Hz, the recording
STEP = 1e-3           # s, MuJoCo's
DURATION = 11.0       # s


def main(argv: list[str] | None = None) -> int:
    parser = OneLineParser(prog="scripts/contact_demo.py", description=__doc__.splitlines()[0])
    parser.add_argument("-o", "--output", required=True, help="recording to write (csv)")
    args = parser.parse_args(argv)
    from dvrk_model._io import check_output_path
    from dvrk_model.identify import write_recording
    from dvrk_model.mujoco import track_with_tip_force

    check_output_path(args.output)
    arm = PSM()
    q0 = dvrk.joints_from_dvrk([0.2, -0.3, 0.14])[0]
    A, w = np.array([0.25, 0.2, 0.02]), 2 * np.pi / DURATION

    def ref(t):
        return q0 + A * np.sin(w * t), A * w * np.cos(w * t), -A * w * w * np.sin(w * t)

    shaft = np.asarray(dvrk.X) @ arm.fk(q0)[:3, 2]
    across = np.cross(shaft, [0.0, 0.0, 1.0])
    across /= np.linalg.norm(across)

    def force(t):
        return 1.5 * shaft * (3 <= t < 5) + 3.0 * across * (7 <= t < 9)

    t, q, qd, tau = track_with_tip_force(arm, ref, force, DURATION, timestep=STEP)
    keep = slice(None, None, int(round(1 / (RATE * STEP))))
    u, ud = dvrk.joints_to_dvrk(q[keep], qd[keep])[:2]
    write_recording(args.output, u, ud, dvrk.efforts_to_dvrk(tau[keep]), RATE, "csv")
    print(f"wrote {args.output}: {u.shape[0]} samples at {RATE:g} Hz; pushes: 1.5 N along the shaft at 3–5 s, "
          f"3 N across at 7–9 s ({np.round(across, 3).tolist()} in the dVRK base frame)")
    return 0


if __name__ == "__main__":
    sys.exit(run_main(main))
