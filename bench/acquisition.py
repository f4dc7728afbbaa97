"""How fast can the recorder take the three simulated devices (robot, Aurora, EMG)?

Records one HIL task trial (about 70 s: robot 100 Hz + trigger, 3 sensors at 40 Hz, 5 EMG
channels + digital at 1 kHz) from ``sim`` devices at increasing ``speed`` and reports, per speed,
the dropped blocks, the worst lag of a block behind its due time, the wall time against the
ideal (duration / speed) and the CPU used. The highest sustained speed-up is the highest speed
with no dropped block that also kept pace (wall time within 10 % + 50 ms of the ideal).

Run: ``.venv/bin/python bench/acquisition.py [--speeds 20,50,100,...]``
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from pipeline.acquisition.recorder import Recorder
from pipeline.config.layout import TrialId
from pipeline.kinds import load_protocol
from pipeline.kinds.shoulder.sim import sim_devices

TRIAL = TrialId("sub-01", "abd-frontal", "unlocked")


def one(protocol, speed: float, out: Path) -> dict:
    devices, tags = sim_devices(protocol, TRIAL, speed=speed)
    meta = {
        "subject": TRIAL.subject,
        "condition": TRIAL.condition,
        "task": TRIAL.task,
        "run": "1",
        "protocol": protocol.name,
        "protocol_version": protocol.version,
        **tags,
    }
    duration = max(b.release_s for d in devices for b in d.blocks) - min(
        b.release_s for d in devices for b in d.blocks
    )
    res = Recorder(out, devices, trial=meta, time_scale=speed).run(handle_sigint=False)
    ideal = duration / speed
    return {
        "speed": speed,
        "dropped": res.dropped,
        "lag_ms": 1000 * max(d.max_lag_s for d in devices),
        "wall_s": res.wall_s,
        "ideal_s": ideal,
        "cpu_s": res.cpu_s,
        "cpu_pct": 100 * res.cpu_s / res.wall_s,
        "kept_pace": res.wall_s <= 1.1 * ideal + 0.05,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--speeds", default="10,25,50,100,200,400,800,1600")
    args = ap.parse_args()
    protocol = load_protocol("nesm-gamma")
    rows = []
    print(f"{'speed':>7} {'dropped':>8} {'max lag ms':>11} {'wall s':>8} {'ideal s':>8} "
          f"{'CPU s':>7} {'CPU %':>6}")  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        for i, s in enumerate(float(x) for x in args.speeds.split(",")):
            r = one(protocol, s, Path(tmp) / f"t{i}.mcap")
            rows.append(r)
            print(
                f"{r['speed']:7g} {r['dropped']:8d} {r['lag_ms']:11.1f} {r['wall_s']:8.2f} "
                f"{r['ideal_s']:8.2f} {r['cpu_s']:7.2f} {r['cpu_pct']:6.0f}"
                + ("" if r["kept_pace"] else "  (fell behind)")
            )
    ok = [r["speed"] for r in rows if r["dropped"] == 0 and r["kept_pace"]]
    best = max(ok) if ok else None
    at = next((r for r in rows if r["speed"] == best), None)
    if at is None:
        print("highest sustained speed-up: none of the speeds tried")
    else:
        print(
            f"highest sustained speed-up without a dropped block: x{best:g} "
            f"(CPU {at['cpu_pct']:.0f} % of one core, {at['cpu_s'] / (at['ideal_s'] * best):.4f}"
            " CPU s per trial second)"
        )


if __name__ == "__main__":
    main()
