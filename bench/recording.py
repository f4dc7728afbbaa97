"""Benchmark the recording format: write/read throughput, JSON baseline, read memory, block length.

Plain script: ``.venv/bin/python bench/recording.py [--runs N] [--trials N]``. It writes one
subject's worth of trials (default 12 trials of 60 s: robot 100 Hz, 3 tracker sensors 40 Hz,
5-channel EMG and the digital input at 1 kHz, trigger edges), reads them back, does the same
with a JSON encoding of the same arrays in the same run, and prints medians over the runs.
"Values" count one number per sample and channel (times not counted); EMG values per second
divide the EMG values by the time to load the whole file, so they are conservative.

First, ``load_recording`` beside two baselines on the same files, interleaved, in CPU time of
this process (the machine is shared), with the load average: the floor (read the file and
zstd-decompress its chunks, nothing else) and the standard route (the ``mcap`` package's reader
with the generated protobuf classes, building each stream's time and value arrays; no checks).
The target is load_recording <= 1.5x the floor.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import struct
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np
import zstandard

from pipeline.recording import sample
from pipeline.recording.proto import exocompat_recording_pb2 as pb2
from pipeline.recording.reader import load_recording
from pipeline.recording.schema import JOINT_CHANNELS, POSE_CHANNELS


def n_values(arrays: dict) -> int:
    return sum(np.asarray(s["data"]).size for s in arrays.values())


def write_json(path: Path, arrays: dict) -> None:
    doc = {
        "trial": sample.TRIAL,
        "devices": sample.devices(),
        "streams": {
            topic: {
                "kind": s["kind"],
                "time_s": s["time_s"].tolist(),
                "data": np.asarray(s["data"]).tolist(),
                "valid": None if s.get("valid") is None else s["valid"].tolist(),
            }
            for topic, s in arrays.items()
        },
    }
    with open(path, "w") as f:
        json.dump(doc, f)


def read_json(path: Path) -> dict:
    with open(path) as f:
        doc = json.load(f)
    out = {}
    for topic, s in doc["streams"].items():
        dtype = np.float32 if s["kind"] == "emg" else np.float64
        out[topic] = (
            np.asarray(s["time_s"], dtype=np.float64),
            np.asarray(s["data"], dtype=dtype),
            None if s["valid"] is None else np.asarray(s["valid"], dtype=bool),
        )
    return out


def timed(fn, *args, **kwargs) -> float:
    t0 = time.perf_counter()
    fn(*args, **kwargs)
    return time.perf_counter() - t0


def write_all(paths, trials, writer) -> None:
    for path, arrays in zip(paths, trials, strict=True):
        writer(path, arrays)


def read_all(paths, reader) -> None:
    for path in paths:
        reader(path)


_CHUNK_HEAD = struct.Struct("<BQQQQI")  # opcode, record length, start, end, size, crc


def chunk_offsets(path: Path) -> list[int]:
    """Byte offsets of the file's chunk records, from its summary (not timed)."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        return [c.chunk_start_offset for c in make_reader(f).get_summary().chunk_indexes]


def floor_load(path: Path, offsets: list[int]) -> int:
    """The least a reader must do: read the file, decompress every chunk; bytes out."""
    with open(path, "rb") as f:
        buf = f.read()
    out = 0
    for pos in offsets:
        *_, size, _crc = _CHUNK_HEAD.unpack_from(buf, pos)
        p = pos + _CHUNK_HEAD.size
        (n,) = struct.unpack_from("<I", buf, p)
        p += 4 + n  # compression name
        (length,) = struct.unpack_from("<Q", buf, p)
        data = memoryview(buf)[p + 8 : p + 8 + length]
        out += len(zstandard.ZstdDecompressor().decompress(data, max_output_size=size))
    return out


#: Repeated value fields of each block type, in the reader's column order.
_VALUES = {"JointsBlock": JOINT_CHANNELS, "PoseBlock": POSE_CHANNELS}


def standard_load(path: Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """The route a user of the ``mcap`` package takes: its reader, the protobuf classes, and
    each stream's (time_s (n,), values (n, c)) concatenated from its blocks; no checks."""
    from mcap.reader import make_reader

    parts: dict[str, tuple[list, list]] = {}
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            name = schema.name.rsplit(".", 1)[-1]
            block = getattr(pb2, name).FromString(message.data)
            times, values = parts.setdefault(channel.topic, ([], []))
            if name in ("TriggerEvent", "MarkerEvent"):
                times.append(np.array([block.time_s]))
                continue
            n = len(block.time_s)
            if n:
                times.append(np.asarray(block.time_s))
            if name in _VALUES:
                cols = [np.asarray(getattr(block, c)) for c in _VALUES[name]]
                n = n or len(cols[0])
                values.append(np.stack(cols, axis=1))
            else:
                flat = block.samples if name == "EmgBlock" else block.levels
                dtype = np.float32 if name == "EmgBlock" else np.uint32
                data = np.asarray(flat, dtype=dtype).reshape(-1, len(block.channel_names))
                n = n or len(data)
                values.append(data)
            if not len(block.time_s):
                times.append(block.t0_s + block.period_s * np.arange(n))
    return {
        topic: (np.concatenate(t), np.concatenate(v) if v else np.empty((0, 0)))
        for topic, (t, v) in parts.items()
    }


def same_arrays(path: Path) -> bool:
    """True when the standard route's arrays equal load_recording's (times; values of the
    samples the device did not mark missing)."""
    rec, std = load_recording(path), standard_load(path)
    for topic, (t, v) in std.items():
        s = rec.streams[topic]
        ok = np.ones(len(t), bool) if s.valid is None else s.valid  # the reader NaNs the rest
        if not np.array_equal(s.time_s, t) or (v.size and not np.array_equal(s.data[ok], v[ok])):
            return False
    return set(std) == set(rec.streams)


def baselines(paths: list[Path], runs: int) -> None:
    """load_recording beside the floor and the standard route, interleaved, CPU time."""
    offsets = {p: chunk_offsets(p) for p in paths}
    routes = {
        "floor (read + zstd)": lambda: [floor_load(p, offsets[p]) for p in paths],
        "load_recording": lambda: [load_recording(p) for p in paths],
        "mcap + protobuf": lambda: [standard_load(p) for p in paths],
    }
    cpu: dict[str, list[float]] = {k: [] for k in routes}
    load = [os.getloadavg()[0]]
    for _ in range(runs):
        for name, fn in routes.items():
            t0 = time.process_time()
            fn()
            cpu[name].append(time.process_time() - t0)
        load.append(os.getloadavg()[0])
    floor = statistics.median(cpu["floor (read + zstd)"])
    print(
        f"\nloading {len(paths)} files, CPU s (median of {runs} interleaved runs, load "
        f"average {min(load):.1f}-{max(load):.1f} on {os.cpu_count()} cores)"
    )
    for name, times in cpu.items():
        med = statistics.median(times)
        print(f"{name:22s} {med:8.3f} s  {med / floor:5.2f}x the floor")
    ok = all(same_arrays(p) for p in paths[:2])
    print(f"standard route's arrays equal load_recording's: {'yes' if ok else 'NO'} (2 files)")
    print("target: load_recording <= 1.50x the floor")


MEMORY_CHILD = textwrap.dedent(
    """
    import sys, tracemalloc
    from pipeline.recording.reader import load_recording

    def high_water_rss():
        # VmHWM is reset by exec (ru_maxrss is not: it would report the parent's peak).
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) * 1024
        return 0

    base = high_water_rss()
    tracemalloc.start()
    rec = load_recording(sys.argv[1])
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    print(peak, high_water_rss() - base, high_water_rss())
    """
)


def peak_memory(path: Path) -> tuple[int, int, int]:
    """(tracemalloc peak, high-water RSS growth, high-water RSS) in bytes loading ``path``."""
    out = subprocess.run(
        [sys.executable, "-c", MEMORY_CHILD, str(path)],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.split()
    return int(out[0]), int(out[1]), int(out[2])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--trials", type=int, default=12)
    parser.add_argument("--duration", type=float, default=60.0, help="s per trial")
    parser.add_argument(
        "--baselines-only", action="store_true", help="only load_recording beside its baselines"
    )
    args = parser.parse_args()

    trials = [sample.streams(duration_s=args.duration, seed=i) for i in range(args.trials)]
    values = sum(n_values(a) for a in trials)
    emg_values = sum(a["/emg/raw"]["data"].size for a in trials)
    minutes = args.trials * args.duration / 60
    print(
        f"data: {args.trials} trials x {args.duration:g} s = {minutes:g} min, "
        f"{values / 1e6:.2f} M values ({emg_values / 1e6:.2f} M EMG values)"
    )

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        mcaps = [tmp / f"t{i}.mcap" for i in range(args.trials)]
        jsons = [tmp / f"t{i}.json" for i in range(args.trials)]
        write_all(mcaps, trials, sample.write)
        baselines(mcaps, max(args.runs, 5))
        if args.baselines_only:
            return
        res: dict[str, list[float]] = {k: [] for k in ("mw", "mr", "jw", "jr")}
        for _ in range(args.runs):
            res["mw"].append(timed(write_all, mcaps, trials, sample.write))
            res["mr"].append(timed(read_all, mcaps, load_recording))
            res["jw"].append(timed(write_all, jsons, trials, write_json))
            res["jr"].append(timed(read_all, jsons, read_json))
        med = {k: statistics.median(v) for k, v in res.items()}
        size_m = sum(p.stat().st_size for p in mcaps)
        size_j = sum(p.stat().st_size for p in jsons)
        print(f"\nmedian of {args.runs} runs          MCAP            JSON       MCAP/JSON")
        print(
            f"write s                 {med['mw']:>8.3f}        {med['jw']:>8.3f}    "
            f"{med['jw'] / med['mw']:>6.1f}x faster"
        )
        print(
            f"read s                  {med['mr']:>8.3f}        {med['jr']:>8.3f}    "
            f"{med['jr'] / med['mr']:>6.1f}x faster"
        )
        print(
            f"write M values/s        {values / med['mw'] / 1e6:>8.2f}        "
            f"{values / med['jw'] / 1e6:>8.2f}"
        )
        print(
            f"read M values/s         {values / med['mr'] / 1e6:>8.2f}        "
            f"{values / med['jr'] / 1e6:>8.2f}"
        )
        print(
            f"read M EMG values/s     {emg_values / med['mr'] / 1e6:>8.2f}        "
            f"{emg_values / med['jr'] / 1e6:>8.2f}"
        )
        print(
            f"size MB                 {size_m / 1e6:>8.1f}        {size_j / 1e6:>8.1f}    "
            f"{size_j / size_m:>6.1f}x smaller"
        )

        # Peak memory while loading one 60 s trial in a fresh process.
        one = tmp / "one.mcap"
        sample.write(one, sample.streams(duration_s=60.0, seed=99))
        peaks = [peak_memory(one) for _ in range(args.runs)]
        print(
            f"\nload one 60 s trial ({one.stat().st_size / 1e6:.1f} MB file): "
            f"tracemalloc peak {statistics.median(p[0] for p in peaks) / 1e6:.1f} MB, "
            f"RSS high-water growth {statistics.median(p[1] for p in peaks) / 1e6:.1f} MB "
            f"(process high-water RSS {statistics.median(p[2] for p in peaks) / 1e6:.1f} MB)"
        )

        # EMG alone: the decoding rate of the EMG stream without the other topics.
        emg_only = {"/emg/raw": sample.streams(duration_s=60.0, seed=97)["/emg/raw"]}
        path = tmp / "emg.mcap"
        sample.write(path, emg_only)
        r = statistics.median(timed(load_recording, path) for _ in range(7))
        print(
            f"EMG-only 60 s file: read {r * 1e3:.1f} ms, "
            f"{emg_only['/emg/raw']['data'].size / r / 1e6:.1f} M EMG values/s"
        )

        # Block length: file size and read time of one 60 s trial.
        print("\nblock_s   messages  file MB   read ms (median)   write ms (median)")
        arrays = sample.streams(duration_s=60.0, seed=98)
        for block_s in (0.02, 0.05, 0.1, 0.2):
            path = tmp / f"block{block_s}.mcap"
            w = [timed(sample.write, path, arrays, block_s=block_s) for _ in range(3)]
            r = [timed(load_recording, path) for _ in range(5)]
            msgs = sum(s.n_messages for s in load_recording(path).streams.values())
            print(
                f"{block_s:<8g} {msgs:>9} {path.stat().st_size / 1e6:>8.2f} "
                f"{statistics.median(r) * 1e3:>13.1f} {statistics.median(w) * 1e3:>18.1f}"
            )


if __name__ == "__main__":
    main()
