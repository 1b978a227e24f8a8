"""Frames per second through valemu's bus layer against raw python-can, in one run.

Peers, all on the in-process `virtual` interface, one thread:

- raw:       python-can `Bus.send` + `Bus.recv(timeout=0)` for each frame sent, of a
             plain `can.Message` (what any python-can user sends)
- transport: valemu `send` + `drain` of the `valemu.bus.Frame` the codec makes
- codec:     `Codec.encode` + `send` + `drain` + `Codec.decode`, the voltage wandering
             over 41 half-millivolt steps as the rig's noise does

Each is timed in lockstep batches of B frames (send B, then drain), best of
several repeats. Prints frames/s and the ratio to raw; exits 0.

    .venv/bin/python bench/bus.py [--frames N] [--repeats R]
"""

from __future__ import annotations

import argparse
import time

import can

from valemu.bus import Codec, drain, open_bus, send


def _pair(name: str, via_valemu: bool):
    if via_valemu:
        return open_bus(f"virtual:{name}"), open_bus(f"virtual:{name}")
    # the same options open_bus uses, so the comparison is of the layer alone
    mk = lambda: can.Bus(
        interface="virtual", channel=name, ignore_config=True, preserve_timestamps=True
    )
    return mk(), mk()


def plain(msg: can.Message) -> can.Message:
    """`msg` as a plain `can.Message`, deep-copied the way python-can does by default."""
    return can.Message(timestamp=msg.timestamp, arbitration_id=msg.arbitration_id,
                       is_extended_id=msg.is_extended_id, data=bytes(msg.data), is_rx=False)  # fmt: skip


def run_raw(frames: int, batch: int, msg: can.Message) -> float:
    a, b = _pair("bench_raw", False)
    msg = plain(msg)
    try:
        t0 = time.perf_counter()
        for _ in range(frames // batch):
            for _ in range(batch):
                a.send(msg)
            for _ in range(batch):
                b.recv(timeout=0)
        dt = time.perf_counter() - t0
    finally:
        a.shutdown()
        b.shutdown()
    return (frames // batch) * batch / dt


def run_transport(frames: int, batch: int, msg: can.Message) -> float:
    a, b = _pair("bench_transport", True)
    got = 0
    try:
        t0 = time.perf_counter()
        for _ in range(frames // batch):
            for _ in range(batch):
                send(a, msg)
            got += len(drain(b))
        dt = time.perf_counter() - t0
    finally:
        a.shutdown()
        b.shutdown()
    assert got == (frames // batch) * batch
    return got / dt


def run_codec(frames: int, batch: int, codec: Codec) -> float:
    a, b = _pair("bench_codec", True)
    got = 0
    try:
        t0 = time.perf_counter()
        for k in range(frames // batch):
            for i in range(batch):
                noise_v = 0.0005 * ((k * batch + i) * 17 % 41 - 20)
                send(a, codec.encode("FORCE_ERROR", k * 0.001, ch0_v=2.7 + noise_v, ch1_v=-0.5,
                                     ch2_v=0.0))  # fmt: skip
            for msg in drain(b):
                codec.decode(msg)
                got += 1
        dt = time.perf_counter() - t0
    finally:
        a.shutdown()
        b.shutdown()
    assert got == (frames // batch) * batch
    return got / dt


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=50_000)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    codec = Codec()
    msg = codec.encode("FORCE_ERROR", 0.0, ch0_v=2.7, ch1_v=-0.5, ch2_v=0.0)
    print(
        f"python-can {can.__version__}, virtual bus, {args.frames} frames, best of {args.repeats}"
    )
    print(
        f"{'batch':>5} {'raw f/s':>10} {'transport f/s':>14} {'ratio':>6} {'codec f/s':>10} {'ratio':>6}"
    )
    for batch in (1, 3, 10):
        raw = tr = cd = 0.0
        for _ in range(args.repeats):  # interleaved, so machine load hits every peer alike
            raw = max(raw, run_raw(args.frames, batch, msg))
            tr = max(tr, run_transport(args.frames, batch, msg))
            cd = max(cd, run_codec(args.frames // 4, batch, codec))
        print(f"{batch:>5} {raw:>10.0f} {tr:>14.0f} {tr / raw:>6.2f} {cd:>10.0f} {cd / raw:>6.2f}")
    print("transport target: ratio >= 0.8 (batch 3 = one rig period: FORCE_ERROR + a pose pair)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
