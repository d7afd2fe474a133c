"""Mutated scene files (hypothesis): every reader answers a loaded cloud or a SceneFormatError, nothing else.

Small valid files of every format (pvfx's writers, the tests' SOG encoder, a hand-packed compressed PLY)
get bytes overwritten, inserted or cut; whatever comes out must load (finite, dirty data dropped) or be
refused with an error naming the file, quickly.
"""

from __future__ import annotations

import json
import struct
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pvfx_mcp.errors import SceneFormatError
from pvfx_mcp.scene import load_ply, read_scene, write_scene
from pvfx_mcp.scene.formats import ply as ply_format
from tests.scene import sog_encode


def compressed_ply_bytes(n: int = 300) -> bytes:
    rng = np.random.default_rng(4)
    chunks = (n + 255) // 256
    names = ("min_x", "min_y", "min_z", "max_x", "max_y", "max_z", "min_scale_x", "min_scale_y", "min_scale_z",
             "max_scale_x", "max_scale_y", "max_scale_z")
    head = ["ply", "format binary_little_endian 1.0", f"element chunk {chunks}"] + [f"property float {k}" for k in names]
    head += [f"element vertex {n}"] + [f"property uint {k}" for k in
                                       ("packed_position", "packed_rotation", "packed_scale", "packed_color")]
    chunk = np.tile(np.array([-1, -1, -1, 1, 1, 1, -6, -6, -6, -3, -3, -3], np.float32), (chunks, 1))
    verts = rng.integers(0, 2**32, (n, 4), dtype=np.uint64).astype("<u4")
    return ("\n".join(head + ["end_header"]) + "\n").encode() + chunk.tobytes() + verts.tobytes()


@pytest.fixture(scope="module")
def bases(scenes_dir, tmp_path_factory):
    d = tmp_path_factory.mktemp("fuzz_bases")
    cloud = load_ply(scenes_dir / "extra/playbot_lod2.ply").subset(np.arange(0, 125_000, 500))  # 250, SH 2
    out = {
        "a.ply": write_scene(cloud, d / "a.ply").read_bytes(),
        "a.splat": write_scene(cloud, d / "a.splat").read_bytes(),
        "v2.spz": write_scene(cloud, d / "v2.spz", version=2).read_bytes(),
        "v3.spz": write_scene(cloud, d / "v3.spz", version=3).read_bytes(),
        "v4.spz": write_scene(cloud, d / "v4.spz", version=4).read_bytes(),
        "v1.sog": sog_encode.write_bundle(sog_encode.encode(cloud, 1), d / "v1.sog").read_bytes(),
        "v2.sog": sog_encode.write_bundle(sog_encode.encode(cloud, 2), d / "v2.sog").read_bytes(),
        "c.compressed.ply": compressed_ply_bytes(),
    }
    ply_format.write(cloud.subset(slice(0, 40)), d / "t.ply", text=True)
    out["t.ply"] = (d / "t.ply").read_bytes()
    for name, data in out.items():  # every base loads as it is
        (d / name).write_bytes(data)
        assert read_scene(d / name).cloud.n > 0, name
    return out


def check(path):
    t0 = time.perf_counter()
    try:
        loaded = read_scene(path)
    except SceneFormatError as exc:
        assert str(path) in str(exc) or repr(str(path)) in str(exc), str(exc)
    else:
        c = loaded.cloud
        assert c.n > 0 and np.isfinite(c.means).all() and np.isfinite(c.opacities).all()
        assert np.isfinite(c.scales).all() and np.isfinite(c.quats).all() and np.isfinite(c.sh).all()
    assert time.perf_counter() - t0 < 10


mutation = st.tuples(st.sampled_from(["set", "insert", "cut"]), st.floats(0, 1), st.binary(min_size=1, max_size=8))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(name=st.sampled_from(["a.ply", "t.ply", "a.splat", "v2.spz", "v3.spz", "v4.spz", "v1.sog", "v2.sog",
                             "c.compressed.ply"]),
       mutations=st.lists(mutation, min_size=1, max_size=4), head_bias=st.booleans())
def test_mutated_files_load_or_are_refused_clearly(bases, tmp_path, name, mutations, head_bias):
    data = bytearray(bases[name])
    for kind, where, blob in mutations:
        # Headers are where lies hurt most: half the examples aim at the first 600 bytes.
        at = int(where * (min(len(data), 600) if head_bias else len(data)))
        if kind == "set":
            data[at:at + len(blob)] = blob
        elif kind == "insert":
            data[at:at] = blob
        else:
            del data[at:]
            if not data:
                data = bytearray(b"\0")
    path = tmp_path / name
    path.write_bytes(bytes(data))
    check(path)


json_values = st.one_of(st.none(), st.booleans(), st.integers(-2**63, 2**63), st.floats(allow_nan=True),
                        st.text(max_size=20), st.lists(st.floats(allow_nan=True), max_size=300),
                        st.lists(st.text(max_size=10), max_size=3))


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(key=st.sampled_from(["count", "version", "means", "means.mins", "means.maxs", "means.files", "scales.codebook",
                            "sh0.codebook", "quats.files", "shN", "shN.count", "shN.bands", "shN.codebook",
                            "means.shape"]),
       value=json_values)
def test_unbundled_meta_json_with_wrong_values(bases, scenes_dir, tmp_path, key, value):
    import io
    import zipfile

    files = {n: zipfile.ZipFile(io.BytesIO(bases["v2.sog"])).read(n)
             for n in zipfile.ZipFile(io.BytesIO(bases["v2.sog"])).namelist()}
    meta = json.loads(files["meta.json"])
    target = meta
    parts = key.split(".")
    for part in parts[:-1]:
        target = target.setdefault(part, {}) if isinstance(target.get(part), dict) else target
    target[parts[-1]] = value
    files["meta.json"] = json.dumps(meta).encode()
    check(sog_encode.write_folder(files, tmp_path / "sog"))


def test_a_struct_level_lie_in_each_binary_header(bases, tmp_path):
    """Counts set to 0, 1, the cap + 1 and 2^32 - 1 in spz headers; every answer is clear."""
    import gzip

    raw = bytearray(gzip.decompress(bases["v3.spz"]))
    for count in (0, 1, 10_000_001, 2**32 - 1):
        raw[8:12] = struct.pack("<I", count)
        path = tmp_path / f"count_{count}.spz"
        path.write_bytes(gzip.compress(bytes(raw)))
        check(path)
    v4 = bytearray(bases["v4.spz"])
    for count in (0, 1, 10_000_001, 2**32 - 1):
        v4[8:12] = struct.pack("<I", count)
        path = tmp_path / f"v4_count_{count}.spz"
        path.write_bytes(bytes(v4))
        check(path)
