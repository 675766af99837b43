"""OpenSim's IK problem solved with CasADi (retarget.opensim): the symbolic forward kinematics and its
derivatives, the setup, the solver on synthetic truth, the outputs, and the real trial against
OpenSim's own result."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from support.opensim_models import all_joints_model, needs_opensim, run_opensim_script

from mocap.errors import FormatError, SpecificationError
from mocap.io import mot
from mocap.osim import (
    apply_couplers,
    body_origins,
    functions,
    marker_positions,
    parse_osim,
    read_osim,
)
from mocap.osim.marker_data import read_marker_data
from retarget.opensim import (
    OpenSimIK,
    SolverOptions,
    fit_opensim,
    fk_function,
    parse_ik_setup,
    piecewise_sx,
    read_ik_setup,
    write_marker_errors,
    write_motion,
)

DATA = Path(__file__).resolve().parent / "data" / "opensim"


@pytest.fixture(scope="module")
def gait():
    return read_osim(DATA / "subject01_simbody.osim")


def _poses(model, n, rng, margin=0.1):
    lo = np.array([max(c.range[0], -2.0) for c in model.coordinates])
    hi = np.array([min(c.range[1], 2.0) for c in model.coordinates])
    return apply_couplers(model, rng.uniform(lo + margin * (hi - lo), hi - margin * (hi - lo), (n, len(lo))))


def test_piecewise_expression_equals_numpy_with_its_derivative():
    f = functions.simm_spline(np.array([-1.0, -0.2, 0.4, 1.1, 2.0]), np.array([0.3, -0.1, 0.5, 0.2, 0.9]))
    x = ca.SX.sym("x")
    F = ca.Function("f", [x], [piecewise_sx(f, x), ca.jacobian(piecewise_sx(f, x), x)])
    for t in np.concatenate([np.linspace(-2.0, 3.0, 41), f.breaks, f.breaks + 1e-9]):
        value, slope = (float(v) for v in F(t))
        assert value == pytest.approx(float(f(np.array([t]))[0]), abs=1e-13)
        assert slope == pytest.approx(float(f.derivative(np.array([t]))[0]), abs=1e-9)


@pytest.mark.parametrize("which", ["gait2354", "all_joints"])
def test_casadi_kinematics_equals_numpy(which, gait):
    model = gait if which == "gait2354" else parse_osim(all_joints_model(np.random.default_rng(2)).encode())
    F = fk_function(model)
    for q in _poses(model, 10, np.random.default_rng(4)):
        markers, origins = F(q)
        np.testing.assert_allclose(np.array(markers).T, marker_positions(model, q), atol=1e-12)
        np.testing.assert_allclose(np.array(origins).T, body_origins(model, q), atol=1e-12)


def test_casadi_jacobian_equals_finite_differences_of_numpy(gait):
    """The knee's spline-driven translations included: CasADi's derivatives of the exact pieces."""
    q = ca.SX.sym("q", len(gait.coordinates))
    J = ca.Function("J", [q], [ca.jacobian(ca.vec(fk_function(gait)(q)[0]), q)])
    h = 1e-6
    for q0 in _poses(gait, 5, np.random.default_rng(8)):
        numeric = np.zeros((3 * len(gait.markers), q0.size))
        for j in range(q0.size):
            dq = np.zeros_like(q0)
            dq[j] = h
            numeric[:, j] = (marker_positions(gait, q0 + dq) - marker_positions(gait, q0 - dq)).reshape(-1) / (2 * h)
        np.testing.assert_allclose(np.array(J(q0)), numeric, atol=1e-7)


def test_setup_is_read_with_its_tasks():
    s = read_ik_setup(DATA / "subject01_Setup_IK.xml")
    assert len(s.marker_weights) == 31 and s.time_range == (0.4, 1.6)
    assert s.constraint_weight == 20 and s.accuracy == 1e-5
    assert s.model_file == (DATA / "subject01_simbody.osim").resolve()
    assert s.marker_file == (DATA / "subject01_walk1.trc").resolve()
    assert next((t.name, t.weight, t.value_type) for t in s.coordinate_tasks) == ("subtalar_angle_r", 1000.0,
                                                                                   "default_value")


def test_old_ik_tool_setup_and_dropped_tasks():
    text = b"""<OpenSimDocument Version="20302"><IKTool name="s"><model_file> m.osim </model_file>
      <IKTaskSet><objects>
        <IKMarkerTask name="A"><apply> true </apply><weight> 2.5 </weight></IKMarkerTask>
        <IKMarkerTask name="B"><apply> false </apply><weight> 1 </weight></IKMarkerTask>
        <IKCoordinateTask name="c"><apply>true</apply><weight>3</weight><value_type>manual_value</value_type>
          <value>0.2</value></IKCoordinateTask>
      </objects></IKTaskSet><marker_file> Unassigned </marker_file><constraint_weight>Inf</constraint_weight>
      <time_range> 0.5 4 </time_range></IKTool></OpenSimDocument>"""
    s = parse_ik_setup(text, source="/tmp/setup.xml")
    assert s.marker_weights == {"A": 2.5} and s.marker_file is None and math.isinf(s.constraint_weight)
    assert s.coordinate_tasks[0].value_type == "manual_value" and s.coordinate_tasks[0].value == 0.2
    assert s.model_file == Path("/tmp/m.osim")
    with pytest.raises(FormatError, match="value_type 'sometimes'"):
        parse_ik_setup(text.replace(b"manual_value", b"sometimes"), source="setup.xml")


def _synthetic(model, F, rng):
    """A smooth motion within the ranges (couplers applied, locked coordinates at their defaults)."""
    a, b = _poses(model, 2, rng, margin=0.25)
    s = 0.5 - 0.5 * np.cos(np.linspace(0, np.pi, F))[:, None]
    Q = a + s * (b - a)
    for i, c in enumerate(model.coordinates):
        if c.locked:
            Q[:, i] = c.default
    return apply_couplers(model, Q)


def test_solver_recovers_a_known_motion(gait):
    Q = _synthetic(gait, 12, np.random.default_rng(11))
    for n in ("subtalar_angle_r", "subtalar_angle_l", "mtp_angle_r", "mtp_angle_l"):
        Q[:, gait.coordinate_index(n)] = 0.0  # where the setup's coordinate tasks hold them
    setup = read_ik_setup(DATA / "subject01_Setup_IK.xml")
    ik = OpenSimIK(gait, {m.name: 1.0 for m in gait.markers}, setup.coordinate_tasks,
                   options=SolverOptions(compile=False))
    X = marker_positions(gait, Q)
    X[3, 5] = np.nan  # a missing sample is skipped, not zero
    result = ik.solve(gait.marker_names, X, np.arange(12) / 60.0)
    np.testing.assert_allclose(result.q, Q, atol=1e-6)
    assert result.rms.max() < 1e-7
    assert np.isnan(result.errors[3, 5]) and not np.isnan(result.errors[3]).all()


def test_clamped_ranges_hold_locked_and_coupled_coordinates_follow():
    model = parse_osim(all_joints_model(np.random.default_rng(3)).encode())
    Q = _synthetic(model, 6, np.random.default_rng(5))
    i = model.coordinate_index("j3_q0")  # a clamped pin joint, and the coupler's independent coordinate
    Q[:, i] = np.linspace(0.9, 1.6, 6)  # beyond its range (−1.2, 1.3) in the last frames
    Q = apply_couplers(model, Q)
    ik = OpenSimIK(model, {m.name: 1.0 for m in model.markers}, options=SolverOptions(compile=False))
    result = ik.solve(model.marker_names, marker_positions(model, Q), np.arange(6) / 100.0)
    assert result.q[:, i].max() <= 1.3 + 1e-12
    assert result.q[-1, i] == pytest.approx(1.3, abs=1e-9)  # at the bound, not beyond it
    cc = model.couplers[0]
    dep = model.coordinate_index(cc.dependent)
    np.testing.assert_allclose(result.q[:, dep], cc.scale * cc.function(result.q[:, i]), atol=1e-12)
    locked = [k for k, c in enumerate(model.coordinates) if c.locked]
    assert locked and np.all(result.q[:, locked] == [model.coordinates[k].default for k in locked])
    np.testing.assert_allclose(result.q[:3, i], Q[:3, i], atol=1e-6)  # within range: recovered


def test_outputs_are_openSim_tables(gait, tmp_path):
    Q = _synthetic(gait, 5, np.random.default_rng(1))
    ik = OpenSimIK(gait, {m.name: 1.0 for m in gait.markers}, options=SolverOptions(compile=False))
    X = marker_positions(gait, Q) + np.random.default_rng(2).normal(0, 0.003, (5, len(gait.markers), 3))
    result = ik.solve(gait.marker_names, X, np.arange(5) / 60.0)
    write_motion(gait, result, tmp_path / "t_ik.mot")
    write_marker_errors(result, tmp_path / "t_ik_marker_errors.sto")
    text = (tmp_path / "t_ik.mot").read_text()
    assert "inDegrees=yes" in text and text.splitlines()[10].split("\t")[:3] == ["time", "pelvis_tilt", "pelvis_list"]
    back = mot.read(tmp_path / "t_ik.mot")
    np.testing.assert_allclose(back.values, result.q, atol=1e-7)
    lines = (tmp_path / "t_ik_marker_errors.sto").read_text().splitlines()
    assert lines[6].split("\t") == ["time", "total_squared_error", "marker_error_RMS", "marker_error_max"]
    table = np.loadtxt(lines[7:])
    e = result.errors
    np.testing.assert_allclose(table[:, 1], np.sum(e**2, axis=1), rtol=1e-8)
    np.testing.assert_allclose(table[:, 2], np.sqrt(np.mean(e**2, axis=1)), rtol=1e-8)
    np.testing.assert_allclose(table[:, 3], e.max(axis=1), rtol=1e-8)


def test_bad_requests_are_explained(gait):
    with pytest.raises(SpecificationError, match="only 2 of the model's markers"):
        OpenSimIK(gait, {"R.ASIS": 1.0, "L.ASIS": 1.0}, options=SolverOptions(compile=False))
    with pytest.raises(SpecificationError, match="give a model"):
        fit_opensim(DATA / "subject01_walk1.trc")
    ik = OpenSimIK(gait, {m.name: 1.0 for m in gait.markers}, options=SolverOptions(compile=False))
    with pytest.raises(SpecificationError, match="of the IK markers are in the data"):
        ik.solve(("a", "b"), np.zeros((2, 2, 3)), np.arange(2.0))


@pytest.mark.slow
def test_gait2354_walk_matches_opensims_own_result(tmp_path):
    """OpenSim's committed IK result for this setup: same optimum within 0.5 deg (0.5 mm) RMS, a
    marker RMS no worse (scored on the same markers with the same kinematics), ranges kept."""
    result, report = fit_opensim(setup=DATA / "subject01_Setup_IK.xml", output=tmp_path / "walk_ik.mot")
    model = read_osim(DATA / "subject01_simbody.osim")
    ref = mot.read(DATA / "subject01_walk1_ik_reference.mot")
    assert ref.n_frames == len(result.times) == 73
    Q_ref = np.column_stack([ref.column(n) for n in model.coordinate_names])
    scale = np.where(model.is_rotational, np.degrees(1.0), 1e3)
    diff = np.sqrt(np.mean((result.q - Q_ref) ** 2, axis=0)) * scale
    assert diff.max() < 0.5, dict(zip(model.coordinate_names, diff.round(3)))
    used = dataclasses.replace(model, markers=tuple(m for m in model.markers if m.name in result.marker_names))
    order = [used.marker_names.index(n) for n in result.marker_names]
    data = read_marker_data(DATA / "subject01_walk1.trc")
    keep = (data.times >= 0.4 - 1e-6) & (data.times <= 1.6 + 1e-6)
    targets = data.positions[keep][:, [data.names.index(n) for n in result.marker_names]]
    rms_ref = np.sqrt(np.nanmean(np.linalg.norm(marker_positions(used, Q_ref)[:, order] - targets, axis=-1) ** 2,
                                 axis=1))
    assert np.mean(result.rms) <= np.mean(rms_ref) + 1e-9
    assert report["clamped_coordinates_outside_range"] == []
    assert (tmp_path / "walk_ik_marker_errors.sto").exists()


LOAD_SCRIPT = r"""
import json, sys, opensim as osim
osim.Logger.setLevelString("error")
osim.Logger.removeFileSink()  # no opensim.log in the working folder
t = osim.TimeSeriesTable(sys.argv[1])
s = osim.Storage(sys.argv[1])
e = osim.TimeSeriesTable(sys.argv[2])
print(json.dumps({"rows": t.getNumRows(), "labels": list(t.getColumnLabels()), "in_degrees": s.isInDegrees(),
                  "storage_rows": s.getSize(), "error_labels": list(e.getColumnLabels()), "error_rows": e.getNumRows()}))
"""


@pytest.mark.slow
@needs_opensim
def test_opensim_reads_our_mot_and_sto(tmp_path, gait):
    result, _ = fit_opensim(setup=DATA / "subject01_Setup_IK.xml", output=tmp_path / "walk_ik.mot")
    out = run_opensim_script(LOAD_SCRIPT, str(tmp_path / "walk_ik.mot"), str(tmp_path / "walk_ik_marker_errors.sto"))
    info = json.loads([line for line in out.splitlines() if line.startswith("{")][-1])
    assert info["rows"] == info["storage_rows"] == info["error_rows"] == len(result.times)
    assert info["labels"] == list(gait.coordinate_names) and info["in_degrees"]
    assert info["error_labels"] == ["total_squared_error", "marker_error_RMS", "marker_error_max"]


@pytest.mark.parametrize("package", ["mocap.osim", "retarget.opensim"])
def test_all_names_exist(package):
    import importlib

    mod = importlib.import_module(package)
    assert mod.__all__ and not [n for n in mod.__all__ if not hasattr(mod, n)]


def test_coordinate_tasks_from_a_file(gait, tmp_path):
    """A from_file task pulls its coordinate toward the file's values (interpolated at the trial's times)."""
    import textwrap

    from retarget.opensim import CoordinateTask, IKSetup
    from retarget.opensim.fit import coordinate_file_values

    (tmp_path / "c.mot").write_text(textwrap.dedent("""\
        Coordinates
        version=1
        nRows=2
        nColumns=2
        inDegrees=yes
        endheader
        time\tmtp_angle_r
        0\t0
        1\t20
        """))
    values = coordinate_file_values(gait, tmp_path / "c.mot", np.array([0.0, 0.5]))
    np.testing.assert_allclose(values["mtp_angle_r"], np.radians([0.0, 10.0]))
    Q = _synthetic(gait, 2, np.random.default_rng(4))
    X = marker_positions(gait, Q)
    # the toe's markers hidden: only the task decides mtp_angle_r
    names = [n for n in gait.marker_names if "Toe" not in n]
    cols = [gait.marker_names.index(n) for n in names]
    setup = IKSetup(model_file=None, marker_file=None, marker_weights=dict.fromkeys(names, 1.0),
                    coordinate_tasks=(CoordinateTask("mtp_angle_r", 10.0, "from_file"),),
                    coordinate_file=tmp_path / "c.mot")
    ik = OpenSimIK(gait, setup.marker_weights, setup.coordinate_tasks, options=SolverOptions(compile=False))
    result = ik.solve(names, X[:, cols], np.array([0.0, 0.5]), values)
    np.testing.assert_allclose(result.q[:, gait.coordinate_index("mtp_angle_r")], np.radians([0.0, 10.0]), atol=1e-6)


@pytest.mark.slow
def test_a_short_trial_of_a_new_model_runs_on_the_virtual_machine(monkeypatch, tmp_path, gait):
    """compile=None: no library is compiled for a short trial (the ~10 s would not pay off); a cached
    one is used when there is one; compile=True compiles."""
    monkeypatch.setenv("MOCAP_RETARGET_CACHE", str(tmp_path))
    weights = {m.name: 1.0 for m in gait.markers}
    assert not OpenSimIK(gait, weights, frames=50).compiled
    assert not any(tmp_path.rglob("*.so"))
    from retarget.opensim.compiled import _compiler

    if _compiler() is None:
        pytest.skip("no C compiler on this machine")
    assert OpenSimIK(gait, weights, options=SolverOptions(compile=True)).compiled
    assert OpenSimIK(gait, weights, frames=50).compiled  # now cached
