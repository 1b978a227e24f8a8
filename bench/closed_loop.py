"""Benchmark: the closed loop in virtual time, and frames through valemu's bus layer.

1. The real-time factor of the default scenario (programs/force_override.v2
   with programs/force_override.scenario.toml on devices/puma560_1dof.toml):
   controller seconds simulated per wall-clock second, for the whole closed
   loop (interpreter, arm, pose frames, rig node, converter, traces), with
   the trace written as `make demo` writes it and with no trace. Target:
   at least 200x real time.
2. Frames per second through valemu's bus layer (open_bus, send, drain)
   against raw python-can `virtual` send/recv in the same run. Target: at
   least 0.8 of raw python-can.
"""

from __future__ import annotations

import io
import os
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.dirname(HERE))

from bus import run_raw, run_transport  # noqa: E402

from valemu.bus import Codec  # noqa: E402
from valemu.lang import load_file  # noqa: E402
from valemu.sim import load_bench, load_scenario  # noqa: E402
from valemu.sim.bench import ROOT  # noqa: E402
from valemu.sim.session import RunOptions, Session  # noqa: E402


def realtime_factor(trace: bool) -> tuple[float, float]:
    module = load_file(os.path.join(ROOT, "programs", "force_override.v2"))
    bench = load_bench(None)
    scenario = load_scenario(os.path.join(ROOT, "programs", "force_override.scenario.toml"))
    best = float("inf")
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(3):
            opts = RunOptions(trace_path=os.path.join(tmp, "t.jsonl") if trace else None)
            session = Session(module, bench, scenario, opts, io.StringIO())
            t0 = time.perf_counter()
            result = session.run()
            best = min(best, time.perf_counter() - t0)
    return result.t_end_s, best


def frame_floor_s_per_sim_s(adc_hz: float = 200.0) -> float:
    """What the FORCE_ERROR frames of one simulated second cost by themselves.

    The rig must send one per conversion (200 Hz in the paper); each goes
    through cantools (clamp, encode, decode) and python-can's virtual bus
    (send deep-copies the message into the receiver's queue). Nothing else
    of the loop is counted: this is the ceiling any implementation on this
    stack meets.
    """
    from valemu.bus import drain, open_bus

    codec = Codec()
    a, b = open_bus("virtual:floor"), open_bus("virtual:floor")
    n = 20_000
    try:
        t0 = time.perf_counter()
        for i in range(n):
            sig = codec.clamp("FORCE_ERROR", ch0_v=2.7, ch1_v=0.0, ch2_v=0.0)
            a.send(codec.encode("FORCE_ERROR", i * 0.005, **sig))
            for msg in drain(b):
                codec.decode(msg)
        per_frame = (time.perf_counter() - t0) / n
    finally:
        a.shutdown()
        b.shutdown()
    return per_frame * adc_hz


def main() -> int:
    for trace in (True, False):
        sim_s, wall_s = realtime_factor(trace)
        rtf = sim_s / wall_s
        print(
            f"closed loop: {sim_s:.1f} s of the default scenario in {wall_s * 1000:.0f} ms "
            f"({'with' if trace else 'no'} trace): {rtf:.0f}x real time (target >= 200x) "
            f"{'OK' if rtf >= 200 else 'UNDER TARGET'}"
        )
    floor = frame_floor_s_per_sim_s()
    print(
        f"closed loop: floor: the 200 FORCE_ERROR frames of one simulated second cost {floor * 1000:.1f} ms "
        f"through cantools and python-can virtual alone: at most {1 / floor:.0f}x real time on this stack"
    )
    codec = Codec()
    msg = codec.encode("FORCE_ERROR", 0.0, ch0_v=2.7, ch1_v=-0.5, ch2_v=0.0)
    raw = layer = 0.0
    for _ in range(5):
        raw = max(raw, run_raw(30_000, 3, msg))
        layer = max(layer, run_transport(30_000, 3, msg))
    ratio = layer / raw
    print(
        f"closed loop: bus layer {layer:.0f} frames/s, raw python-can virtual {raw:.0f} frames/s: "
        f"ratio {ratio:.2f} (target >= 0.8) {'OK' if ratio >= 0.8 else 'UNDER TARGET'}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
