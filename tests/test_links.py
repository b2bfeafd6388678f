"""Link inertials: validation, the cylinder rule of docs/model.md §13, and the stored default data."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest
from _helpers import EXACT, assert_close

from dvrk_model import Geometry, LinkInertial, cylinder_inertial, default_links

ROOT = Path(__file__).resolve().parents[1]

# the masses (kg) of the table of docs/model.md §13, copied from it
MODEL_MASSES = [1.4705, 0.98494, 0.44569, 2.091, 0.22491]
RADIUS, L_TOOL = 0.02, 0.4162


def _script():
    spec = importlib.util.spec_from_file_location("make_default_links", ROOT / "scripts" / "make_default_links.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_script_reproduces_stored_data():
    stored = (ROOT / "dvrk_model" / "data" / "default_links.json").read_text()
    assert _script().render() == stored, "scripts/make_default_links.py output differs from the stored file; rerun it"
    assert "docs/model.md §13" in json.loads(stored)["provenance"]


def test_default_links_follow_spec_rule():
    """Mass, CoM at the segment midpoint, and the cylinder moments m r²/2, m(3r²+L²)/12, from docs/model.md §13."""
    g = Geometry()
    links = default_links()
    lengths = [g.e, g.b, g.e, g.b * np.sin(g.gamma), L_TOOL]
    mids = [g.e / 2 * np.array([-np.sin(g.sigma), np.cos(g.sigma), 0]), [-g.b / 2, 0, 0], [-g.e / 2, 0, 0],
            [-g.b * np.sin(g.gamma) / 2, 0, 0], [0, 0, -L_TOOL / 2]]
    axes = [np.array([-np.sin(g.sigma), np.cos(g.sigma), 0]), [1, 0, 0], [1, 0, 0], [1, 0, 0], [0, 0, 1]]
    for link, m, L, mid, u in zip(links, MODEL_MASSES, lengths, mids, axes):
        assert link.mass == m
        assert_close(link.com, mid, atol=EXACT, what=f"{link.name} CoM")
        u = np.asarray(u, float)
        assert_close(u @ link.inertia @ u, m * RADIUS**2 / 2, atol=EXACT, what=f"{link.name} axial moment")
        ev = np.linalg.eigvalsh(link.inertia)
        transverse = m * (3 * RADIUS**2 + L**2) / 12
        assert_close(np.sort(ev), np.sort([m * RADIUS**2 / 2, transverse, transverse]), atol=EXACT,
                     what=f"{link.name} principal moments")


def test_cylinder_rotated_equals_rotation_of_axis_aligned():
    """I(start→end) = R I_z Rᵀ where I_z is the cylinder along z and R maps z to the axis."""
    rng = np.random.default_rng(1)
    m, r = 1.3, 0.03
    for _ in range(10):
        p0, p1 = rng.normal(size=3), rng.normal(size=3)
        L = np.linalg.norm(p1 - p0)
        Q, _ = np.linalg.qr(np.column_stack([p1 - p0, rng.normal(size=(3, 2))]))
        R = Q[:, [1, 2, 0]]                                   # third column ∥ axis
        Iz = np.diag([m * (3 * r**2 + L**2) / 12] * 2 + [m * r**2 / 2])
        link = cylinder_inertial(m, p0, p1, r)
        assert_close(link.inertia, R @ Iz @ R.T, atol=EXACT, what="rotated cylinder")
        assert_close(link.com, (p0 + p1) / 2, atol=EXACT, what="cylinder CoM")


@pytest.mark.parametrize("args, match", [
    ((0.0, [0, 0, 0], np.eye(3)), r"mass must be > 0 kg; got 0.0"),
    ((-1.0, [0, 0, 0], np.eye(3)), r"mass must be > 0 kg; got -1.0"),
    ((np.nan, [0, 0, 0], np.eye(3)), r"mass must be finite"),
    ((1.0, [0, 0], np.eye(3)), r"com must have shape \(3,\); got shape \(2,\)"),
    ((1.0, [0, np.inf, 0], np.eye(3)), r"com must be finite"),
    ((1.0, [0, 0, 0], np.eye(2)), r"inertia must have shape \(3, 3\)"),
    ((1.0, [0, 0, 0], [[1, 0.1, 0], [0, 1, 0], [0, 0, 1]]), r"inertia must be symmetric"),
    ((1.0, [0, 0, 0], np.diag([1.0, 1.0, -0.1])), r"inertia must be positive definite"),
    ((1.0, [0, 0, 0], np.diag([0.1, 0.1, 0.3])), r"violate the triangle inequality"),
])
def test_non_physical_inertials_rejected(args, match):
    with pytest.raises(ValueError, match=match):
        LinkInertial(*args)


def test_flat_plate_reaches_triangle_equality():
    """A thin rectangular plate has I_z = I_x + I_y exactly: accepted."""
    m, a, b = 1.0, 0.3, 0.2
    LinkInertial(m, [0, 0, 0], np.diag([m * b**2 / 12, m * a**2 / 12, m * (a**2 + b**2) / 12]))


def test_from_dict_names_the_key():
    with pytest.raises(ValueError, match=r"links\[2\]: unknown key\(s\) \['masss'\]"):
        LinkInertial.from_dict({"masss": 1, "com": [0, 0, 0], "inertia": np.eye(3).tolist()}, "links[2]")
    with pytest.raises(ValueError, match=r"links\[0\]: missing key\(s\) \['inertia'\]"):
        LinkInertial.from_dict({"mass": 1, "com": [0, 0, 0]}, "links[0]")
    with pytest.raises(ValueError, match=r"links\[1\]\.mass of link 'x' must be > 0"):
        LinkInertial.from_dict({"name": "x", "mass": -1, "com": [0, 0, 0], "inertia": np.eye(3).tolist()}, "links[1]")
    link = LinkInertial.from_dict(LinkInertial(2.0, [0, 0, 1], np.eye(3), "a").to_dict())
    assert link.mass == 2.0 and link.name == "a"


def test_inertial_arrays_are_read_only():
    link = default_links()[0]
    with pytest.raises(ValueError):
        link.com[0] = 1.0


def test_cylinder_rejects_bad_mass_and_radius():
    with pytest.raises(ValueError, match=r"mass must be a real number; got 'x'"):
        cylinder_inertial("x", [0, 0, 0], [1, 0, 0], 0.02)
    with pytest.raises(ValueError, match=r"mass must be > 0 kg; got -1.0"):
        cylinder_inertial(-1.0, [0, 0, 0], [1, 0, 0], 0.02)
    with pytest.raises(ValueError, match=r"radius must be > 0 m"):
        cylinder_inertial(1.0, [0, 0, 0], [1, 0, 0], 0.0)
    with pytest.raises(ValueError, match=r"start and end coincide"):
        cylinder_inertial(1.0, [0, 0, 0], [0, 0, 0], 0.02)
