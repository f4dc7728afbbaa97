"""Play a recorded trial back in real time (or N times faster), printing per-stream progress.

Every stream of the file is released at its recorded log times, as the recorder received it.
With --foxglove (needs the ``foxglove-sdk`` package: extra ``viewer``) the messages are also
published on a Foxglove WebSocket server, so Foxglove shows the trial live at ws://HOST:PORT,
with the derived channels of ``exocompat view`` (robot links, tracker frames, GH, CoR, plots;
docs/view.md) when the file is a task trial beside its subject's calib and cor trials.

Exit codes: 0 played; 1 the file is unfinished (played what could be recovered) or unreadable;
2 usage error (a missing file, a --speed that is not a finite number > 0).
"""

from __future__ import annotations

import math
import os
import sys
import time

from pipeline.core.errors import UsageError

HELP = "play a recorded trial back in real time or --speed N, printing per-stream progress"


def add_arguments(parser) -> None:
    parser.add_argument("file", help="trial recording (.mcap)")
    parser.add_argument("--speed", type=float, default=1.0, help="playback speed (1 = real time)")
    parser.add_argument("--quiet", action="store_true", help="print only the summary")
    parser.add_argument(
        "--foxglove", action="store_true", help="publish on a Foxglove WebSocket server"
    )
    parser.add_argument("--host", default="127.0.0.1", help="Foxglove server address")
    parser.add_argument("--port", type=int, default=8765, help="Foxglove server port")


def run(args) -> int:
    from pipeline.acquisition.device import import_driver
    from pipeline.kinds.shoulder.replay import replay_devices
    from pipeline.recording.schema import file_descriptor_set

    if not (args.speed > 0 and math.isfinite(args.speed)):
        raise UsageError(f"--speed must be a finite number > 0, got {args.speed:g}")
    if not os.path.lexists(args.file):
        raise UsageError(f"{args.file}: no such file")
    devices, ft = replay_devices(args.file, speed=args.speed)
    publish = None
    server = None
    if args.foxglove:
        fox = import_driver("foxglove", "foxglove", "viewer", "foxglove-sdk")
        server = fox.start_server(host=args.host, port=args.port, name="exocompat replay")
        fds = file_descriptor_set()
        channels = {
            topic: fox.Channel(
                topic,
                message_encoding="protobuf",
                schema=fox.Schema(name=ft.schema_names[topic], encoding="protobuf", data=fds),
            )
            for topic in ft.streams
        }
        payload = {
            (topic, b.sequence): raw
            for topic in ft.streams
            for b, raw in zip(ft.blocks[topic], ft.payloads[topic], strict=True)
        }

        from pipeline.kinds.shoulder.view.live import live_view

        derived = live_view(
            ft,
            {topic: info.channels for topic, info in ft.streams.items()},
            warn=lambda line: print(f"replay: {line}", file=sys.stderr),
        )

        def publish(block, t0):
            raw = payload.get((block.topic, block.sequence))
            wall_s = (block.host_time_s - t0) * args.speed
            if raw is not None:
                channels[block.topic].log(raw, log_time=max(0, round(wall_s * 1e9)))
            if derived is not None:
                derived.feed(block, wall_s)

        port = getattr(server, "port", args.port)
        print(f"replay: Foxglove server on ws://{args.host}:{port}", file=sys.stderr)
    counts = {topic: 0 for topic in ft.streams}
    totals = {topic: sum(b.time_s.size for b in ft.blocks[topic]) for topic in ft.streams}
    t0 = time.monotonic()
    for d in devices:
        d.start()
    last = t0
    try:
        while not all(d.finished for d in devices):
            for d in devices:
                for block in d.read(0.02):
                    counts[block.topic] += block.n_samples
                    if publish is not None:
                        publish(block, t0)
            now = time.monotonic()
            if not args.quiet and now - last >= 1.0:
                _progress(counts, totals, (now - t0) * args.speed)
                last = now
    finally:
        for d in devices:
            d.close()
        if server is not None:
            server.stop()
    _progress(counts, totals, (time.monotonic() - t0) * args.speed, final=True)
    if ft.recovered:
        print(
            f"replay: {args.file}: unfinished recording, replayed what was recovered",
            file=sys.stderr,
        )
        return 1
    return 0


def _progress(counts, totals, elapsed_s: float, final: bool = False) -> None:
    head = "replay: done" if final else "replay:"
    parts = " | ".join(
        f"{t} {counts[t]}/{totals[t]} ({100 * counts[t] / totals[t] if totals[t] else 100:.0f} %)"
        for t in sorted(counts)
    )
    print(f"{head} {elapsed_s:.1f} s | {parts}", file=sys.stderr, flush=True)
