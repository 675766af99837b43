"""Zero, frozen and far samples: injected into a synthetic capture and a real OpenSim trial, then found."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from mocap.io import load, save
from mocap.markers import Trajectories
from mocap.sample_validity import detect_invalid_samples, mask_invalid_samples
from mocap.synth import ArtifactSpec, CaptureSpec, MotionSpec, SubjectSpec, synthesize

DATA = Path(__file__).parent / "data"
REAL = DATA / "real"


def _inject(t: Trajectories, rng: np.random.Generator) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Positions with zeros (a whole marker and short bursts), frozen holds and far samples; and the truth."""
    p = np.array(t.positions)
    F, M = p.shape[:2]
    truth = {r: np.zeros((F, M), dtype=bool) for r in ("zero", "frozen", "far")}
    present = ~np.isnan(p).any(axis=-1)
    cols = rng.permutation(M)
    p[:, cols[0]] = 0.0  # an exporter's "absent" for the whole trial
    truth["zero"][:, cols[0]] = present[:, cols[0]] | True
    for m in cols[1:4]:  # bursts of zeros
        s = int(rng.integers(0, F - 12))
        p[s:s + 10, m] = 0.0
        truth["zero"][s:s + 10, m] = True
    for m in cols[4:7]:  # a tracker holding the last value for a quarter of the trial
        s = int(rng.integers(0, F - F // 4 - 1))
        hold = slice(s + 1, s + 1 + F // 4)
        if not present[s, m]:
            continue
        p[hold, m] = p[s, m]
        truth["frozen"][hold, m] = True
    for m in cols[7:10]:  # ghosts: 1-2 m away for a few frames
        fr = rng.choice(F, size=5, replace=False)
        direction = rng.normal(size=(5, 3))
        direction /= np.linalg.norm(direction, axis=1, keepdims=True)
        ok = present[fr, m]
        p[fr[ok], m] += direction[ok] * rng.uniform(1.0, 2.0, size=(int(ok.sum()), 1))
        truth["far"][fr[ok], m] = True
    truth["zero"] &= True
    return p, truth


def _scores(found: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    tp = int((found & truth).sum())
    return tp / max(1, int(found.sum())), tp / max(1, int(truth.sum()))


def _check(t: Trajectories, seed: int) -> None:
    rng = np.random.default_rng(seed)
    p, truth = _inject(t, rng)
    v = detect_invalid_samples(p, names=t.names, rate=t.rate)
    every = truth["zero"] | truth["frozen"] | truth["far"]
    precision, recall = _scores(v.mask, every)
    assert precision >= 0.99 and recall >= 0.99, (precision, recall)
    for reason in ("zero", "frozen", "far"):
        pr, rc = _scores(v.reasons[reason], truth[reason])
        assert pr >= 0.95 and rc >= 0.95, (reason, pr, rc)
    # the per-marker report counts what was injected, by reason
    for m, name in enumerate(t.names):
        assert v.report[name]["zero"] == int((v.reasons["zero"][:, m]).sum())
        assert v.report[name]["invalid"] == int(v.mask[:, m].sum())


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_injected_into_a_synthetic_walk(seed):
    t, _ = synthesize(CaptureSpec(MotionSpec("walk", 3.0, 100.0), SubjectSpec(), ArtifactSpec(noise_mm=0.5)),
                      rng=seed)
    assert not detect_invalid_samples(t.positions, names=t.names, rate=t.rate).mask.any()  # clean: nothing
    _check(t, seed)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_injected_into_opensim_subject01(seed):
    t = load(DATA / "opensim/subject01_walk1.trc")
    _check(t, seed)


@pytest.mark.parametrize("path", sorted((REAL / "c3d").glob("*.c3d")) + sorted((REAL / "trc").glob("*.trc"))
                         + [DATA / "opensim/subject01_static.trc", DATA / "opensim/subject01_walk1.trc"],
                         ids=lambda p: p.name)
@pytest.mark.filterwarnings("ignore::mocap.errors.FormatWarning")  # a TRC whose times overrule its DataRate
@pytest.mark.filterwarnings("ignore::mocap.errors.FrameWarning")  # walking5's Z-up data in Y-up TRCs
def test_clean_real_files_have_no_false_positives(path):
    t = load(path)
    v = detect_invalid_samples(t.positions, names=t.names, rate=t.rate)
    assert not v.reasons["frozen"].any() and not v.reasons["far"].any()
    if not v.reasons["zero"].any():
        return
    # Vicon_analysis writes its gaps as exact zeros (every one in runs that start and end a gap)
    assert path.name == "c3dorg_sample23_Vicon_analysis.c3d"


def test_a_still_subject_is_not_frozen():
    t = load(DATA / "opensim/subject01_static.trc")
    still = np.repeat(t.positions[:1], 50, axis=0)  # perfectly still: every marker repeats
    assert not detect_invalid_samples(still).mask.any()


def test_mask_sets_nan_and_keeps_the_report():
    t = load(DATA / "opensim/subject01_walk1.trc")
    p = np.array(t.positions)
    p[:, 3] = 0.0
    z = Trajectories(t.names, p, t.rate)
    masked, v = mask_invalid_samples(z)
    assert masked.missing[:, 3].all() and masked.missing.sum() == t.missing.sum() + t.n_frames - t.missing[:, 3].sum()
    assert masked.meta["sample_validity"][t.names[3]]["zero"] == t.n_frames
    assert list(v.flagged()) == [t.names[3]]
    assert v.describe() == f"{t.n_frames} samples are not data: {t.names[3]} ({t.n_frames} zero)"


# --- the fit with injected samples: `retarget fit` masks them, its RMS stays that of the clean file ---
@pytest.fixture(scope="module")
def subject01(tmp_path_factory) -> Path:
    """subject01 calibrated on its static trial with the gait2354 markers, as the CLI does it."""
    from retarget.cli import main

    subject = tmp_path_factory.mktemp("subject01") / "s01.json"
    assert main(["calibrate", str(DATA / "opensim/subject01_static.trc"), "--markerset", "gait2354",
                 "-o", str(subject), "--quiet"]) == 0
    return subject


def _fit_rms(capture: Path, subject: Path, out: Path) -> float:
    from retarget.cli import main

    assert main(["fit", str(capture), "--subject", str(subject), "-o", str(out.with_suffix(".bvh")),
                 "--report", str(out.with_suffix(".json")), "--quiet"]) == 0
    return json.loads(out.with_suffix(".json").read_text())["summary"]["marker_rms_mm_mean"]


@pytest.mark.slow
def test_fit_of_subject01_with_injected_samples_keeps_the_clean_rms(tmp_path, capsys, subject01):
    """OpenSim's subject01 walk, calibrated on its static trial; zeros (a whole marker and bursts),
    frozen holds and far samples injected: the CLI masks them (and names them on stderr), and the fit's
    mean marker RMS stays within 0.5 mm of the clean file's (measured 0.35-0.41 mm lower, seeds 0-2:
    the masked samples are not counted)."""
    subject = subject01
    walk = DATA / "opensim/subject01_walk1.trc"
    clean = _fit_rms(walk, subject, tmp_path / "clean")
    t = load(walk)
    p, truth = _inject(t, np.random.default_rng(0))
    injected = tmp_path / "injected.trc"
    save(Trajectories(t.names, p, t.rate), injected)
    capsys.readouterr()
    rms = _fit_rms(injected, subject, tmp_path / "injected")
    err = capsys.readouterr().err
    whole = t.names[int(np.flatnonzero(truth["zero"].all(axis=0))[0])]
    assert f"{whole} ({t.n_frames} zero)" in err and "treated as missing" in err
    assert abs(rms - clean) <= 0.5, (rms, clean)


@pytest.mark.slow
def test_fit_of_a_synthetic_walk_with_injected_samples_keeps_the_clean_rms(tmp_path):
    t, truth = synthesize(CaptureSpec(MotionSpec("walk", 3.0, 100.0), SubjectSpec(), ArtifactSpec(noise_mm=1.0)),
                          rng=4)
    subject = tmp_path / "subject.json"
    subject.write_text(truth.subject_json)  # the true subject, as `retarget synth --subject-out` writes it
    save(t, tmp_path / "clean.c3d")
    p, _ = _inject(t, np.random.default_rng(4))
    save(Trajectories(t.names, p, t.rate), tmp_path / "injected.c3d")
    clean = _fit_rms(tmp_path / "clean.c3d", subject, tmp_path / "clean")
    rms = _fit_rms(tmp_path / "injected.c3d", subject, tmp_path / "injected")
    assert abs(rms - clean) <= 0.5, (rms, clean)


def test_a_noise_free_walk_has_nothing_frozen(tmp_path):
    """A noise-free capture's planted toe repeats its value exactly (all the more once the file
    quantises it) while the heel rises and the ankle moves: it rests with its forefoot neighbour, it is
    not a tracker holding a stale value (the old test on the neighbours' excursion flagged half of
    each toe's samples here)."""
    t, _ = synthesize(CaptureSpec(MotionSpec("walk", 4.0, 120.0), SubjectSpec(), ArtifactSpec()), rng=1)
    save(t, tmp_path / "walk.c3d")
    back = load(tmp_path / "walk.c3d")
    v = detect_invalid_samples(back.positions, names=back.names, rate=back.rate)
    assert not v.mask.any(), v.describe()


@pytest.mark.slow
def test_markerset_with_subject_keeps_the_calibrated_offsets(tmp_path, capsys, subject01):
    """`fit --subject S --markerset gait2354` (as `fit --help` shows it): the named set states the
    template's offsets; laid over the calibrated subject they undid the calibration (subject01's walk
    at 26.7 mm mean marker RMS instead of 9.9 mm). The subject's offsets are kept and it is said."""
    from retarget.cli import main

    subject = subject01
    walk = DATA / "opensim/subject01_walk1.trc"
    alone = _fit_rms(walk, subject, tmp_path / "alone")
    assert main(["fit", str(walk), "--subject", str(subject), "--markerset", "gait2354", "-o",
                 str(tmp_path / "with.bvh"), "--report", str(tmp_path / "with.json")]) == 0
    assert "the calibrated offsets of 49 marker(s) are kept" in capsys.readouterr().out
    rms = json.loads((tmp_path / "with.json").read_text())["summary"]["marker_rms_mm_mean"]
    assert abs(rms - alone) < 1e-3 and rms < 15.0, (rms, alone)


def test_spikes_equal_the_median_of_every_window():
    """The spike test takes medians only where the neighbours' bounding box allows a spike; on a
    walk with far samples, gaps and a marker missing around them it finds exactly what the median of
    every window finds (written out sample by sample here)."""
    from mocap.sample_validity import _spikes

    rng = np.random.default_rng(7)
    F, M, half, far_min = 300, 6, 3, 0.5
    p = np.cumsum(rng.normal(scale=0.01, size=(F, M, 3)), axis=0)
    valid = rng.random((F, M)) > 0.1
    for f, m in zip(rng.integers(0, F, 25), rng.integers(0, M, 25), strict=True):
        p[f, m] += rng.normal(size=3) * rng.choice([0.3, 0.6, 2.0])  # below, near and far over far_min
    p[100:104, 2] += 5.0  # a run of far samples: each has far neighbours
    valid[50:60, 4] = False
    valid[52, 4] = True  # a lone sample among gaps: fewer than two neighbours
    want = np.zeros((F, M), dtype=bool)
    for f in range(F):
        for m in range(M):
            nb = [k for k in range(max(0, f - half), min(F, f + half + 1)) if k != f and valid[k, m]]
            if valid[f, m] and len(nb) >= 2:
                want[f, m] = np.linalg.norm(p[f, m] - np.median(p[nb, m], axis=0)) > far_min
    assert want.sum() >= 10
    assert np.array_equal(_spikes(p, valid, far_min=far_min, half=half), want)
