"""CLI and output folder: files, BOP entry, override, byte-identical reruns, atomicity on failure."""

import json

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from dynopets.cad.mesh import TexturedMesh, load_mesh, write_obj
from dynopets.cli import app
from tests.cad_shapes import BUILDERS, random_T

runner = CliRunner()
FILES = ["model.obj", "model.mtl", "model_texture.png", "model_nocs.obj", "model_nocs.mtl", "models_info.json",
         "bbox.json", "T_s2o.txt", "cad.json", "before_after.png"]


def _scan(tmp_path, name="mug", scale=1000.0):
    """A textured scan (mm) of a hand-built object at a random pose; returns (path, T_s2o)."""
    rng = np.random.default_rng(5)
    m = BUILDERS[name]()
    T = random_T(rng)
    uvs = rng.uniform(0.05, 0.95, size=(len(m.triangles), 3, 2))
    tex = rng.integers(0, 256, size=(32, 32, 3), dtype=np.uint8)
    raw = TexturedMesh(m.transformed(np.linalg.inv(T)).vertices * scale, m.triangles, uvs, tex, source=name)
    d = tmp_path / "in"
    d.mkdir(exist_ok=True)
    write_obj(raw, d / f"{name}.obj", name)
    return d / f"{name}.obj", T


def _params(tmp_path, overrides=None):
    base = yaml.safe_load(open("params.yaml"))
    base["cad"]["n_samples"] = 6000
    if overrides:
        base["cad"]["overrides"] = overrides
    f = tmp_path / "params.yaml"
    f.write_text(yaml.safe_dump(base))
    return f


def test_canonicalize_writes_everything_and_is_reproducible(tmp_path):
    scan, T = _scan(tmp_path)
    pf = _params(tmp_path)
    args = ["cad", "canonicalize", str(scan), "-c", "mug", "--id", "7", "--params", str(pf)]
    r = runner.invoke(app, args + ["-o", str(tmp_path / "a")])
    assert r.exit_code == 0, r.output
    a = tmp_path / "a"
    for f in FILES + ["cad.rrd"]:
        assert (a / f).exists(), f
    mi = json.loads((a / "models_info.json").read_text())["7"]
    doc = json.loads((a / "cad.json").read_text())
    assert doc["units"] == "mm" and doc["name"] == "mug"
    T_s2o = np.loadtxt(a / "T_s2o.txt")
    np.testing.assert_allclose(T_s2o, doc["T_s2o"], atol=1e-9)
    np.testing.assert_allclose(T_s2o[:3, :3], T[:3, :3], atol=0.02)  # the mug frame is fully determined
    assert mi["size_y"] == pytest.approx(90.0, abs=0.1) and "symmetries_continuous" not in mi
    # the canonical model is the scan mapped by T_s2o (metres), texture unchanged
    raw, can = load_mesh(scan), load_mesh(a / "model.obj")
    np.testing.assert_allclose(can.vertices, (raw.vertices / 1000) @ T_s2o[:3, :3].T + T_s2o[:3, 3], atol=2e-7)
    Vr = raw.vertices[raw.triangles]
    nondegen = np.linalg.norm(np.cross(Vr[:, 1] - Vr[:, 0], Vr[:, 2] - Vr[:, 0]), axis=1) > 1e-9  # pole triangles
    np.testing.assert_allclose(can.triangle_uvs, raw.triangle_uvs[nondegen], atol=1e-7)
    nocs = load_mesh(a / "model_nocs.obj")
    assert np.linalg.norm(np.ptp(nocs.vertices, axis=0)) == pytest.approx(1.0, abs=1e-5)
    # same input + params = byte-identical files
    r = runner.invoke(app, args + ["-o", str(tmp_path / "b"), "--no-rrd"])
    assert r.exit_code == 0, r.output
    for f in FILES:
        assert (a / f).read_bytes() == (tmp_path / "b" / f).read_bytes(), f
    r = runner.invoke(app, ["cad", "info", str(a)])
    assert r.exit_code == 0 and "diameter" in r.output


def test_override_wins_and_is_recorded(tmp_path):
    scan, _ = _scan(tmp_path, "box", 1.0)
    pf0, out0 = _params(tmp_path), tmp_path / "auto"
    assert runner.invoke(app, ["cad", "canonicalize", str(scan), "-c", "box", "-o", str(out0), "--no-rrd",
                               "--params", str(pf0)]).exit_code == 0
    pf = _params(tmp_path, {"box": {"axis_angle_deg": [0, 0, 1, 90], "note": "lie on the side"}})
    out = tmp_path / "ov"
    r = runner.invoke(app, ["cad", "canonicalize", str(scan), "-c", "box", "-o", str(out), "--no-rrd",
                            "--params", str(pf)])
    assert r.exit_code == 0, r.output
    d0, d1 = (json.loads((o / "cad.json").read_text()) for o in (out0, out))
    Rz = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1.0]])
    np.testing.assert_allclose(np.asarray(d1["T_s2o"])[:3, :3], Rz @ np.asarray(d0["T_s2o"])[:3, :3], atol=1e-9)
    assert d1["override"]["key"] == "box" and d1["override"]["spec"]["note"] == "lie on the side"
    s0, s1 = d0["bbox"]["size_m"], d1["bbox"]["size_m"]
    assert s1[0] == pytest.approx(s0[1]) and s1[1] == pytest.approx(s0[0])


@pytest.mark.parametrize("bad", ["empty", "nan", "missing_texture", "bad_units"])
def test_bad_input_exits_2_and_writes_nothing(tmp_path, bad):
    f = tmp_path / "scan.obj"
    if bad == "empty":
        f.write_text("")
    elif bad == "nan":
        f.write_text("v 0 0 0\nv 0 nan 0\nv 0 0 1\nf 1 2 3\n")
    elif bad == "missing_texture":
        scan, _ = _scan(tmp_path)
        (scan.parent / "mug_texture.png").unlink()
        f = scan
    else:
        f, _ = _scan(tmp_path)
    extra = ["--units", "m"] if bad == "bad_units" else []  # a mm scan read as metres: 140 m
    out = tmp_path / "out"
    r = runner.invoke(app, ["cad", "canonicalize", str(f), "-c", "mug", "-o", str(out)] + extra)
    assert r.exit_code == 2, r.output
    assert "error" in r.output
    assert not out.exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".out")]


def test_failure_while_writing_leaves_nothing(tmp_path, monkeypatch):
    import dynopets.cad.figures as fig

    def boom(*a, **k):
        raise RuntimeError("disk full")

    monkeypatch.setattr(fig, "before_after_png", boom)
    scan, _ = _scan(tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    (out / "model.obj").write_text("previous result")  # an earlier output of the same command
    from dynopets.cad.canonicalize import canonicalize
    from dynopets.cad.config import CadParams
    from dynopets.cad.outputs import write_outputs

    p = CadParams(n_samples=4000)
    res = canonicalize(load_mesh(scan), "mug", p)
    with pytest.raises(RuntimeError):
        write_outputs(res, out, p)
    assert (out / "model.obj").read_text() == "previous result"  # the previous folder is untouched
    assert sorted(x.name for x in tmp_path.iterdir()) == ["in", "out"]
