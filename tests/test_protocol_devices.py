"""Device channel and topic names come from the protocol's device section.

A copy of the paper cohort whose recordings carry other topic names runs, under a protocol that
names those topics, to the same tables as the original; the sync uses the joints the protocol
names.
"""

from __future__ import annotations

import shutil
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from pipeline.core.errors import ProtocolError
from pipeline.kinds import load_protocol
from pipeline.kinds.shoulder.protocol import PROTOCOLS_DIR
from pipeline.runner.study import run_study

BASE = (PROTOCOLS_DIR / "nesm-gamma.toml").read_text()

# Reference topic -> topic in the renamed copy (the tracker's are a prefix).
RENAMED = {
    "/robot/joints": "/exo/encoders",
    "/robot/trigger": "/exo/sync-out",
    "/aurora/": "/ndi/",
    "/emg/raw": "/bts/emg",
    "/emg/digital": "/bts/trigger-in",
}
TOPIC_KEYS = {
    '"/robot/joints"': "joints_topic",
    '"/robot/trigger"': "trigger_topic",
    '"/aurora/"': "topic_prefix",
    '"/emg/raw"': "raw_topic",
    '"/emg/digital"': "digital_topic",
}


def rename_topic(topic: str) -> str:
    for old, new in RENAMED.items():
        if topic == old or (old.endswith("/") and topic.startswith(old)):
            return new + topic[len(old) :]
    return topic


def copy_recording(src: Path, dst: Path) -> None:
    """Copy an MCAP recording message by message, with every topic renamed by ``rename_topic``
    (payloads, sequence numbers, log times and metadata unchanged, so dropped blocks stay)."""
    with open(src, "rb") as fin, open(dst, "wb") as fout:
        reader = make_reader(fin)
        header = reader.get_header()
        writer = Writer(fout, compression=CompressionType.ZSTD)
        writer.start(profile=header.profile, library=header.library)
        for record in reader.iter_metadata():
            writer.add_metadata(record.name, record.metadata)
        schemas, channels = {}, {}
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            if schema.id not in schemas:
                schemas[schema.id] = writer.register_schema(
                    schema.name, schema.encoding, schema.data
                )
            if channel.id not in channels:
                channels[channel.id] = writer.register_channel(
                    rename_topic(channel.topic),
                    channel.message_encoding,
                    schemas[schema.id],
                    channel.metadata,
                )
            writer.add_message(
                channels[channel.id],
                message.log_time,
                message.data,
                message.publish_time,
                message.sequence,
            )
        writer.finish()


def protocol_copy_text(text: str) -> str:
    """A protocol's text with absolute paths to its side files, to be stored anywhere."""
    table = tomllib.loads(text)
    for old in (table["devices"]["robot"]["model_file"], table["protocol"]["reference_results"]):
        text = text.replace(f'"{old}"', f'"{PROTOCOLS_DIR / old}"')
    return text


def renamed_protocol_text() -> str:
    """nesm-gamma.toml with the renamed topics."""
    text = BASE
    for literal, key in TOPIC_KEYS.items():
        old = f"{key} = {literal}"
        assert text.count(old) == 1, old
        text = text.replace(old, f'{key} = "{rename_topic(literal.strip(chr(34)))}"')
    return text


def study_copy(study: Path, root: Path, protocol_text: str, *, rename: bool) -> Path:
    """A copy of ``study`` (topics renamed by ``rename_topic`` if ``rename``) whose study.toml
    names a protocol of the given text."""
    shutil.copytree(study, root, ignore=shutil.ignore_patterns("*.mcap") if rename else None)
    if rename:
        for src in study.rglob("*.mcap"):
            copy_recording(src, root / src.relative_to(study))
    (root / "variant.toml").write_text(protocol_copy_text(protocol_text))
    toml = (root / "study.toml").read_text()
    assert toml.count('protocol = "nesm-gamma"') == 1
    (root / "study.toml").write_text(toml.replace('"nesm-gamma"', '"variant.toml"'))
    return root


def test_topic_rule_errors(tmp_path):
    path = tmp_path / "p.toml"
    cases = [
        ('topic_prefix = "/aurora/"', 'topic_prefix = "aurora"', "devices.aurora.topic_prefix"),
        ('raw_topic = "/emg/raw"', 'raw_topic = "/emg/digital"', "topics must be distinct"),
        ('joints_topic = "/robot/joints"', 'joints_topic = "/aurora/x"', "devices.robot.joints"),
        ('sync_joints = ["theta1"', 'sync_joints = ["q9"', "devices.robot.sync_joints[0]"),
    ]
    for old, new, match in cases:
        assert BASE.count(old) == 1, old
        path.write_text(BASE.replace(old, new))
        with pytest.raises(ProtocolError, match=match.replace("[", r"\[")):
            load_protocol(path)


@pytest.mark.slow
def test_renamed_topics_give_the_same_tables(paper_study, paper_run, tmp_path):
    root = study_copy(paper_study, tmp_path / "study", renamed_protocol_text(), rename=True)
    assert {"/ndi/UA", "/bts/emg", "/exo/encoders"} <= _topics(
        next(root.rglob("*cond-unlocked*.mcap"))
    )
    out = tmp_path / "out"
    run_study(root, out, jobs=2, report=False)
    reference = paper_run[0] / "tables"
    for table in sorted(reference.glob("*.csv")):
        mine = (out / "tables" / table.name).read_text()
        if table.name == "qc.csv":  # messages name topics and file paths
            for old, new in RENAMED.items():
                mine = mine.replace(new, old)
            mine = mine.replace(str(root), str(paper_study))
        assert mine == table.read_text(), table.name


@pytest.mark.slow
def test_sync_joints_are_the_protocols(paper_study, paper_run, tmp_path):
    """Syncing the tracker on theta1 (sA/A) alone: the abduction trials keep their offsets (to
    rounding: theta2 and theta3 are still there, not quite 0); the flexion trials, whose sync
    movement is in theta2 (sF/E), find no event and are excluded."""
    old = 'sync_joints = ["theta1", "theta2", "theta3"]'
    assert BASE.count(old) == 1
    text = BASE.replace(old, 'sync_joints = ["theta1"]')
    root = study_copy(paper_study, tmp_path / "study", text, rename=False)
    out = tmp_path / "out"
    run_study(root, out, jobs=2, report=False)
    key = ["subject", "task", "condition", "reference", "target"]
    ref = pd.read_csv(paper_run[0] / "tables" / "sync.csv")
    mine = pd.read_csv(out / "tables" / "sync.csv")
    flexion_with_robot = ref["task"].str.startswith("flex") & (ref["reference"] == "robot")
    kept = ref[~flexion_with_robot].merge(mine, on=key, suffixes=("", "_new"), how="outer")
    by_joints = (kept["reference"] == "robot") & (kept["target"] == "aurora")
    assert by_joints.any() and (~by_joints).any()
    assert (kept["offset_s"] == kept["offset_s_new"])[~by_joints].all()
    assert np.allclose(kept["offset_s"][by_joints], kept["offset_s_new"][by_joints], atol=1e-6)
    qc = pd.read_csv(out / "tables" / "qc.csv", keep_default_na=False)
    missing = qc[(qc["code"] == "sync-event-missing") & (qc["severity"] == "error")]
    expected = ref[flexion_with_robot & (ref["target"] == "aurora")]
    assert len(expected) > 0
    trials = ["subject", "task", "condition"]
    assert sorted(map(tuple, missing[trials].values)) == sorted(map(tuple, expected[trials].values))


def _topics(path: Path) -> set[str]:
    with open(path, "rb") as f:
        return {c.topic for c in make_reader(f).get_summary().channels.values()}
