"""exocompat view: the MCAP of Foxglove schemas decoded without the app, its transform chain
composed at the sample times against the pipeline's own values, the --results path, the layout.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pipeline.cli import main
from pipeline.config.layout import TrialId
from pipeline.kinds import load_protocol
from pipeline.kinds.shoulder import trial as analysis
from pipeline.kinds.shoulder.passive import gh_point
from pipeline.kinds.shoulder.view import channels as ch
from pipeline.kinds.shoulder.view.chain import pose_in, read_transforms
from pipeline.robot.fk import forward_kinematics
from pipeline.robot.model import cached_device_model
from pipeline.stages import cor_tracking

pytest.importorskip("foxglove")
fsp = pytest.importorskip("foxglove_schemas_protobuf")
from mcap.reader import make_reader  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

TRIAL = TrialId("sub-01", "abd-frontal", "unlocked")


def generate_subject(
    out: Path, conditions=("unlocked", "baseline"), crop_s: float | None = None
) -> Path:
    """One subject's calib, cor and mvc trials and its task trials in ``conditions`` (the paper
    cohort's model, seed 7), written as the generator writes a study; with ``crop_s`` the task
    trials end after that many seconds of host time. Returns the study folder."""
    from pipeline.kinds.shoulder.synth import io as synth_io
    from pipeline.kinds.shoulder.synth import trials
    from pipeline.kinds.shoulder.synth.cohort import GENERATOR
    from pipeline.kinds.shoulder.synth.subject import draw_subject
    from pipeline.synth.spec import load_cohort_spec
    from pipeline.synth.study import write_study_toml

    spec = load_cohort_spec(
        Path(__file__).resolve().parents[1] / "pipeline/kinds/shoulder/cohorts/paper-cohort.toml"
    )
    protocol = load_protocol(spec.get("cohort", "protocol"))
    subj = draw_subject(spec, protocol, 7, 0)
    ctx = trials.Context(spec, protocol, 7, subj, ())
    tds = [trials.calib_trial(ctx), trials.cor_trial(ctx)]
    tds += [trials.mvc_trial(ctx, m) for m in protocol.devices.emg.muscles]
    for condition in conditions:
        task = trials.task_trial(ctx, TRIAL.task, condition)
        if crop_s is not None:
            t0 = min(float(st["host_time_s"][0]) for st in task.streams.values())
            for st in task.streams.values():
                keep = st["host_time_s"] < t0 + crop_s
                for key in ("time_s", "data", "valid", "host_time_s"):
                    if key in st:
                        st[key] = st[key][keep]
                st.pop("drop_blocks", None)
        tds.append(task)
    for td in tds:
        path = td.trial.path(out)
        path.parent.mkdir(parents=True, exist_ok=True)
        extra = {"synthetic": "true", "generator": GENERATOR}
        synth_io.write_trial(path, protocol, td.trial, td.streams, extra)
    write_study_toml(out, spec, [subj.label], 7, GENERATOR)
    return out


#: Every test here reads a generated subject and a view built from it (make test, not test-fast).
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def study(tmp_path_factory) -> Path:
    return generate_subject(tmp_path_factory.mktemp("view") / "study")


@pytest.fixture(scope="module")
def view_file(study) -> Path:
    out = study.parent / "view.mcap"
    assert main(["view", str(TRIAL.path(study)), "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def reference(study):
    """The pipeline's own series of the trial (not the view's code)."""
    protocol = load_protocol("nesm-gamma")
    sub = study / "sub-01"
    calib = analysis.analyse_calib(sub / "sub-01_task-calib.mcap", protocol).payload
    gh = analysis.analyse_cor(sub / "sub-01_task-cor.mcap", protocol).payload
    series = analysis.task_series(TRIAL.path(study), TRIAL, protocol, calib, gh)
    return protocol, calib, gh, series


def _messages(path: Path, topics=None):
    with open(path, "rb") as f:
        yield from make_reader(f).iter_messages(topics=topics, log_time_order=True)


def _info(path: Path) -> dict:
    with open(path, "rb") as f:
        (meta,) = [m for m in make_reader(f).iter_metadata() if m.name == "exocompat.view"]
    return dict(meta.metadata)


def _rotation(xyzw):
    return Rotation.from_quat(xyzw).as_matrix()  # scipy: scalar-last, as Foxglove


def test_every_message_decodes_with_foxglove_schemas(view_file):
    counts: dict[str, int] = {}
    shift_ns = float(_info(view_file)["time_shift_s"]) * 1e9
    for schema, channel, msg in _messages(view_file):
        counts[channel.topic] = counts.get(channel.topic, 0) + 1
        if channel.message_encoding == "protobuf":
            assert schema.name.startswith("foxglove.")
            name = schema.name.removeprefix("foxglove.")
            cls = getattr(
                __import__(f"foxglove_schemas_protobuf.{name}_pb2", fromlist=[name]), name
            )
            m = cls()
            m.ParseFromString(msg.data)
            assert m.ByteSize() == len(msg.data)
        else:
            assert channel.message_encoding == "json" and schema.encoding == "jsonschema"
            props = json.loads(schema.data)["properties"] if schema.data else None
            value = json.loads(msg.data)
            if props is not None:
                assert set(value) <= set(props), channel.topic
                assert abs(value["t_s"] * 1e9 + shift_ns - msg.log_time) < 2
    expected = {
        ch.TOPIC_TF_ROBOT, ch.TOPIC_TF_TRACKER, ch.TOPIC_SCENE_ROBOT, ch.TOPIC_SCENE_MARKERS,
        ch.TOPIC_SCENE_ARM, ch.TOPIC_LOG, ch.TOPIC_INFO, ch.TOPIC_THETA, ch.TOPIC_DELTA_GH,
        ch.TOPIC_DELTA_TRK, ch.TOPIC_COR_ERROR, ch.TOPIC_EMG, ch.TOPIC_TRIGGER,
    }  # fmt: skip
    assert set(counts) == expected


def test_gh_centre_composed_in_o_equals_the_pipeline(view_file, reference):
    _, calib, _, series = reference
    frames = read_transforms(view_file, ch.TOPIC_TF_TRACKER)
    times = sorted(frames)
    shift = float(_info(view_file)["time_shift_s"])
    np.testing.assert_allclose(np.array(times) / 1e9 - shift, series.tracker_t, atol=1e-9)
    ok = np.all(np.isfinite(series.p_gh_m), axis=1)
    assert ok.sum() > 1000
    gh = np.array(
        [
            pose_in(frames[t], ch.GH_FRAME, "O", _rotation)[:3, 3]
            for t, k in zip(times, ok, strict=True)
            if k
        ]
    )
    assert np.abs(gh - series.p_gh_m[ok]).max() < 1e-6
    # and every sensor's origin where the analysis maps it
    for name, p_o in series.origins_m.items():
        got = np.array([pose_in(frames[t], name, "O", _rotation)[:3, 3] for t in times[::50]])
        assert np.abs(got - p_o[::50]).max() < 1e-6, name
    # the tracker frame is the calibration's T_S^O
    np.testing.assert_allclose(pose_in(frames[times[0]], "S", "O", _rotation), calib.T_S_O,
                               atol=1e-12)  # fmt: skip


def test_link_tip_and_cor_equal_the_device_model(view_file, reference):
    protocol, _, _, series = reference
    model = cached_device_model(str(protocol.robot_model_path))
    frames = read_transforms(view_file, ch.TOPIC_TF_ROBOT)
    times = sorted(frames)
    joints = series.joints
    q = np.column_stack([joints.column(j) for j in model.joint_names])
    ok = np.all(np.isfinite(q), axis=1)
    assert len(times) == ok.sum() > 1000
    pick = np.arange(0, len(times), 25)
    tip = np.array([pose_in(frames[times[k]], model.end_frame, "O", _rotation) for k in pick])
    np.testing.assert_allclose(tip, forward_kinematics(model, q[ok][pick]), rtol=0, atol=1e-9)
    cor = np.array([pose_in(frames[times[k]], ch.COR_FRAME, "O", _rotation)[:3, 3] for k in pick])
    # the CoR of cor_tracking.csv: the passive joints the protocol names, eq. 5
    passive = np.column_stack([joints.column(j) for j in protocol.devices.robot.passive_joints])
    np.testing.assert_allclose(cor, gh_point(model, passive[ok][pick]), rtol=0, atol=1e-12)


def _plot(path: Path, topic: str) -> pd.DataFrame:
    rows = [json.loads(m.data) for _, _, m in _messages(path, [topic])]
    return pd.DataFrame(rows)


def test_plot_channels_carry_the_analysis_values(view_file, reference):
    protocol, _, _, series = reference
    theta = _plot(view_file, ch.TOPIC_THETA)
    np.testing.assert_allclose(theta["t_s"], series.theta_t, atol=1e-12)
    np.testing.assert_allclose(theta["deg"], np.rad2deg(series.theta_rad), atol=1e-9)
    m = protocol.movement
    first = m.repetitions - m.analysed_repetitions + 1
    assert sorted(set(theta["cycle"]) - {0}) == list(range(first, first + len(series.bounds_s) - 1))
    inside = (series.theta_t >= series.bounds_s[0]) & (series.theta_t < series.bounds_s[-1])
    assert ((theta["cycle"] > 0) == inside).all()
    gh = _plot(view_file, ch.TOPIC_DELTA_GH)
    # P_GH minus its value at the start of the cycle (interpolated at the boundary), by hand
    t, p = series.tracker_t, series.p_gh_m
    k = np.searchsorted(series.bounds_s, gh["t_s"].to_numpy(), side="right") - 1
    start = np.column_stack([np.interp(series.bounds_s[k], t, p[:, j]) for j in range(3)])
    rows = np.searchsorted(t, gh["t_s"].to_numpy())
    np.testing.assert_allclose(gh[["x_mm", "y_mm", "z_mm"]], (p[rows] - start) * 1e3, atol=1e-9)
    assert (
        len(gh)
        == np.isfinite(p[(t >= series.bounds_s[0]) & (t < series.bounds_s[-1])]).all(1).sum()
    )
    err = _plot(view_file, ch.TOPIC_COR_ERROR)
    model = cached_device_model(str(protocol.robot_model_path))
    j = series.joints
    passive = np.column_stack([j.column(name) for name in protocol.devices.robot.passive_joints])
    cor = cor_tracking.cor_on_samples(j.time_s, gh_point(model, passive), j.valid, t)
    rows = np.searchsorted(t, err["t_s"].to_numpy())
    np.testing.assert_allclose(t[rows], err["t_s"], rtol=0, atol=1e-9)
    want_mm = (cor[rows] - p[rows]) * 1e3  # the CoR on the tracker samples minus P_GH
    np.testing.assert_allclose(err[["x_mm", "y_mm", "z_mm"]], want_mm, rtol=0, atol=1e-9)
    np.testing.assert_allclose(err["norm_mm"], np.linalg.norm(want_mm, axis=1), atol=1e-9)
    emg = _plot(view_file, ch.TOPIC_EMG)
    assert set(emg.columns) == {"t_s", *protocol.devices.emg.muscles}
    assert emg["t_s"].diff().median() == pytest.approx(0.01, rel=1e-4)  # 1 kHz EMG shown at 100 Hz
    assert 0 < emg["PD"].max() < 200
    trig = _plot(view_file, ch.TOPIC_TRIGGER)
    assert len(trig) >= 2 and set(trig["level"]) <= {0.0, 1.0}


def _results(study: Path, out: Path, gh_dx_mm: float = 0.0, calib_dx_mm: float = 0.0) -> Path:
    """A results folder whose tables are the analysis' rows of the subject's trials."""
    from pipeline.kinds.shoulder.one_trial import analyse_trial

    sub = study / "sub-01"
    protocol = load_protocol("nesm-gamma")
    calib = analyse_trial(sub / "sub-01_task-calib.mcap", protocol).tables["calibration.csv"]
    cor = analyse_trial(sub / "sub-01_task-cor.mcap", protocol).tables["calibration.csv"]
    table = pd.concat([calib, cor], ignore_index=True)
    table.loc[table["quantity"] == "gh_center_x", "value"] += gh_dx_mm
    table.loc[table["quantity"] == "calib_position_x", "value"] += calib_dx_mm
    (out / "tables").mkdir(parents=True)
    table.to_csv(out / "tables" / "calibration.csv", index=False)
    mvc = [{"subject": "sub-01", "muscle": "PD", "mvc_v": 0.5}]
    pd.DataFrame(mvc).to_csv(out / "tables" / "emg_mvc.csv", index=False)
    return out


def test_results_tables_give_the_gh_centre_and_mvcs(study, view_file, tmp_path):
    results = _results(study, tmp_path / "out", gh_dx_mm=5.0)
    out = tmp_path / "view.mcap"
    assert main(["view", str(TRIAL.path(study)), "--results", str(results), "--out", str(out)]) == 0
    base = json.loads(_info(view_file)["gh_center_am_m"])
    moved = json.loads(_info(out)["gh_center_am_m"])
    np.testing.assert_allclose(np.subtract(moved, base), [0.005, 0.0, 0.0], atol=1e-12)
    assert _info(out)["source_gh"] == "results"
    assert list(_plot(out, ch.TOPIC_EMG).columns) == ["t_s", "PD"]


def test_results_of_another_calibration_are_refused(study, tmp_path, capsys):
    results = _results(study, tmp_path / "out", calib_dx_mm=0.01)
    out = tmp_path / "view.mcap"
    code = main(["view", str(TRIAL.path(study)), "--results", str(results), "--out", str(out)])
    assert code == 2 and not out.exists()
    assert "calib_position_x" in capsys.readouterr().err


def test_a_subject_trial_is_refused(study, tmp_path, capsys):
    code = main(["view", str(study / "sub-01" / "sub-01_task-cor.mcap"), "--out",
                 str(tmp_path / "v.mcap")])  # fmt: skip
    assert code == 2 and "not a task trial" in capsys.readouterr().err


def test_layout_follows_o_and_plots_view_topics(view_file, tmp_path):
    out = tmp_path / "layout.json"
    urdf = tmp_path / "robot.urdf"
    assert main(["view", "--layout", str(out), "--urdf", str(urdf)]) == 0
    layout = json.loads(out.read_text())
    panel = layout["configById"]["3D!view"]
    assert panel["followTf"] == "O"
    assert panel["layers"]["urdf-robot"]["filePath"] == str(urdf.resolve())
    with open(view_file, "rb") as f:
        topics = {c.topic for c in make_reader(f).get_summary().channels.values()}
    paths = [p["value"] for k, v in layout["configById"].items() if k.startswith("Plot!")
             for p in v["paths"]]  # fmt: skip
    assert {p.split(".")[0] for p in paths} <= topics
    assert {"/plot/theta_lb.deg", "/plot/delta_gh.x_mm", "/plot/emg.PD"} <= set(paths)


def test_picture_is_drawn_from_the_file(view_file, tmp_path):
    from PIL import Image

    from pipeline.kinds.shoulder.view.picture import draw

    out = draw(view_file, tmp_path / "scene.png", time_s=30.0)
    image = np.asarray(Image.open(out).convert("L"))
    assert image.shape[0] > 500 and image.std() > 10  # a drawing, not a blank page


def test_a_baseline_trial_has_the_tracker_and_no_robot(study, reference, tmp_path):
    protocol, calib, gh, _ = reference
    trial = TrialId("sub-01", TRIAL.task, "baseline")
    out = tmp_path / "baseline.mcap"
    assert main(["view", str(trial.path(study)), "--out", str(out)]) == 0
    with open(out, "rb") as f:
        topics = {c.topic for c in make_reader(f).get_summary().channels.values()}
    assert ch.TOPIC_TF_ROBOT not in topics and ch.TOPIC_COR_ERROR not in topics
    assert _info(out)["clock"] == "emg"
    series = analysis.task_series(trial.path(study), trial, protocol, calib, gh)
    theta = _plot(out, ch.TOPIC_THETA)  # from the UA sensor, on the EMG clock
    np.testing.assert_allclose(theta["deg"], np.rad2deg(series.theta_rad), atol=1e-9)
    frames = read_transforms(out, ch.TOPIC_TF_TRACKER)
    times = sorted(frames)
    k = len(times) // 2
    got = pose_in(frames[times[k]], ch.GH_FRAME, "O", _rotation)[:3, 3]
    assert np.abs(got - series.p_gh_m[k]).max() < 1e-6
    trig = _plot(out, ch.TOPIC_TRIGGER)  # the EMG digital input's first level and its changes
    from pipeline.recording.reader import load_recording

    level = load_recording(trial.path(study)).stream("/emg/digital").data[:, 0]
    assert len(trig) == 1 + np.count_nonzero(np.diff(level)) and trig["level"][0] == level[0]
