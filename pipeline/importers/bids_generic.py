"""BIDS datasets that other software wrote: EMG (EDF/BDF) and motion (TSV) recordings as trials.

Each recording's entities (``sub``, ``ses``, ``task``, ``acq``, ``run``) name its trial through
the map's ``[bids.entities]`` templates and ``[bids.tasks]`` / ``[bids.conditions]`` tables
(docs/import.md); the recordings of one trial (its EMG file, its motion files, its events)
become one recording of the study:

- ``emg/*_emg.edf|bdf``: the channels that ``channels.tsv`` types ``EMG`` -> ``/emg/raw`` (V),
  values as MNE's ``read_raw_edf`` computes them (digital x gain + offset, scaled to V from the
  EDF physical dimension), at the rate the EDF header gives (checked against ``emg.json``);
- ``motion/*_tracksys-T_motion.tsv``: per tracked point ``/motion/T/<point>`` with the
  components of ``channels.tsv`` (POS converted to m), times from a LATENCY column or
  i / ``SamplingFrequency``; device ``T`` (the ``tracksys`` label);
- ``*_events.tsv``: ``/markers/bids-events``, each event's ``trial_type`` at its onset (s from
  the recording's first sample).

Every file that is not imported gets one line saying why (another datatype, a malformed EDF
header, units that disagree); a bad file never stops the others.
"""

from __future__ import annotations

import json
import math
import re
import tomllib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.config.layout import TrialId, check_inside
from pipeline.core.errors import ExocompatError
from pipeline.core.units import LENGTH_TO_M
from pipeline.importers.common import Part, SourceError, Topic, source_error, write_trial
from pipeline.importers.trial import add_subject, study_protocol, trial_path
from pipeline.kinds import DEFAULT_PROTOCOL
from pipeline.kinds.trials import required_topics, trial_problems
from pipeline.recording.writer import trial_metadata

#: Gain to V of an EDF physical dimension, as MNE applies it (other units keep gain 1).
EDF_GAIN = {"V": 1.0, "mV": 1e-3, "uV": 1e-6, "\u00b5V": 1e-6, "\u03bcV": 1e-6}
#: Gain to V of a channels.tsv unit (BIDS allows SI prefixes written out).
TSV_GAIN = {
    **EDF_GAIN,
    "microV": 1e-6,
    "microvolt": 1e-6,
    "millivolt": 1e-3,
    "milliV": 1e-3,
    "volt": 1.0,
}
DEFAULT_ENTITIES = {"subject": "sub-{sub}", "task": "{task}", "condition": "{acq}", "run": "{run}"}
TRIAL_ENTITIES = ("sub", "ses", "task", "acq", "run")
DATA_SUFFIXES = {"emg": ("_emg.edf", "_emg.bdf"), "motion": ("_motion.tsv",)}
SIDECAR_SUFFIXES = (".json", "_channels.tsv", "_electrodes.tsv", "_scans.tsv", "_events.tsv")

Report = Callable[[str, bool], None]


# -- the map ------------------------------------------------------------------------------------


def load_bids_map(path: str | Path | None) -> dict:
    """The ``[bids]`` table of a map file (``[map] format = "bids"``), checked; defaults without.

    Keys: ``entities`` (subject/task/condition/run -> template of BIDS entities), ``tasks`` and
    ``conditions`` (label -> protocol label), ``channels`` (channel -> new name, e.g. a muscle),
    ``emg_units`` (``"edf"`` or ``"channels"``: which unit holds when the two disagree).
    """
    cfg = {"entities": dict(DEFAULT_ENTITIES), "tasks": {}, "conditions": {}, "channels": {}}
    if path is None:
        return cfg
    path = Path(path)
    try:
        table = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise SourceError(f"{path}: cannot read the map file ({exc.strerror or exc})") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise SourceError(f"{path}: not valid TOML ({exc})") from None
    if table.get("map", {}).get("format") != "bids":
        raise SourceError(f'{path}:map.format: must be "bids" for --format bids')
    section = table.get("bids", {})
    errors = []
    for key in ("entities", "tasks", "conditions", "channels"):
        value = section.get(key, {})
        if not isinstance(value, dict) or not all(isinstance(v, str) for v in value.values()):
            errors.append(f"{path}:bids.{key}: must be a table of strings")
        else:
            cfg[key].update(value)
    unknown = set(cfg["entities"]) - set(DEFAULT_ENTITIES)
    if unknown:
        errors.append(f"{path}:bids.entities: unknown key(s) {', '.join(sorted(unknown))}")
    units = section.get("emg_units")
    if units not in (None, "edf", "channels"):
        errors.append(f'{path}:bids.emg_units: must be "edf" or "channels", got {units!r}')
    cfg["emg_units"] = units
    if errors:
        raise SourceError("; ".join(errors))
    return cfg


def entities(path: Path) -> dict[str, str]:
    """The BIDS entities of a file name: ``sub-01_task-x_emg.edf`` -> {sub: 01, task: x}."""
    out = {}
    for part in path.name.split(".")[0].split("_")[:-1]:
        key, sep, value = part.partition("-")
        if sep:
            out[key] = value
    return out


def trial_of(ent: dict[str, str], cfg: dict, where: Path) -> tuple[TrialId, int]:
    """The trial and run a recording's entities name through the map; SourceError if unusable."""
    values = {k: ent.get(k, "") for k in (*TRIAL_ENTITIES, "tracksys")}
    try:
        label = {k: t.format(**values) for k, t in cfg["entities"].items()}
    except (KeyError, IndexError, ValueError) as exc:
        raise source_error(where, f"map entity template cannot be filled ({exc!r})") from None
    task = cfg["tasks"].get(label["task"], label["task"])
    condition = cfg["conditions"].get(label["condition"], label["condition"])
    run_text = label["run"] or "1"
    if not run_text.isdigit() or int(run_text) < 1:
        raise source_error(where, f"run {run_text!r} is not a positive integer")
    return TrialId(label["subject"], task, condition), int(run_text)


# -- EDF / BDF ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class EdfSignal:
    """One signal of an EDF/BDF file: (n,) physical values in the header's unit (no gain)."""

    label: str
    unit: str
    rate_hz: float
    values: np.ndarray


def _header_number(raw: bytes, a: int, b: int, what: str, path: Path) -> float:
    text = raw[a:b].decode("latin-1").strip()
    try:
        return float(text)
    except ValueError:
        raise source_error(
            path, f"not a readable EDF header ({what} {text!r} in bytes {a}-{b} is not a number)"
        ) from None


def read_edf(path: Path) -> list[EdfSignal]:
    """Every ordinary signal of an EDF or BDF file (annotation signals left out).

    Physical value = digital x (pmax - pmin) / (dmax - dmin) + (pmin - dmin x that), in float64,
    as MNE computes it. SourceError naming the file for a malformed or truncated file.
    """
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise source_error(path, f"cannot read ({exc.strerror or exc})") from None
    if len(raw) < 256:
        raise source_error(path, f"{len(raw)} bytes: shorter than an EDF header")
    bdf = raw[:1] == b"\xff"
    ns = int(_header_number(raw, 252, 256, "number of signals", path))
    head = int(_header_number(raw, 184, 192, "header size", path))
    if ns < 1 or head != 256 * (ns + 1) or len(raw) < head:
        raise source_error(path, f"not a readable EDF header ({head} bytes for {ns} signals)")
    n_rec = int(_header_number(raw, 236, 244, "number of records", path))
    duration = _header_number(raw, 244, 252, "record duration", path)
    widths = (16, 80, 8, 8, 8, 8, 8, 80, 8, 32)
    fields, pos = [], 256
    for w in widths:
        fields.append(
            [raw[pos + i * w : pos + (i + 1) * w].decode("latin-1").strip() for i in range(ns)]
        )
        pos += w * ns
    labels, units = fields[0], fields[2]
    try:
        pmin, pmax, dmin, dmax, nsamp = (
            np.array([float(x) for x in fields[k]]) for k in (3, 4, 5, 6, 8)
        )
    except ValueError as exc:
        raise source_error(path, f"not a readable EDF signal header ({exc})") from None
    nsamp = nsamp.astype(np.int64)
    width = 3 if bdf else 2
    per_record = int(nsamp.sum())
    data_bytes = len(raw) - head
    if n_rec == -1:
        n_rec = data_bytes // (per_record * width)
    if n_rec < 1 or duration <= 0 or data_bytes < n_rec * per_record * width:
        raise source_error(
            path,
            f"truncated or empty: {data_bytes} data bytes, the header promises "
            f"{n_rec} record(s) of {per_record * width} bytes",
        )
    body = np.frombuffer(raw, np.uint8, n_rec * per_record * width, head)
    if bdf:
        b = body.reshape(-1, 3).astype(np.int32)
        digital = b[:, 0] | (b[:, 1] << 8) | (b[:, 2] << 16)
        digital = np.where(digital >= 1 << 23, digital - (1 << 24), digital)
    else:
        digital = body.view("<i2")
    records = digital.reshape(n_rec, per_record)
    offsets = np.concatenate([[0], np.cumsum(nsamp)])
    out = []
    for i in range(ns):
        if labels[i] in ("EDF Annotations", "BDF Annotations"):
            continue
        d = records[:, offsets[i] : offsets[i + 1]].ravel().astype(np.float64)
        drange = dmax[i] - dmin[i]
        cal = (pmax[i] - pmin[i]) / drange if drange and pmax[i] != pmin[i] else 1.0
        values = d * cal + (pmin[i] - dmin[i] * cal)
        out.append(EdfSignal(labels[i], units[i], float(nsamp[i] / duration), values))
    return out


# -- recordings ---------------------------------------------------------------------------------


def _tsv(path: Path) -> pd.DataFrame:
    try:
        return pd.read_csv(path, sep="\t", keep_default_na=False, dtype=str)
    except (OSError, ValueError, UnicodeDecodeError) as exc:
        raise source_error(path, f"not a readable TSV ({exc})") from None


def _json(path: Path) -> dict:
    try:
        value = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, UnicodeDecodeError) as exc:
        raise source_error(path, f"not a readable JSON sidecar ({exc})") from None
    if not isinstance(value, dict):
        raise source_error(path, "not a JSON object")
    return value


def _companion(data: Path, suffix: str) -> Path:
    """The sidecar beside a data file: ``..._emg.edf`` -> ``..._channels.tsv``."""
    stem = re.sub(r"_[A-Za-z0-9]+\.[A-Za-z0-9.]+$", "", data.name)
    return data.with_name(f"{stem}{suffix}")


def _rate(sidecar: dict, path: Path) -> float:
    rate = sidecar.get("SamplingFrequency")
    if (
        isinstance(rate, bool)
        or not isinstance(rate, (int, float))
        or not (math.isfinite(rate) and rate > 0)
    ):
        raise source_error(path, f"SamplingFrequency {rate!r} is not a positive number")
    return float(rate)


def read_emg(path: Path, cfg: dict) -> Part:
    """The EMG channels of one ``*_emg.edf|bdf`` as ``/emg/raw`` (V) and its device."""
    chans = _tsv(_companion(path, "_channels.tsv"))
    sidecar = _json(_companion(path, "_emg.json"))
    if not {"name", "type", "units"} <= set(chans.columns):
        raise source_error(_companion(path, "_channels.tsv"), "needs name, type, units columns")
    signals = {s.label: s for s in read_edf(path)}
    part = Part(path, "bids")
    picked = []
    for row in chans.itertuples():
        if row.type.upper() != "EMG":
            part.unmapped.append(f"{row.name} ({row.type})")
            continue
        sig = signals.get(row.name)
        if sig is None:
            raise source_error(path, f"channels.tsv names {row.name!r}, the EDF has no such signal")
        edf_gain, tsv_gain = EDF_GAIN.get(sig.unit), TSV_GAIN.get(row.units)
        choice = cfg.get("emg_units")
        if choice is None and edf_gain != tsv_gain:
            raise source_error(
                path,
                f"channel {row.name}: channels.tsv gives {row.units!r}, the EDF header "
                f'{sig.unit!r}; say which holds with bids.emg_units = "edf" or "channels"',
            )
        gain = tsv_gain if choice == "channels" else edf_gain
        if gain is None:
            raise source_error(path, f"EMG channel {row.name}: unit {sig.unit!r} is not a voltage")
        picked.append((cfg["channels"].get(row.name, row.name), sig, gain))
    if not picked:
        raise source_error(path, "channels.tsv types no channel EMG")
    rates = {s.rate_hz for _, s, _ in picked}
    n = {s.values.size for _, s, _ in picked}
    if len(rates) > 1 or len(n) > 1:
        raise source_error(path, f"EMG channels at several rates {sorted(rates)} Hz")
    rate = rates.pop()
    if abs(rate - _rate(sidecar, path)) > 1e-6 * rate:
        raise source_error(
            path, f"the EDF header gives {rate:g} Hz, emg.json {sidecar['SamplingFrequency']} Hz"
        )
    data = np.column_stack([s.values * g for _, s, g in picked]).astype(np.float32)
    names = tuple(name for name, _, _ in picked)
    t = np.arange(data.shape[0]) / rate
    part.topics.append(Topic("emg", "/emg/raw", "emg", names, ("V",) * len(names), rate, t, data))
    part.devices["emg"] = {
        "model": str(sidecar.get("ManufacturersModelName") or sidecar.get("Manufacturer", "n/a")),
        "serial": str(sidecar.get("DeviceSerialNumber", "n/a")),
        "nominal_rate_hz": rate,
    }
    return part


def _safe(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_-]+", "-", text).strip("-") or "point"


def read_motion(path: Path, cfg: dict) -> Part:
    """One ``*_tracksys-T_motion.tsv``: a topic per tracked point, device T."""
    chans = _tsv(_companion(path, "_channels.tsv"))
    sidecar = _json(_companion(path, "_motion.json"))
    need = {"name", "type", "units"}
    if not need <= set(chans.columns):
        raise source_error(_companion(path, "_channels.tsv"), "needs name, type, units columns")
    rate = _rate(sidecar, path)
    try:
        table = pd.read_csv(
            path, sep="\t", header=None, na_values=["n/a"], keep_default_na=False, dtype=np.float64
        ).to_numpy()
    except (OSError, ValueError, UnicodeDecodeError) as exc:
        raise source_error(
            path, f"not a TSV of numbers ({(str(exc).splitlines() or [''])[0]})"
        ) from None
    if table.shape[1] != len(chans):
        raise source_error(path, f"{table.shape[1]} columns, channels.tsv lists {len(chans)}")
    device = entities(path).get("tracksys", "motion")
    types = chans["type"].str.upper().to_numpy()
    latency = np.flatnonzero(types == "LATENCY")
    if latency.size:
        unit = chans["units"].iloc[latency[0]]
        scale = {"s": 1.0, "ms": 1e-3}.get(unit)
        if scale is None:
            raise source_error(path, f"LATENCY unit {unit!r} (s or ms)")
        t = table[:, latency[0]] * scale
    else:
        t = np.arange(table.shape[0]) / rate
    points = chans["tracked_point"] if "tracked_point" in chans.columns else chans["name"]
    part = Part(path, "bids")
    for point in dict.fromkeys(points[types != "LATENCY"]):
        cols = np.flatnonzero((points.to_numpy() == point) & (types != "LATENCY"))
        rows = chans.iloc[cols]
        comps = list(rows["component"]) if "component" in rows.columns else []
        names = (
            comps
            if comps and "n/a" not in comps and len(set(comps)) == len(comps)
            else list(rows["name"])
        )
        values, units = table[:, cols].copy(), []
        for j, (kind, unit) in enumerate(zip(rows["type"].str.upper(), rows["units"], strict=True)):
            if kind == "POS" and unit in LENGTH_TO_M:
                values[:, j] *= LENGTH_TO_M[unit]
                unit = "m"
            units.append(unit if unit != "n/a" else "1")
        topic = f"/motion/{_safe(device)}/{_safe(point)}"
        valid = np.all(np.isfinite(values), axis=1)
        names = tuple(cfg["channels"].get(c, c) for c in names)
        part.topics.append(
            Topic(
                device, topic, "emg", names, tuple(units), rate, t, values.astype(np.float32), valid
            )
        )
    part.devices[device] = {
        "model": str(sidecar.get("TrackingSystemName") or sidecar.get("Manufacturer", "n/a")),
        "serial": str(sidecar.get("DeviceSerialNumber", "n/a")),
        "nominal_rate_hz": rate,
    }
    return part


def read_events(path: Path) -> Part:
    """A BIDS ``*_events.tsv`` as a marker topic: trial_type (and value) at each onset (s)."""
    frame = _tsv(path)
    if "onset" not in frame.columns:
        raise source_error(path, "no onset column")
    onset = pd.to_numeric(frame["onset"], errors="coerce").to_numpy(np.float64)
    if not np.isfinite(onset).all():
        raise source_error(path, "onset values that are not numbers")
    label = (
        frame["trial_type"] if "trial_type" in frame.columns else pd.Series(["event"] * len(frame))
    )
    if "value" in frame.columns:
        label = label + " " + frame["value"]
    order = np.argsort(onset, kind="stable")
    text = label.to_numpy(dtype=object)[order][:, None]
    part = Part(path, "bids")
    part.topics.append(
        Topic("bids", "/markers/bids-events", "marker", ("text",), ("",), None, onset[order], text)
    )
    return part


# -- the dataset --------------------------------------------------------------------------------


def _data_files(root: Path, report: Report) -> list[tuple[str, Path]]:
    """(datatype, file) of every EMG and motion data file; a line for each other data file."""
    files = []
    for path in sorted(root.glob("sub-*/**/*")):
        if not path.is_file() or path.name.endswith(SIDECAR_SUFFIXES):
            continue
        datatype = path.parent.name
        if datatype in DATA_SUFFIXES and path.name.endswith(DATA_SUFFIXES[datatype]):
            files.append((datatype, path))
        elif not path.name.startswith("."):
            report(f"{path}: not imported ({datatype} data; exocompat reads emg and motion)", False)
    return files


def import_foreign_dataset(
    root: Path,
    study: Path,
    map_path: str | Path | None = None,
    *,
    allow_missing: bool = False,
    report: Report | None = None,
) -> list[Path]:
    """Import a BIDS dataset of other software into the new study folder ``study``.

    Returns the recordings written; ``report(line, ok)`` gets one line per data file. SourceError
    when no trial could be imported.
    """
    say: Report = report or (lambda line, ok: None)
    cfg = load_bids_map(map_path)
    protocol, ref = study_protocol(study, DEFAULT_PROTOCOL)
    trials: dict[tuple[TrialId, int], list[tuple[Path, Part]]] = {}
    readers = {"emg": read_emg, "motion": read_motion}
    for datatype, path in _data_files(root, say):
        try:
            key = trial_of(entities(path), cfg, path)
            part = readers[datatype](path, cfg)
        except ExocompatError as exc:
            say(str(exc), False)
            continue
        trials.setdefault(key, []).append((path, part))
    written = []
    for (trial, run), items in sorted(trials.items(), key=lambda kv: (kv[0][0].label, kv[0][1])):
        parts = [p for _, p in items]
        events = _events_file(items[0][0])
        if events is not None:
            try:
                parts.append(read_events(events))
            except ExocompatError as exc:
                say(str(exc), False)
        problems = trial_problems(protocol, trial, run)  # the rule of every other entry
        if problems:
            for path, _ in items:
                rules = "; ".join(f"{k}: {rule}" for k, rule in problems.items())
                say(f"{path}: its trial labels break the label rule ({rules})", False)
            continue
        out = trial_path(study, trial, run)
        try:
            check_inside(study, out)
        except ExocompatError as exc:
            for path, _ in items:
                say(f"{path}: {exc}", False)
            continue
        info = trial_metadata(trial, run, protocol, imported="true")
        try:
            out.parent.mkdir(parents=True, exist_ok=True)
            required = () if allow_missing else required_topics(protocol, trial)
            write_trial(out, info, parts, required)
            add_subject(study, trial.subject, ref)
        except ExocompatError as exc:
            for path, _ in items:
                say(f"{path}: {exc}", False)
            continue
        written.append(out)
        for path, part in items:
            names = ", ".join(t.topic for t in part.topics)
            unmapped = f"; unmapped: {', '.join(part.unmapped)}" if part.unmapped else ""
            say(f"{path} -> {out.name} ({names}){unmapped}", True)
    if not written:
        raise SourceError(f"{root}: no EMG or motion recording could be imported")
    return written


def _events_file(data: Path) -> Path | None:
    """The events file of a recording: beside it, or at the subject/session level."""
    stem = re.sub(r"_tracksys-[A-Za-z0-9]+", "", _companion(data, "").name)
    for folder in (data.parent, data.parent.parent):
        path = folder / f"{stem}_events.tsv"
        if path.is_file():
            return path
    return None
