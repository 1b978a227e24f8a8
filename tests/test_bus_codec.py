"""The DBC codec: every frame round-trips at its promised resolution; bad frames are errors."""

import can
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from valemu.bus import Codec, FrameError, operator_cmd_signals, tool_pose_frames
from valemu.errors import ValemuError


@pytest.fixture(scope="module")
def codec():
    return Codec()


def test_every_frame_in_the_dbc_is_eight_bytes_with_a_unique_id(codec):
    names = codec.frame_names()
    for required in (
        "TOOL_POS_XY", "TOOL_POS_Z", "FORCE_ERROR", "RIG_STATUS", "RIG_FORCE",
        "RIG_HANDLE", "RIG_FAULT", "OPERATOR_CMD", "SIM_SYNC",
    ):  # fmt: skip
        assert required in names
    ids = [codec.frame_id(n) for n in names]
    assert len(set(ids)) == len(ids)
    assert all(i < 0x800 for i in ids)


@pytest.mark.parametrize(
    "pos",
    [(0.5, -0.25, 0.3), (1.234567, -2.345678, 0.000001), (-8.3, 8.3, -0.000001), (0, 0, 0)],
)
def test_tool_position_round_trips_to_one_micrometre(codec, pos):
    xy, z = tool_pose_frames(codec, 12.3456, 300, pos)
    n1, s1 = codec.decode(xy)
    n2, s2 = codec.decode(z)
    assert (n1, n2) == ("TOOL_POS_XY", "TOOL_POS_Z")
    for got, want in zip((s1["x_m"], s1["y_m"], s2["z_m"]), pos):
        assert abs(got - want) <= 0.5e-6 + 1e-12
    assert s1["seq"] == s2["seq"] == 300 % 256
    assert s2["sim_time_s"] == pytest.approx(12.3456, abs=1e-4)
    assert xy.timestamp == 12.3456


def test_force_error_round_trips_to_half_a_millivolt(codec):
    for v in (2.7, -2.7, 0.00025, -16.384, 16.3835, 1.23456):
        msg = codec.encode("FORCE_ERROR", 0.005, ch0_v=v, ch1_v=-v / 2, ch2_v=0.0)
        _, sig = codec.decode(msg)
        assert abs(sig["ch0_v"] - v) <= 0.25e-3 + 1e-12
        assert abs(sig["ch1_v"] + v / 2) <= 0.25e-3 + 1e-12
        assert set(sig) == {"ch0_v", "ch1_v", "ch2_v"}  # no counter: the latest value is all the ADC needs


def test_rig_status_force_and_handle_round_trip(codec):
    msg = codec.encode(
        "RIG_STATUS", 1.0, contact=1, fault_active=0, toggle_x=-1, toggle_y=0, toggle_z=1,
        seq=7, deflection_m=-0.012345, sim_time_s=1.0,
    )  # fmt: skip
    _, s = codec.decode(msg)
    assert (s["contact"], s["toggle_x"], s["toggle_z"]) == (1, -1, 1)
    assert s["deflection_m"] == pytest.approx(-0.012345, abs=0.5e-6)
    _, f = codec.decode(codec.encode("RIG_FORCE", 1.0, force_x_n=-12.34, force_y_n=0.01,
                                     force_z_n=5000.0, seq=3))  # fmt: skip
    assert f["force_x_n"] == pytest.approx(-12.34, abs=0.005)
    assert f["force_z_n"] == pytest.approx(5000.0, abs=0.005)
    _, h = codec.decode(codec.encode("RIG_HANDLE", 1.0, handle_x_n=1.5, handle_y_n=-2.25,
                                     handle_z_n=0.0, seq=15))  # fmt: skip
    assert h["handle_y_n"] == pytest.approx(-2.25, abs=0.005)


def test_operator_cmd_round_trips(codec):
    msg = codec.encode(
        "OPERATOR_CMD", 0.0, **operator_cmd_signals(257, (1, -1, 0), (10.0, -0.5, 3.21))
    )
    _, s = codec.decode(msg)
    assert (s["toggle_x"], s["toggle_y"], s["toggle_z"], s["seq"]) == (1, -1, 0, 1)
    assert s["handle_z_n"] == pytest.approx(3.21, abs=0.005)


def test_rig_fault_and_sim_sync_round_trip(codec):
    _, s = codec.decode(codec.encode("RIG_FAULT", 2.0, code=1, axis=255, value=123.45,
                                     frame_id=0xFFFF, seq=9))  # fmt: skip
    assert (s["code"], s["axis"], s["frame_id"]) == (1, 255, 0xFFFF)
    assert s["value"] == pytest.approx(123.45, abs=0.005)
    _, s = codec.decode(codec.encode("SIM_SYNC", 3600.000001, sim_time_s=3600.000001, source=1))
    assert s["sim_time_s"] == pytest.approx(3600.000001, abs=1e-6)


def test_encode_names_the_missing_or_out_of_range_signal(codec):
    with pytest.raises(FrameError, match="ch1_v"):
        codec.encode("FORCE_ERROR", 0.0, ch0_v=1.0, ch2_v=0.0)
    with pytest.raises(FrameError, match="FORCE_ERROR"):
        codec.encode("FORCE_ERROR", 0.0, ch0_v=99.0, ch1_v=0.0, ch2_v=0.0)
    with pytest.raises(FrameError, match="NO_SUCH"):
        codec.encode("NO_SUCH", 0.0)


def test_clamp_brings_values_into_range(codec):
    sig = codec.clamp("FORCE_ERROR", ch0_v=99.0, ch1_v=-99.0, ch2_v=float("nan"))
    msg = codec.encode("FORCE_ERROR", 0.0, **sig)
    _, s = codec.decode(msg)
    assert s["ch0_v"] == pytest.approx(16.3835)
    assert s["ch1_v"] == pytest.approx(-16.384)
    assert s["ch2_v"] == 0.0


@pytest.mark.parametrize(
    "msg, match",
    [
        (
            can.Message(arbitration_id=0x7FF, data=bytes(8), is_extended_id=False),
            "unknown CAN id 0x7FF",
        ),
        (
            can.Message(arbitration_id=0x100, data=bytes(8), is_extended_id=True),
            "unknown CAN id 0x100",
        ),
        (can.Message(arbitration_id=0x200, data=bytes(3), is_extended_id=False), "3 data bytes"),
        (
            can.Message(arbitration_id=0x200, is_remote_frame=True, is_extended_id=False),
            "remote frame",
        ),
        (can.Message(arbitration_id=0, is_error_frame=True), "error frame"),
    ],
)
def test_decode_turns_a_malformed_frame_into_a_frame_error(codec, msg, match):
    with pytest.raises(FrameError, match=match) as info:
        codec.decode(msg)
    assert isinstance(info.value, ValemuError)


def test_frame_error_carries_the_can_id(codec):
    with pytest.raises(FrameError) as info:
        codec.decode(can.Message(arbitration_id=0x123, data=bytes(8), is_extended_id=False))
    assert info.value.frame_id == 0x123


def test_memoised_payloads_are_what_cantools_encodes(codec, monkeypatch):
    """The payload memo returns cantools' bytes for every value, on a miss and on a hit."""
    message = codec.db.get_message_by_name("FORCE_ERROR")
    for v in (2.7, 2.70001, 2.7, -0.00024, -0.00026, 16.3835, 2.7):
        for _ in range(2):
            msg = codec.encode("FORCE_ERROR", 0.1, ch0_v=v, ch1_v=0.0, ch2_v=-v / 3)
            want = message.encode({"ch0_v": v, "ch1_v": 0.0, "ch2_v": -v / 3}, scaling=True, strict=True)
            assert bytes(msg.data) == want
    monkeypatch.setattr("valemu.bus.codec._MEMO_LIMIT", 16)
    for seq in range(300):  # far past the memo's size for one frame: it starts again, results unchanged
        xy = codec.encode("TOOL_POS_XY", 0.0, x_m=seq * 1e-6, y_m=0.5, seq=seq % 256)
        want = codec.db.get_message_by_name("TOOL_POS_XY").encode({"x_m": seq * 1e-6, "y_m": 0.5, "seq": seq % 256})
        assert bytes(xy.data) == want
    assert len(codec._plans["TOOL_POS_XY"].payloads) <= 16


def test_encode_clamped_is_encode_of_clamp(codec):
    for sig in ({"ch0_v": 99.0, "ch1_v": -99.0, "ch2_v": float("nan")}, {"ch0_v": 1.0, "ch1_v": 0.5, "ch2_v": -0.25}):
        a = codec.encode_clamped("FORCE_ERROR", 0.2, **sig)
        b = codec.encode("FORCE_ERROR", 0.2, **codec.clamp("FORCE_ERROR", **sig))
        assert bytes(a.data) == bytes(b.data) and a.timestamp == b.timestamp == 0.2
    with pytest.raises(FrameError, match="missing"):
        codec.encode_clamped("FORCE_ERROR", 0.0, ch0_v=1.0)
    with pytest.raises(FrameError, match="ch1_v"):
        codec.encode_clamped("FORCE_ERROR", 0.0, ch0_v=1.0, ch1_v="x", ch2_v=0.0)


def test_decode_memo_returns_the_same_signals_and_still_rejects_bad_frames(codec):
    msg = codec.encode("FORCE_ERROR", 0.0, ch0_v=1.5, ch1_v=0.0, ch2_v=0.0)
    first = codec.decode(msg)
    again = codec.decode(can.Message(arbitration_id=msg.arbitration_id, is_extended_id=False, data=bytes(msg.data)))
    assert first == again and first[1]["ch0_v"] == pytest.approx(1.5)
    with pytest.raises(FrameError, match="extended"):
        codec.decode(can.Message(arbitration_id=msg.arbitration_id, is_extended_id=True, data=bytes(msg.data)))
    with pytest.raises(FrameError, match="data bytes"):
        codec.decode(can.Message(arbitration_id=msg.arbitration_id, is_extended_id=False, data=bytes(msg.data[:7])))


def test_frames_copy_like_can_messages(codec):
    """python-can's virtual bus deep-copies each frame per receiver: the copy must be a true copy."""
    import copy

    msg = codec.encode("FORCE_ERROR", 0.125, ch0_v=-1.0, ch1_v=0.0, ch2_v=0.0)
    dup = copy.deepcopy(msg)
    assert dup is not msg and dup.data is not msg.data and isinstance(dup, can.Message)
    assert dup.equals(msg, timestamp_delta=None) and dup.timestamp == 0.125 and dup.dlc == 8
    dup.data[0] ^= 0xFF
    assert dup.data != msg.data


def test_a_packer_encodes_what_encode_clamped_does_in_the_callers_order(codec):
    pack = codec.packer("RIG_FORCE", ("seq", "force_z_n", "force_y_n", "force_x_n"))
    for values in ((3, 12.5, -0.004, 1e9), (15, float("nan"), 0.0, -1e9), (0, 0.0, 0.0, 0.0)):
        seq, fz, fy, fx = values
        want = codec.encode_clamped("RIG_FORCE", 0.3, force_x_n=fx, force_y_n=fy, force_z_n=fz, seq=seq)
        got = pack(0.3, values)
        assert bytes(got.data) == bytes(want.data) and got.timestamp == 0.3
    single = Codec()
    pack = single.packer("FORCE_ERROR", ("ch2_v", "ch0_v", "ch1_v"))
    assert bytes(pack(0.0, (0.0, 1.0, 0.5)).data) == bytes(
        single.encode("FORCE_ERROR", 0.0, ch0_v=1.0, ch1_v=0.5, ch2_v=0.0).data)  # fmt: skip


def test_a_packer_refuses_names_that_are_not_the_frames_signals(codec):
    with pytest.raises(FrameError, match=r"FORCE_ERROR .* has the signals"):
        codec.packer("FORCE_ERROR", ("ch0_v", "ch1_v"))
    with pytest.raises(FrameError, match="no frame"):
        codec.packer("NO_SUCH_FRAME", ("a",))
    pack = codec.packer("FORCE_ERROR", ("ch0_v", "ch1_v", "ch2_v"))
    with pytest.raises(FrameError, match="ch1_v"):  # a value that is not a number is named
        pack(0.0, (1.0, "x", 0.0))


def _signal_values(codec, name, draw):
    values = {}
    for sig in codec.db.get_message_by_name(name).signals:
        lo, hi = codec._ranges[name][sig.name]
        values[sig.name] = draw(st.floats(lo, hi)) if sig.scale != 1 else draw(st.integers(int(lo), int(hi)))
    return values


@settings(max_examples=200, deadline=None)
@given(data=st.data())
def test_a_frame_encoded_here_decodes_as_cantools_decodes_its_payload(data):
    """Encoding leaves the payload's decoded signals in the memo: the same values and types cantools gives."""
    codec, fresh = Codec(), Codec()
    name = data.draw(st.sampled_from(codec.frame_names()))
    values = _signal_values(codec, name, data.draw)
    msg = codec.encode(name, 0.0, **values)
    got = codec.decode(msg)
    want = fresh.decode(msg)
    assert fresh.cantools_decodes == 1 and codec.cantools_decodes == 0
    assert got == want and [type(v) for v in got[1].values()] == [type(v) for v in want[1].values()]
