"""Names and constants shared by the simulator's modules."""

from __future__ import annotations


from ..backends import BACKENDS as PSM_BACKENDS
from ..model import N_ACTUATED


BACKENDS = tuple(PSM_BACKENDS) + tuple(b for b in ("pinocchio", "mujoco") if b not in PSM_BACKENDS)
CONTROLLERS = ("none", "gravity", "pd", "ctc")
METHODS = ("DOP853", "RK45", "RK23", "Radau", "BDF", "LSODA")
#: Most stick, slip and velocity-reversal events of one run (then it stops, unsuccessful).
MAX_TRANSITIONS = 10_000
#: Relative slack in the sticking condition |σ_j| ≤ 1 (rounding in the equivalent friction).
STICK_TOL = 1e-9
#: rad/s or m/s: the velocity that stands for 0⁺ / 0⁻ in the one-sided fields (its square
#: and its products with any physical number vanish in float64; its sign does not).
_ONE_SIDED = 1e-100

N = N_ACTUATED
_Q, _V = slice(0, N), slice(N, 2 * N)       # positions and velocities in the state y
_W, _D = 2 * N, 2 * N + 1                   # controller work and dissipated energy
