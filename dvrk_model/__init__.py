"""dvrk_model — the da Vinci PSM without wrist: DH kinematics, RCM parallelogram, Newton–Euler dynamics.

The arm is defined once, in :mod:`dvrk_model.model` (a tree of bodies with DH rows and
joint couplings); the core (:mod:`dh`, :mod:`model`, :mod:`psm`, :mod:`newton_euler`,
:mod:`dynamics`, :mod:`links`, :mod:`backends`, :mod:`dvrk`) depends on numpy only. Pinocchio and yourdfpy
are used by the URDF export and the cross-checks (:mod:`dvrk_model.urdf`,
:mod:`dvrk_model.check`). See docs/model.md for the mathematics.

>>> import dvrk_model
>>> arm = dvrk_model.PSM()
>>> arm.fk([0.0, 0.0, 0.0]).shape
(4, 4)
"""

from . import _signals  # noqa: F401, I001 - first: Ctrl-C during the imports -> one line, exit 130
from .dh import Chain, DHRow, Tree
from .dynamics import TreeModel
from .links import LinkInertial, cylinder_inertial, default_links
from .model import Body, psm_bodies
from .psm import DEFAULT_G0, DEFAULT_LIMITS, POLAR_CHAIN, PSM, Actuation, Geometry, JointLimits

from ._version import __version__  # one place, readable from every layer

__all__ = [
    "PSM", "Geometry", "JointLimits", "Actuation", "DEFAULT_G0", "DEFAULT_LIMITS", "POLAR_CHAIN",
    "Body", "psm_bodies", "Chain", "Tree", "DHRow", "TreeModel", "LinkInertial",
    "cylinder_inertial", "default_links",
    "__version__",
]
