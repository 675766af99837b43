"""The public C3D and TRC corpora: every file a peer reader reads is read, with the peer's counts.

Slow, and reads ``../shared/data/corpus`` relative to the repository root (fixture ``shared_data``) (the corpora are 200 MB,
not copied here); skipped with that reason when the folder is absent. ``peers.json`` gives what
py-c3d 0.6 / ezc3d 1.7.2 (C3D) and OpenSim 4.6 (TRC) report per file.

Where this reader's frame or point count differs from every peer's, the test demands independent
evidence that the peer is the one that is wrong: the peer's (frames, points) layout must not fit the
bytes of the data section while ours does, ending in the file's last 512-byte block, or py-c3d's own
``read_frames`` must yield our count (py-c3d's ``frame_count`` trusts ``POINT:FRAMES`` blindly).
"""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path

import numpy as np
import pytest

from mocap.errors import FormatError, MocapWarning
from mocap.io import c3d, trc

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def corpus(shared_data) -> Path:
    if not (shared_data / "corpus" / "c3d" / "peers.json").exists():
        pytest.skip("the shared data folder has no corpus/ (C3D.org and OpenSim samples)")
    return shared_data / "corpus"


def _peers(corpus: Path, kind: str) -> list[dict]:
    return json.loads((corpus / kind / "peers.json").read_text())["files"]


def _read_quietly(module, path: Path, **options):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        t = module.read(path, **options)
    # the project's own warnings (a file's disagreements, a frame guess) are expected; nothing else may leak
    assert all(isinstance(w.message, MocapWarning) for w in caught), [str(w.message) for w in caught]
    return t, [str(w.message) for w in caught]


def _pyc3d_frames_yielded(path: Path) -> int | None:
    import c3d as pyc3d

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            with path.open("rb") as fh:
                return sum(1 for _ in pyc3d.Reader(fh).read_frames())
        except Exception:  # noqa: BLE001 - a peer that fails is no evidence either way
            return None


def _peer_layout_fits(path: Path, t, frames: int, points: int) -> bool:
    """Whether ``frames`` frames of ``points`` points (and our analog words) fit the data section."""
    size = path.stat().st_size
    lay, h = t.meta["layout"], t.meta["header"]
    word = 4 if t.meta["storage"] == "float" else 2
    start = (h["data_block"] - 1) * 512
    return start + frames * (4 * points + lay["analog_words"]) * word <= size


def _ends_in_last_block(path: Path, t) -> bool:
    size = path.stat().st_size
    lay, h = t.meta["layout"], t.meta["header"]
    word = 4 if t.meta["storage"] == "float" else 2
    end = (h["data_block"] - 1) * 512 + lay["frames"] * (4 * lay["points"] + lay["analog_words"]) * word
    return end <= size and math.ceil(end / 512) == math.ceil(size / 512)


def test_c3d_corpus_reads_every_file_a_peer_reads(corpus):
    read, same_as_peer, refused, differs = 0, 0, [], []
    for entry in _peers(corpus, "c3d"):
        path = corpus / "c3d" / entry["file"]
        want = [(v["frames"], v["points"]) for k, v in entry.items() if k != "file" and "frames" in v]
        try:
            t, _ = _read_quietly(c3d, path, analog=False)
        except FormatError as exc:
            assert str(exc).startswith(path.name + ", ") and exc.place, str(exc)
            refused.append(entry["file"])
            assert not want, f"{entry['file']}: a peer reads it ({want}) but we refuse: {exc}"
            continue
        read += 1
        n_out = 0 if t.model_outputs is None else len(t.model_outputs.names)
        got = (t.n_frames, t.n_markers + n_out)
        assert t.meta["layout"]["points"] == got[1]
        if got in want:
            same_as_peer += 1
            continue
        differs.append(entry["file"])
        if not want:  # no peer reads it: our layout must be the one the bytes hold exactly
            assert _ends_in_last_block(path, t), entry["file"]
            continue
        yielded = _pyc3d_frames_yielded(path)
        evidence = (yielded == got[0] and any(p == got[1] for _, p in want)) or (
            _ends_in_last_block(path, t) and not any(_peer_layout_fits(path, t, f, p) and (f, p) != got
                                                     and f in _stated_frames(t) for f, p in want))
        assert evidence, f"{entry['file']}: read {got}, peers {want}, py-c3d yields {yielded} frames"
    print(f"\nC3D corpus: {read} of 87 read ({same_as_peer} with a peer's counts, others {differs}); "
          f"refused: {refused}")
    assert read >= 83 and len(refused) == 87 - read
    assert same_as_peer >= 80


def _stated_frames(t) -> set[int]:
    """Frame counts the header or a parameter states (from the reader's own warning, or its count)."""
    h = t.meta["header"]
    return {h["last_frame"] - h["first_frame"] + 1, t.n_frames}


def test_trc_corpus_reads_all_28_with_opensims_rows(corpus):
    read, warned = 0, 0
    for entry in _peers(corpus, "trc"):
        path = corpus / "trc" / entry["file"]
        t, notes = _read_quietly(trc, path)
        read += 1
        warned += bool(notes)
        peer = entry["opensim"]
        if "frames" in peer:
            assert (t.n_frames, t.n_markers) == (peer["frames"], peer["markers"]), entry["file"]
        else:  # OpenSim refuses it: the rows must still be every non-blank data line
            lines = [ln for ln in path.read_text(errors="replace").splitlines()[5:] if ln.strip()]
            assert t.n_frames == len(lines), entry["file"]
    assert read == 28
    print(f"\nTRC corpus: {read} of 28 read, {warned} with warnings")


def test_sample_validity_over_the_corpora_flags_almost_nothing(corpus):
    """Frozen and far samples are rare in published files: under 0.1 % of the present samples in all."""
    from mocap.sample_validity import detect_invalid_samples

    present = flagged = constant_hits = 0
    for kind, module, options in (("c3d", c3d, {"analog": False}), ("trc", trc, {})):
        for entry in _peers(corpus, kind):
            try:
                t, _ = _read_quietly(module, corpus / kind / entry["file"], **options)
            except FormatError:
                continue
            v = detect_invalid_samples(t.positions, names=t.names, rate=t.rate)
            present += int((~t.missing).sum())
            hit = v.reasons["frozen"] | v.reasons["far"]
            # a marker that holds one value in every frame of a moving trial is no live marker: a true hit
            p = t.positions
            constant = np.array([np.unique(p[~t.missing[:, m], m], axis=0).shape[0] == 1 for m in range(t.n_markers)],
                                dtype=bool)
            constant_hits += int(hit[:, constant].sum())
            flagged += int(hit[:, ~constant].sum())
    print(f"\nsample validity over the corpora: {flagged} frozen/far of {present} present samples, "
          f"besides {constant_hits} on markers constant over the whole trial")
    assert flagged < 1e-3 * present
