"""Parameter files: the example, exact round trips (TOML and JSON), both body forms, defaults, and errors naming the key.

Independent checks: the round trip compares the arm rebuilt from the written text with the
original bit for bit (float64 bytes), not with the writer's own output; the standard-parameter
form is checked against the LinkInertial it came from; TOML is parsed by the standard library.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import tomllib
from _helpers import random_geometry, random_links

from dvrk_model import PSM, JointLimits, LinkInertial
from dvrk_model.links import default_links
from dvrk_model.model import ACTUATED, BODY_SETS, N_ACTUATED
from dvrk_model.params import ParamsError, dumps, load_params, parse_params, save_params
from dvrk_model.psm import ACTUATION_TERMS, Actuation

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "params_example.toml"
EXAMPLE_DESCRIPTION = ("dVRK Classic PSM without wrist: the package's defaults (docs/model.md §13 geometry and limits, "
                       "parameters identified from a real arm)")
STANDARD_FORM = 4e-16        # relative: standard parameters → (m, c, I_C) → standard parameters
PROVENANCE = {"recording": "dvrk-psm-recording/2026-12-01", "method": "OLS then SDP (cvxpy, clarabel)",
              "samples": 12000, "weights": [1.0, 0.5, 2.0], "filtered": True,
              "options": {"cutoff_hz": 8.5, "periods": 4, "odd key é": "π ≈ 3.14 \"quoted\" \\ \t"}}


def _bits(x) -> bytes:
    return np.ascontiguousarray(np.asarray(x, dtype=float)).tobytes()


def assert_same_arm(a: PSM, b: PSM) -> None:
    """Bit-for-bit equal parameters (float64 bytes: −0.0 ≠ 0.0 here)."""
    assert a.body_set == b.body_set and a.n == b.n
    assert a.geometry == b.geometry
    assert _bits(a.g0) == _bits(b.g0)
    for k in ("lower", "upper", "effort"):
        assert _bits(getattr(a.limits, k)) == _bits(getattr(b.limits, k)), k
    for la, lb in zip(a.links, b.links, strict=True):
        assert la.mass == lb.mass and la.name == lb.name
        assert _bits(la.com) == _bits(lb.com) and _bits(la.inertia) == _bits(lb.inertia)
    for t in ACTUATION_TERMS:
        assert _bits(getattr(a.actuation, t)) == _bits(getattr(b.actuation, t)), t
    assert _bits(a.parameters) == _bits(b.parameters)


def _random_arm(seed: int, bodies: str = "dvrk") -> PSM:
    rng = np.random.default_rng(seed)
    names = [b.name for b in PSM(bodies=bodies, backend="newton-euler").bodies]
    links = [LinkInertial(l.mass, l.com, l.inertia, name) for l, name in zip(random_links(rng, len(names)), names)]
    lo = -rng.uniform(0.1, 2.0, N_ACTUATED)
    limits = JointLimits(lo, lo + rng.uniform(0.1, 3.0, N_ACTUATED), rng.uniform(0.5, 20.0, N_ACTUATED))
    act = Actuation(coulomb=rng.uniform(0, 1, N_ACTUATED), viscous=rng.uniform(0, 1, N_ACTUATED),
                    offset=rng.normal(size=N_ACTUATED) * 0.1, armature=rng.uniform(0, 0.1, N_ACTUATED))
    return PSM(random_geometry(rng), links, rng.normal(size=3), limits, bodies=bodies, actuation=act,
               backend="newton-euler")


def test_example_is_the_default_arm():
    from dvrk_model.links import identified_defaults

    arm = load_params(EXAMPLE)
    assert_same_arm(arm, PSM(backend="newton-euler"))
    assert arm.description == EXAMPLE_DESCRIPTION
    assert dict(arm.provenance).keys() == identified_defaults()[2].keys(), "where the default numbers come from"


def test_example_is_current():
    assert EXAMPLE.read_text(encoding="utf-8") == dumps(PSM(backend="newton-euler"), EXAMPLE_DESCRIPTION), (
        "examples/params_example.toml is stale: regenerate it with dvrk_model.params.save_params")


def test_the_file_lists_every_body_and_actuated_joint_by_name():
    for bodies in BODY_SETS:
        arm = PSM(bodies=bodies, backend="newton-euler")
        data = tomllib.loads(dumps(arm))
        assert list(data["links"]) == [b.name for b in arm.bodies]
        assert list(data["actuation"]) == list(ACTUATED)
        assert data["bodies"] == bodies and len(data["limits"]["lower"]) == N_ACTUATED


@pytest.mark.parametrize("bodies", BODY_SETS)
@pytest.mark.parametrize("seed", range(3))
def test_toml_round_trip_is_exact(tmp_path, seed, bodies):
    arm = _random_arm(seed, bodies)
    path = save_params(tmp_path / "arm.toml", arm, description='quote " and backslash \\ survive',
                       provenance=PROVENANCE)
    back = load_params(path)
    assert_same_arm(back, arm)
    assert back.description == 'quote " and backslash \\ survive'
    assert json.loads(json.dumps(dict(back.provenance), default=_plain)) == PROVENANCE
    assert dumps(back) == path.read_text(encoding="utf-8"), "dumps → load → dumps changes nothing"


def _plain(x):
    return dict(x) if hasattr(x, "keys") else list(x)


def test_round_trip_keeps_negative_zero_and_extreme_floats(tmp_path):
    arm = _random_arm(9)
    g0 = np.array([-0.0, 5e-324, -1.7976931348623157e308 / 1e300])
    act = Actuation(coulomb=[0.0, 1e-300, 3.0], viscous=[0.1, 0.2, 0.3], offset=[-0.0, -1e-17, 1 / 3], armature=[0, 0, 0])
    arm = PSM(arm.geometry, arm.links, g0, arm.limits, actuation=act, backend="newton-euler")
    assert_same_arm(load_params(save_params(tmp_path / "x.toml", arm)), arm)


def test_json_round_trip_is_exact(tmp_path):
    arm = _random_arm(7)
    data = {"bodies": arm.body_set, "g0": arm.g0.tolist(),
            "geometry": {k: getattr(arm.geometry, k) for k in ("b", "e", "sigma", "gamma")},
            "limits": {k: getattr(arm.limits, k).tolist() for k in ("lower", "upper", "effort")},
            "links": {b.name: {k: v for k, v in l.to_dict().items() if k != "name"}
                      for b, l in zip(arm.bodies, arm.links)},
            "actuation": {j: {t: float(getattr(arm.actuation, t)[i]) for t in ACTUATION_TERMS}
                          for i, j in enumerate(ACTUATED)},
            "provenance": PROVENANCE}
    path = tmp_path / "arm.json"
    path.write_text(json.dumps(data), encoding="utf-8")
    back = load_params(path)
    assert_same_arm(back, arm)
    assert back.provenance["options"]["cutoff_hz"] == 8.5


def test_a_body_given_by_its_standard_parameters(tmp_path):
    """``parameters = [m, mx, …, Izz]`` (about the frame origin) gives the same body as mass, com, inertia."""
    arm = _random_arm(3)
    k = 5
    body = arm.bodies[k].name
    pi = arm.links[k].parameters
    path = tmp_path / "arm.toml"
    path.write_text(f"[links.{body}]\nparameters = {json.dumps(pi.tolist())}\n", encoding="utf-8")
    back = load_params(path)
    np.testing.assert_allclose(back.tree_model.parameters[k], pi, rtol=STANDARD_FORM, atol=0)
    link = back.links[k]
    np.testing.assert_allclose(link.com, arm.links[k].com, rtol=1e-14, atol=1e-16)
    np.testing.assert_allclose(link.inertia, arm.links[k].inertia, rtol=1e-12, atol=1e-16)
    assert link.name == body


def test_missing_keys_keep_the_defaults(tmp_path):
    """What a file does not give is PSM(bodies=…)'s: geometry, g0, limits, and the parameter set's values."""
    default = PSM(backend="newton-euler")
    path = tmp_path / "arm.toml"
    path.write_text("[geometry]\ne = 0.6\n\n[links.pitch_top]\nmass = 2.0\ncom = [0.0, 0.0, 0.0]\n"
                    "inertia = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]\n\n"
                    "[actuation.insertion]\ncoulomb = 0.5\n", encoding="utf-8")
    arm = load_params(path)
    assert (arm.geometry.b, arm.geometry.e) == (0.15, 0.6)
    assert np.array_equal(arm.g0, default.g0)
    for body, a, b in zip(arm.bodies, arm.links, default.links):
        assert a.mass == (2.0 if body.name == "pitch_top" else b.mass), body.name
    expected = default.actuation.coulomb.copy()
    expected[ACTUATED.index("insertion")] = 0.5
    assert _bits(arm.actuation.coulomb) == _bits(expected)
    for t in ("viscous", "offset", "armature"):
        assert _bits(getattr(arm.actuation, t)) == _bits(getattr(default.actuation, t)), t
    (tmp_path / "rep.toml").write_text('parameter_set = "representative"\n', encoding="utf-8")
    assert_same_arm(load_params(tmp_path / "rep.toml"), PSM(links="representative", backend="newton-euler"))
    rep = load_params(tmp_path / "rep.toml")
    assert all(a.mass == b.mass for a, b in zip(rep.links, default_links()))
    assert not np.any(rep.actuation.parameters), "the representative set has no friction"
    (tmp_path / "empty.json").write_text("{}", encoding="utf-8")
    assert_same_arm(load_params(tmp_path / "empty.json"), PSM(backend="newton-euler"))
    (tmp_path / "notes.toml").write_text('bodies = "notes"\n', encoding="utf-8")
    assert_same_arm(load_params(tmp_path / "notes.toml"), PSM(bodies="notes", backend="newton-euler"))


def test_writing_is_atomic_and_refuses_what_a_file_cannot_hold(tmp_path):
    arm = _random_arm(1)
    path = save_params(tmp_path / "arm.toml", arm)
    before = path.read_bytes()
    with pytest.raises(ValueError, match="non-finite number"):
        save_params(path, arm, provenance={"bad": float("nan")})
    with pytest.raises(ValueError, match=r"provenance.runs\[0\]: must be text"):
        save_params(path, arm, provenance={"runs": [{"a": 1}]})
    custom = PSM(arm.geometry, arm.links, bodies=arm.bodies, backend="newton-euler")
    with pytest.raises(ValueError, match="custom body tree"):
        dumps(custom)
    assert path.read_bytes() == before, "a failed write leaves the file as it was"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["arm.toml"], "no temporary file left behind"
    with pytest.raises(ValueError, match="does not exist"):
        save_params(tmp_path / "missing" / "arm.toml", arm)


BAD_TOML = [
    ("colour = 1\n", "colour: unknown key"),
    ('bodies = "wpi"\n', "bodies: must be one of 'dvrk', 'notes'"),
    ('parameter_set = "cad"\n', "parameter_set: must be one of 'identified', 'representative'"),
    ('bodies = "notes"\nparameter_set = "identified"\n', "parameter_set: 'identified' is for the 'dvrk' bodies"),
    ("bodies = 8\n", "bodies: must be one of"),
    ("[geometry]\nlength = 1.0\n", "geometry.length: unknown key"),
    ("[geometry]\nb = -0.1\n", "geometry.b: Geometry.b must be > 0"),
    ("[geometry]\ngamma = 1.6\n", "geometry.gamma: Geometry.gamma must be in (0, π/2)"),
    ("[geometry]\nb = \"0.15\"\n", "geometry.b: must be a number"),
    ("[geometry]\nb = true\n", "geometry.b: must be a number"),
    ("[geometry]\nb = inf\n", "geometry.b: must be finite"),
    ("g0 = [0.0, -9.81]\n", "g0: must be a list of shape 3"),
    ("g0 = [0.0, \"down\", 0.0]\n", "g0[1]: must be a number"),
    ("geometry = 3\n", "geometry: must be a table"),
    ("[limits]\nlower = [0.0, 0.0, 0.5]\n", "limits: JointLimits: lower[2] = 0.5 exceeds upper[2]"),
    ("[limits]\neffort = [1.0, 0.0, 1.0]\n", "limits.effort: JointLimits.effort must be > 0"),
    ("[limits]\nspeed = [1.0, 1.0, 1.0]\n", "limits.speed: unknown key"),
    ("[[links]]\nmass = 1.0\ncom = [0.0, 0.0, 0.0]\ninertia = [[1.0,0,0],[0,1.0,0],[0,0,1.0]]\n",
     "links: must be a table of body tables keyed by body name (yaw_link, pitch_back"),
    ("[links.link1]\nmass = 1.0\n", "links.link1: unknown body; the bodies are yaw_link"),
    ('bodies = "notes"\n[links.pitch_top]\nmass = 1.0\n', "links.pitch_top: unknown body"),
    ("[links.yaw_link]\nmass = 1.0\n", "links.yaw_link.com: missing key"),
    ("[links.yaw_link]\ncolour = 1.0\n", "links.yaw_link.colour: unknown key"),
    ("[links.yaw_link]\nmass = -1.0\ncom = [0.0, 0.0, 0.0]\ninertia = [[1.0,0,0],[0,1.0,0],[0,0,1.0]]\n",
     "links.yaw_link.mass: mass of link 'yaw_link' must be > 0 kg"),
    ("[links.yaw_link]\nmass = 1.0\nparameters = [1.0, 0, 0, 0, 1.0, 0, 0, 1.0, 0, 1.0]\n",
     "links.yaw_link.mass: give either mass, com, inertia or parameters, not both"),
    ("[links.yaw_link]\nparameters = [1.0, 0.0]\n", "links.yaw_link.parameters: must be a list of shape 10"),
    ("[links.yaw_link]\nparameters = [1.0, 0, 0, 0, 1.0, 0, 0, 1.0, 0, 3.0]\n",
     "links.yaw_link.parameters: parameters of body 'yaw_link' are not physically consistent"),
    ("links = 3\n", "links: must be a table"),
    ("[actuation.roll]\ncoulomb = 1.0\n", "actuation.roll: unknown joint; the actuated joints are yaw, pitch, insertion"),
    ("[actuation.yaw]\ncoulomb = -0.1\n", "actuation.yaw.coulomb: must be >= 0; got -0.1"),
    ("[actuation.pitch]\narmature = -1.0\n", "actuation.pitch.armature: must be >= 0"),
    ("[actuation.insertion]\nstiction = 1.0\n", "actuation.insertion.stiction: unknown key"),
    ("[actuation.insertion]\nviscous = \"high\"\n", "actuation.insertion.viscous: must be a number"),
    ("actuation = [1, 2, 3]\n", "actuation: must be a table of joint tables"),
    ("provenance = 3\n", "provenance: must be a table"),
    ("[[provenance.runs]]\na = 1\n", "provenance.runs[0]: must be text, a number"),
    ("[provenance]\nwhen = 2026-12-01\n", "provenance.when: must be text, a number"),
    ("description = 3\n", "description: must be text"),
    ("[geometry\nb = 0.1\n", "malformed TOML"),
]


@pytest.mark.parametrize("text, message", BAD_TOML)
def test_bad_toml_names_the_key(tmp_path, text, message):
    path = tmp_path / "arm.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ParamsError) as info:
        load_params(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}: ") and message in msg and "\n" not in msg, msg


def _links_with(body: str, /, **change) -> dict:
    links = {l.name: {k: v for k, v in l.to_dict().items() if k != "name"} for l in PSM(backend="newton-euler").links}
    links[body].update(change)
    return links


@pytest.mark.parametrize("change, message", [
    (dict(mass=-1.0), "links.pitch_bottom.mass: mass of link 'pitch_bottom' must be > 0 kg"),
    (dict(mass=0.0), "links.pitch_bottom.mass"),
    (dict(inertia=[[1.0, 0, 0], [0, 1.0, 0], [0, 0, 3.0]]),
     "links.pitch_bottom.inertia: inertia of link 'pitch_bottom': principal"),
    (dict(inertia=[[1.0, 0, 0], [0, -1.0, 0], [0, 0, 1.0]]),
     "links.pitch_bottom.inertia: inertia of link 'pitch_bottom' must be positive"),
    (dict(inertia=[[1.0, 0.5, 0], [0, 1.0, 0], [0, 0, 1.0]]),
     "links.pitch_bottom.inertia: inertia of link 'pitch_bottom' must be symm"),
    (dict(inertia=[[1.0, 0, 0], [0, 1.0, 0]]), "links.pitch_bottom.inertia: must be a list of shape 3×3"),
    (dict(com=[0.0, 0.0]), "links.pitch_bottom.com: must be a list of shape 3"),
    (dict(colour="red"), "links.pitch_bottom.colour: unknown key"),
    (dict(name="x"), "links.pitch_bottom.name: unknown key"),
])
def test_bad_link_names_the_key(tmp_path, change, message):
    path = tmp_path / "arm.json"
    path.write_text(json.dumps({"links": _links_with("pitch_bottom", **change)}), encoding="utf-8")
    with pytest.raises(ParamsError) as info:
        load_params(path)
    assert message in str(info.value)


def test_missing_link_key():
    links = _links_with("yaw_link")
    del links["yaw_link"]["com"]
    with pytest.raises(ParamsError, match=r"links\.yaw_link\.com: missing key"):
        parse_params({"links": links}, "x")


def test_json_nan_is_rejected(tmp_path):
    path = tmp_path / "arm.json"
    path.write_text('{"g0": [NaN, 0.0, 0.0]}', encoding="utf-8")
    with pytest.raises(ParamsError, match=r"g0\[0\]: must be finite"):
        load_params(path)
    path.write_text('{"provenance": {"x": [1.0, Infinity]}}', encoding="utf-8")
    with pytest.raises(ParamsError, match=r"provenance\.x\[1\]: must be finite"):
        load_params(path)


@pytest.mark.parametrize("name, content, message", [
    ("arm.yaml", "b: 1", "must end in .toml or .json"),
    ("missing.toml", None, "cannot read parameter file"),
    ("arm.json", "{not json", "malformed JSON"),
    ("arm.json", "[1, 2]", "must hold a table"),
    ("arm.toml", b"\xff\xfe\x00", "cannot read parameter file"),
])
def test_unreadable_or_malformed_files(tmp_path, name, content, message):
    path = tmp_path / name
    if isinstance(content, bytes):
        path.write_bytes(content)
    elif content is not None:
        path.write_text(content, encoding="utf-8")
    with pytest.raises(ParamsError) as info:
        load_params(path)
    assert message in str(info.value)
