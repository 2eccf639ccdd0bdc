"""The gonio-BRDF model folder (engine/rigs/gonio_brdf/model_io.py): round trip, broken folders."""

from __future__ import annotations

import json

import numpy as np
import pytest
from svbrdf_fixtures import glossy, lambertian, plane_model, split_weights

from engine.errors import BadInput
from engine.rigs.gonio_brdf.model_io import (
    COLOUR_SPACE,
    read_svbrdf_model,
    read_weight_exr,
    write_svbrdf_model,
)


def five_cluster_model():
    # five clusters: two weight EXRs (4 + 1 channels), uneven weights
    clusters = [lambertian([0.1 * k, 0.2, 0.3]) for k in range(1, 5)] + [glossy([0.2] * 3, 0.3, 20)]
    rng = np.random.default_rng(3)
    w = rng.uniform(0, 1, size=(6, 10, 5)).astype(np.float32)
    m = plane_model(clusters, w)
    m.mask[0, 0] = False
    return m


def test_round_trip_keeps_everything(tmp_path):
    model = five_cluster_model()
    root = write_svbrdf_model(tmp_path / "model", model, None, {"texels_fitted": 59})
    back = read_svbrdf_model(root)
    assert [c.to_table() for c in back.clusters] == [c.to_table() for c in model.clusters]
    np.testing.assert_array_equal(back.vertices, model.vertices)
    np.testing.assert_array_equal(back.faces, model.faces)
    np.testing.assert_array_equal(back.uv, model.uv)
    np.testing.assert_array_equal(back.weights, model.weights)
    np.testing.assert_array_equal(back.mask, model.mask)
    index = json.loads((root / "model.json").read_text())
    res = index["results"]
    assert index["kind"] == "gonio_brdf" and res["colour_space"] == COLOUR_SPACE
    assert res["atlas_px"] == [10, 6] and res["texels_fitted"] == 59
    assert res["weight_files"] == ["weights_0.exr", "weights_1.exr"]
    assert index["files"] == ["atlas_mesh.obj", "weights_0.exr", "weights_1.exr"]
    # the EXRs: clusters 0-3, then cluster 4 and three zero channels; row 0 = atlas row 0
    np.testing.assert_array_equal(read_weight_exr(root / "weights_0.exr"), model.weights[..., :4])
    w1 = read_weight_exr(root / "weights_1.exr")
    np.testing.assert_array_equal(w1[..., 0], model.weights[..., 4])
    assert not w1[..., 1:].any()
    # the OBJ: v, vt, f v/vt (1-based)
    obj = (root / "atlas_mesh.obj").read_text().splitlines()
    assert sum(ln.startswith("v ") for ln in obj) == 4
    assert sum(ln.startswith("vt ") for ln in obj) == 4
    assert "f 1/1 2/2 3/3" in obj and "f 1/1 3/3 4/4" in obj
    assert not list(root.glob(".*.tmp"))  # atomic writes leave no temporaries


def test_writer_rejects_a_bad_model(tmp_path):
    model = five_cluster_model()
    model.weights = model.weights[..., :3]
    with pytest.raises(BadInput, match=r"weights: shape .*K = 5 clusters"):
        write_svbrdf_model(tmp_path / "m", model, None, {})
    model = five_cluster_model()
    model.uv = model.uv + 0.5
    with pytest.raises(BadInput, match=r"uv: values .* outside \[0, 1\]"):
        write_svbrdf_model(tmp_path / "m", model, None, {})


@pytest.fixture
def folder(tmp_path):
    return write_svbrdf_model(
        tmp_path / "model",
        plane_model([lambertian([0.5] * 3), glossy([0.1] * 3, 0.2, 30)], split_weights(8)),
        None,
        {},
    )


def edit_index(root, fn):
    p = root / "model.json"
    index = json.loads(p.read_text())
    fn(index)
    p.write_text(json.dumps(index))


def test_missing_folder(tmp_path):
    with pytest.raises(BadInput, match=r"model.json: missing"):
        read_svbrdf_model(tmp_path / "nothing")


def test_wrong_kind(folder):
    edit_index(folder, lambda i: i.update(kind="light_source"))
    with pytest.raises(BadInput, match=r"model.json: kind = 'light_source': expected 'gonio_brdf'"):
        read_svbrdf_model(folder)


def test_bad_cluster_table_names_the_key(folder):
    edit_index(folder, lambda i: i["results"]["clusters"][1].update(kd=[0.1, 0.2]))
    with pytest.raises(BadInput, match=r"model.json: results.clusters\[1\].kd: \[0.1, 0.2\]"):
        read_svbrdf_model(folder)


def test_missing_weight_file(folder):
    (folder / "weights_0.exr").unlink()
    with pytest.raises(BadInput, match=r"results: file 'weights_0.exr' does not exist"):
        read_svbrdf_model(folder)


def test_missing_results_key_and_colour_space(folder):
    def drop(i):
        del i["results"]["mesh_file"]
        i["results"]["colour_space"] = "sRGB"

    edit_index(folder, drop)
    with pytest.raises(BadInput) as exc:
        read_svbrdf_model(folder)
    msgs = exc.value.problems
    assert any("results.mesh_file: missing" in m for m in msgs)
    assert any("results.colour_space = 'sRGB'" in m for m in msgs)


def test_cluster_count_must_match_the_weights(folder):
    edit_index(folder, lambda i: i["results"]["clusters"].pop())
    with pytest.raises(BadInput, match=r"arrays.npz: arrays.weights: shape \(8, 8, 2\).*K = 1"):
        read_svbrdf_model(folder)


def test_tampered_array_is_caught(folder):
    import io
    import zipfile

    # rewrite arrays.npz with faces that index past the vertices, shapes unchanged
    with np.load(folder / "arrays.npz") as npz:
        arrays = {k: npz[k] for k in npz.files}
    arrays["atlas_faces"] = arrays["atlas_faces"] + 10
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    (folder / "arrays.npz").write_bytes(buf.getvalue())
    assert zipfile.is_zipfile(folder / "arrays.npz")
    with pytest.raises(BadInput, match=r"arrays.atlas_faces: indices 10..13 outside 0..3"):
        read_svbrdf_model(folder)
