"""The arm drawing (dvrk_model.draw): what is drawn has the geometry of docs/model.md §2, §7, and the CLI behaves.

Independent computation: the side lengths of the parallelogram and of the tool-holder
triangle, |P0P1| = |P2P3| = e, |P1P2| = |P3P0| = b, |P3P4| = b sin γ, |P4P0| = b cos γ
(docs/model.md §2), read back from the drawn lines, in 3-d and in the side view (which must show the
parallelogram in true shape at any yaw); the tool axis through the RCM; and for the real
mechanism's bodies (docs/model.md §7; the dVRK Classic URDF): the second long link parallel to the first and
PITCH_AXIS_OFFSET away along the pitch axis (the normal of the parallelogram's plane), its
front side ending at the RCM shifted by the same offset, and the insertion stage moving
opposite to the tool (its end at −tip, the RCM being the origin).
"""

from __future__ import annotations

import numpy as np
import pytest
from _helpers import EXACT, assert_close, random_geometry

from dvrk_model import PSM
from dvrk_model.draw import PALETTE, body_colors, draw_arm, main, save_figure
from dvrk_model.model import BODY_SETS, PITCH_AXIS_OFFSET

SEED = 5


def _arm(*args, **kw) -> PSM:
    return PSM(*args, backend="newton-euler", **kw)


def _segments(ax):
    """{label: (k, d) array of the points} of the labelled lines of an axes (2-d or 3-d)."""
    out = {}
    for line in ax.lines:
        lab = line.get_label()
        if lab.startswith("_"):
            continue
        pts = np.array(line.get_data_3d() if hasattr(line, "get_data_3d") else line.get_data(), dtype=float).T
        out[lab] = pts
    return out


def _body(seg, name):
    """The drawn polyline of the body ``name`` (its legend label starts with the name)."""
    hits = [v for k, v in seg.items() if k.split(" (")[0] == name]
    assert len(hits) == 1, f"body {name!r} drawn {len(hits)} times: {sorted(seg)}"
    return hits[0]


def _chord(p):
    return float(np.linalg.norm(p[-1] - p[0]))


def _expected_lengths(g):
    """Chord lengths of the notes' bodies and the two constraint lines (docs/model.md §2)."""
    return {"yaw_link": g.e, "pitch_back": g.b, "pitch_bottom": g.e, "pitch_end": g.b * np.sin(g.gamma),
            "closing side P3–P0 (constraint)": g.b, "P4–P0 (b cos γ)": g.b * np.cos(g.gamma)}


def _drawn(seg, label):
    return seg[label] if label in seg else _body(seg, label)


@pytest.mark.parametrize("view", ["3d", "side"])
@pytest.mark.parametrize("bodies", BODY_SETS)
def test_drawn_parallelogram_has_the_arm_geometry(view, bodies):
    rng = np.random.default_rng(SEED)
    for _ in range(3):
        g = random_geometry(rng)
        arm = _arm(g, g0=rng.normal(size=3), bodies=bodies)
        qbar = [rng.uniform(-1.5, 1.5), rng.uniform(-0.9, 0.9), rng.uniform(0, 0.24)]
        fig = draw_arm(arm, qbar, views=(view,))
        seg = _segments(fig.axes[0])
        for label, length in _expected_lengths(g).items():
            assert_close(_chord(_drawn(seg, label)), length, atol=EXACT, what=f"{view}: |{label}|")
        # the RCM marker is at the origin of frame 0 and the tool axis passes through it
        assert_close(seg["RCM (P0)"][0], np.zeros(seg["RCM (P0)"].shape[1]), atol=EXACT, what="RCM marker")
        a, b = seg["tool axis (z4 = z5)"]
        d = (b - a) / np.linalg.norm(b - a)
        off = -a - ((-a) @ d) * d
        assert_close(np.linalg.norm(off), 0.0, atol=EXACT, what=f"{view}: distance of the tool axis from the RCM")
        # the insertion ends at the tool tip, d5 = q̄3 + b cos γ from P4
        assert_close(_chord(_body(seg, "insertion")), abs(qbar[2] + g.b * np.cos(g.gamma)), atol=EXACT,
                     what=f"{view}: insertion length")
        assert_close(_body(seg, "insertion")[-1], seg["tool tip (O5)"][0], atol=EXACT, what="tip marker")


def test_every_body_of_the_tree_is_drawn_where_the_mechanism_has_it():
    rng = np.random.default_rng(SEED + 1)
    for _ in range(3):
        g = random_geometry(rng)
        arm = _arm(g)
        qbar = [rng.uniform(-1.5, 1.5), rng.uniform(-0.9, 0.9), rng.uniform(0, 0.24)]
        seg = _segments(draw_arm(arm, qbar, views=("3d",)).axes[0])
        drawn = [k.split(" (")[0] for k in seg if k.split(" (")[0] in {b.name for b in arm.bodies}]
        assert drawn == [b.name for b in arm.bodies], "every body, once, in the order of the body list"
        P0, P1, P2 = (_body(seg, n)[-1] if n != "P0" else np.zeros(3) for n in ("P0", "yaw_link", "pitch_back"))
        normal = np.cross(P1 - P0, P2 - P1)
        normal /= np.linalg.norm(normal)
        bottom, top = _body(seg, "pitch_bottom"), _body(seg, "pitch_top")
        shift = top[-1] - bottom[-1]                               # second long link: offset along the pitch axis
        assert_close(np.linalg.norm(shift), PITCH_AXIS_OFFSET, atol=EXACT, what="|pitch_top − pitch_bottom|")
        assert_close(abs(shift @ normal), PITCH_AXIS_OFFSET, atol=EXACT, what="offset along the pitch axis")
        assert_close(top[-1] - top[-2], bottom[-1] - bottom[0], atol=EXACT, what="pitch_top parallel to pitch_bottom")
        assert_close(_body(seg, "pitch_front")[-1], shift, atol=EXACT, what="pitch_front ends at the shifted RCM")
        assert_close(_chord(_body(seg, "pitch_front")), g.b, atol=EXACT, what="|pitch_front| = b")
        assert_close(_body(seg, "insertion_stage")[-1], -_body(seg, "insertion")[-1], atol=EXACT,
                     what="insertion stage moves opposite to the tool (its end at −tip)")


def test_body_colours_follow_the_body_list():
    for bodies in BODY_SETS:
        arm = _arm(bodies=bodies)
        seg_colors = {}
        for line in draw_arm(arm, [0.2, -0.3, 0.1]).axes[0].lines:
            name = line.get_label().split(" (")[0]
            if name in {b.name for b in arm.bodies}:
                seg_colors[name] = line.get_color()
        colors = body_colors(arm.bodies)
        assert [seg_colors[b.name] for b in arm.bodies] == list(colors)
        assert len(set(colors)) == arm.n <= len(PALETTE), "distinct colours"


def test_side_view_is_the_xz_projection_at_zero_yaw():
    arm = _arm()
    side = _segments(draw_arm(arm, [0.0, 0.3, 0.1], views=("side",)).axes[0])
    xz = _segments(draw_arm(arm, [0.0, 0.3, 0.1], views=("xz",)).axes[0])
    assert side.keys() == xz.keys()
    for label in side:
        assert_close(side[label], xz[label], atol=EXACT, what=f"side vs xz at q̄1 = 0: {label}")


def test_side_view_shows_the_second_loop_behind_the_first():
    """The offset of the double parallelogram is along the pitch axis, normal to the side view's plane."""
    seg = _segments(draw_arm(_arm(), [0.7, -0.3, 0.1], views=("side",)).axes[0])
    assert_close(_body(seg, "pitch_top")[[0, -1]], _body(seg, "pitch_bottom")[[0, -1]], atol=EXACT,
                 what="pitch_top projects onto pitch_bottom")


def test_saved_png_is_a_real_picture(tmp_path):
    import matplotlib.image as mpimg

    path = tmp_path / "arm.png"
    save_figure(draw_arm(_arm(), [0.4, -0.3, 0.12], views=("3d", "side", "xy")), path)
    img = mpimg.imread(path)
    assert img.ndim == 3 and img.shape[1] > 1500 and img.shape[0] > 500
    assert img[..., :3].std() > 0.02, "the drawing looks blank"
    assert not list(tmp_path.glob(".*.tmp")), "temporary file left behind"


def test_out_of_limits_pose_is_flagged_in_the_title():
    fig = draw_arm(_arm(), [0.0, 1.2, 0.1])
    assert "outside joint limits: pitch" in fig._suptitle.get_text()


@pytest.mark.parametrize("kwargs, match", [
    ({"qbar": [0, 0]}, "qbar must have shape"),
    ({"qbar": [0, 0, np.inf]}, "qbar must be finite"),
    ({"views": ()}, "views must be among"),
    ({"triad": -1.0}, "triad must be > 0"),
])
def test_draw_rejects_bad_input(kwargs, match):
    args = {"qbar": [0, 0, 0.1]} | kwargs
    with pytest.raises(ValueError, match=match):
        draw_arm(_arm(), **args)


def test_save_figure_rejects_bad_paths(tmp_path):
    fig = draw_arm(_arm(), [0, 0, 0.1])
    with pytest.raises(ValueError, match="does not exist"):
        save_figure(fig, tmp_path / "missing" / "a.png")
    with pytest.raises(ValueError, match="is a directory"):
        save_figure(fig, _dir_png(tmp_path))
    with pytest.raises(ValueError, match="must end in one of"):
        save_figure(fig, tmp_path / "a.docx")


def _dir_png(tmp_path):
    d = tmp_path / "d.png"
    d.mkdir()
    return d


def test_cli_writes_the_drawing(tmp_path):
    out = tmp_path / "arm.png"
    assert main(["--qbar", "0.5", "-0.4", "0.12", "-o", str(out), "--view", "3d", "side"]) == 0
    assert out.stat().st_size > 30_000
    notes = tmp_path / "notes.png"
    assert main(["-o", str(notes), "--bodies", "notes"]) == 0 and notes.stat().st_size > 10_000


def test_cli_takes_the_pose_in_dvrk_joint_values(tmp_path, monkeypatch):
    """--q is the controller's joint values: q̄ = S q + s with the Classic's signs S = diag(−1, −1, +1) and
    insertion offset s3 = −(0.4318 − 0.4162) m of its default instrument, the large needle driver (the
    dVRK's PSM.json and LARGE_NEEDLE_DRIVER_400006.json, written out here); --tool-length moves s3."""
    import dvrk_model.draw as draw

    seen = []
    real = draw.draw_arm
    monkeypatch.setattr(draw, "draw_arm", lambda psm, qbar, **kw: seen.append(np.asarray(qbar)) or real(psm, qbar, **kw))
    q = (0.3, -0.2, 0.14)
    assert main(["--q", *map(str, q), "-o", str(tmp_path / "a.png")]) == 0
    assert main(["--q", *map(str, q), "--tool-length", "0.40", "-o", str(tmp_path / "b.png")]) == 0
    assert_close(seen[0], [-0.3, 0.2, 0.14 - (0.4318 - 0.4162)], atol=EXACT, what="q̄ of --q")
    assert_close(seen[1], [-0.3, 0.2, 0.14 - (0.4318 - 0.40)], atol=EXACT, what="q̄ of --q, --tool-length 0.40")


@pytest.mark.parametrize("argv, match", [
    (["--qbar", "0", "0", "0", "--q", "0", "0", "0.1", "-o", "a.png"], "not allowed with argument"),
    (["--qbar", "0", "0"], "expected 3 argument"),
    (["--qbar", "0", "0", "x", "-o", "a.png"], "must be a real number"),
    (["--view", "top", "-o", "a.png"], "invalid choice"),
    ([], "required: -o/--output"),
    (["-o", "/nonexistent-folder/a.png"], "does not exist"),
    (["-o", "a.unknown"], "must end in one of"),
    (["-o", "a.png", "--geometry", "-0.1", "0.5", "0", "0.3"], "Geometry.b must be > 0"),
    (["-o", "a.png", "--triad", "0"], "--triad: must be > 0"),
    (["-o", "a.png", "--bodies", "wpi"], "invalid choice"),
])
def test_cli_bad_arguments_exit_2_with_one_line(argv, match, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert match in err and len(err.strip().splitlines()) == 1, err
    assert not list(tmp_path.iterdir()), "nothing should be written on bad arguments"


# ---- the committed picture ----------------------------------------------------------------
DOCS = __import__("pathlib").Path(__file__).resolve().parents[1] / "docs"
ARM_PICTURE_ARGS = ["--qbar", "0.5", "-0.4", "0.12", "--view", "3d", "side"]   # README: docs/arm.png


def test_committed_arm_picture_is_what_the_documented_command_draws(tmp_path):
    """``python -m dvrk_model.draw --qbar 0.5 -0.4 0.12 --view 3d side -o docs/arm.png`` changes nothing."""
    import matplotlib.image as mpimg

    committed = DOCS / "arm.png"
    if not committed.exists():
        pytest.skip("docs/arm.png is not in this checkout")
    fresh = tmp_path / "arm.png"
    assert main(ARM_PICTURE_ARGS + ["-o", str(fresh)]) == 0
    a, b = mpimg.imread(committed), mpimg.imread(fresh)
    assert a.shape == b.shape, f"picture size changed: {a.shape} -> {b.shape}"
    changed = np.mean(np.any(np.abs(a - b) > 0.02, axis=-1))      # fraction of pixels that differ
    assert changed < 1e-4, (f"{changed:.2%} of the pixels differ: docs/arm.png is stale; "
                            "regenerate it with the README command")
