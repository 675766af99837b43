"""``retarget keys``: outputs by extension, the report, errors with exit code 2."""

import json

import numpy as np
import pytest
from support.keyframe_motions import bvh_files, load_bvh

from retarget.cli import keys as keys_cmd
from retarget.cli import main

BVH = next(p for p in bvh_files() if "mocapbank" in p.name)  # a real file copied into tests/data


def test_command_module_interface():
    assert keys_cmd.NAME == "keys" and keys_cmd.HELP and "examples:" in keys_cmd.DESCRIPTION
    assert callable(keys_cmd.add_arguments) and callable(keys_cmd.run)


@pytest.mark.parametrize("ext", [".glb", ".gltf", ".json"])
def test_outputs_and_report(tmp_path, ext, capsys):
    out = tmp_path / f"keys{ext}"
    rep = tmp_path / "r.json"
    code = main(["keys", str(BVH), "--tolerance-mm", "10", "--method", "greedy", "--interp", "cubic",
                 "-o", str(out), "--report", str(rep)])
    assert code == 0
    report = json.loads(rep.read_text())
    for key in ("frames", "keys", "ratio", "max_error_mm", "mean_error_mm", "seconds"):
        assert key in report
    assert report["max_error_mm"] <= 10.0 + 1e-6 and report["keys"] < report["frames"]
    assert out.exists() and out.stat().st_size > 0
    printed = capsys.readouterr().out
    assert "Y up" in printed or "Z up" in printed  # every export says its axes
    assert not list(tmp_path.glob(".tmp-*"))


def test_bvh_output_is_the_reconstruction_at_the_original_rate(tmp_path):
    from mocap.io import load
    from retarget.keyframes import extract_keyframes

    out = tmp_path / "from_keys.bvh"
    assert main(["keys", str(BVH), "--tolerance-mm", "8", "--method", "greedy", "--interp", "slerp",
                 "-o", str(out), "--baseline", "--report", str(tmp_path / "r.json")]) == 0
    original = load_bvh(BVH)
    back = load(out)
    assert back.n_frames == original.n_frames and back.rate == pytest.approx(original.rate, rel=1e-4)
    # the file holds the reconstruction: within the tolerance of the capture (plus BVH's text rounding)
    err = np.linalg.norm(back.joint_positions() - original.joint_positions(), axis=-1)
    assert err.max() <= 0.008 + 1e-4
    r = extract_keyframes(original, 0.008, method="greedy", interpolation="slerp")
    np.testing.assert_allclose(back.joint_positions(), r.keys.to_motion().joint_positions(), atol=1e-4)
    report = json.loads((tmp_path / "r.json").read_text())
    assert report["uniform_keys"] >= report["keys"]


def test_bad_input_exits_2(tmp_path, capsys):
    assert main(["keys", str(tmp_path / "missing.bvh"), "-o", str(tmp_path / "x.glb")]) == 2
    assert "missing.bvh" in capsys.readouterr().err
    assert main(["keys", str(BVH), "-o", str(tmp_path / "x.fbx")]) == 2
    assert "unknown output extension '.fbx'" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_info:  # refused when parsed (argparse exits 2)
        main(["keys", str(BVH), "--tolerance-mm", "0", "-o", str(tmp_path / "x.glb")])
    assert exit_info.value.code == 2 and "--tolerance-mm" in capsys.readouterr().err


def test_default_spline_glb_is_written_as_found_and_cubic_keys_with_the_readers_flag(tmp_path, capsys):
    """The default ``--interp spline`` keys need no key added for Blender; ``--gltf-curves keys`` keeps
    fitted cubic keys as they are (three.js only), ``readers`` adds keys until Blender plays their curve."""
    def written_key_frames(path):  # the GLB's JSON chunk: 12-byte header, chunk length and type, JSON
        data = path.read_bytes()
        n = int.from_bytes(data[12:16], "little")
        return json.loads(data[20:20 + n])["asset"]["extras"]["written_key_frames"]

    rep = tmp_path / "r.json"
    out = tmp_path / "spline.glb"
    assert main(["keys", str(BVH), "-o", str(out), "--report", str(rep), "--no-mesh"]) == 0
    report = json.loads(rep.read_text())
    assert report["interpolation"] == "spline" and report["max_error_mm"] <= 10.0 + 1e-6
    written = {}
    for curves in ("readers", "keys"):
        path = tmp_path / f"cubic_{curves}.glb"
        assert main(["keys", str(BVH), "--interp", "cubic", "--gltf-curves", curves, "-o", str(path),
                     "--no-mesh"]) == 0
        written[curves] = written_key_frames(path)
    assert written_key_frames(out) == report["keys"]
    assert written["keys"] < written["readers"]
