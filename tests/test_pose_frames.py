"""The tool pose on the wire: TOOL_POS_Z with every pose, TOOL_POS_XY when x or y moved, paired by seq."""

import itertools

import pytest

from valemu.bus import Codec, PoseSender, drain, open_bus, tool_pose_frames
from valemu.rig import ConstraintParams, Rig, RigNode, RigParams

_channels = itertools.count()


@pytest.fixture()
def codec():
    return Codec()


def _names(codec, frames):
    return [codec.decode(f)[0] for f in frames]


def test_xy_goes_out_when_x_or_y_moves_a_micrometre_else_twice_a_second(codec):
    sender = PoseSender(codec)
    sent = []
    for k, pos in enumerate([(0.5, 0.1, 0.3), (0.5, 0.1, 0.29), (0.5, 0.1000004, 0.28), (0.5, 0.101, 0.27),
                             (0.5000012, 0.101, 0.26)]):  # fmt: skip
        sent.append(_names(codec, sender.frames(k * 0.01, pos)))
    assert sent == [["TOOL_POS_XY", "TOOL_POS_Z"], ["TOOL_POS_Z"], ["TOOL_POS_Z"],
                    ["TOOL_POS_XY", "TOOL_POS_Z"], ["TOOL_POS_XY", "TOOL_POS_Z"]]  # fmt: skip
    # standing still: the x and y again once XY_REPEAT_S has passed since the last one
    quiet = [_names(codec, sender.frames(0.05 + k * 0.1, (0.5000012, 0.101, 0.26))) for k in range(6)]
    assert quiet == [["TOOL_POS_Z"]] * 5 + [["TOOL_POS_XY", "TOOL_POS_Z"]]  # the last XY went at 0.04 s


def test_every_z_carries_the_seq_of_the_xy_it_completes_and_the_seq_wraps(codec):
    sender = PoseSender(codec)
    last_xy_seq = None
    for k in range(600):
        for f in sender.frames(k * 0.01, (0.5 + (k // 2) * 1e-5, 0.0, 0.3)):  # x moves every other pose
            name, sig = codec.decode(f)
            if name == "TOOL_POS_XY":
                assert last_xy_seq is None or sig["seq"] == (last_xy_seq + 1) % 256
                last_xy_seq = sig["seq"]
            else:
                assert sig["seq"] == last_xy_seq
    assert last_xy_seq == 299 % 256


class _Link:
    """A controller-side bus and a rig node on one virtual channel."""

    def __init__(self, codec):
        channel = f"test_pose_frames_{next(_channels)}"
        self.ctrl = open_bus(f"virtual:{channel}")
        self.rig_bus = open_bus(f"virtual:{channel}")
        params = RigParams(dof=1, constraint=ConstraintParams(position_m=(0.5, 0.0, 0.2)))
        self.node = RigNode(self.rig_bus, codec, Rig(params, 0), params.update_period_s)

    def send(self, frames, t_s=0.0):
        for f in frames:
            self.ctrl.send(f)
        self.node.poll(t_s)
        drain(self.ctrl)

    def close(self):
        self.ctrl.shutdown()
        self.rig_bus.shutdown()


def test_the_rig_pairs_each_z_with_the_last_xy_of_the_same_seq(codec):
    link = _Link(codec)
    try:
        sender = PoseSender(codec)
        for k, z in enumerate((0.30, 0.29, 0.28)):
            link.send(sender.frames(k * 0.01, (0.5, 0.1, z)), k * 0.01)
            assert link.node.tool_pos_m == pytest.approx((0.5, 0.1, z), abs=1e-6)
        assert link.node.unpaired_pose_frames == 0
        # a z naming an XY the rig never got (lost on the bus) is not paired with the old x and y
        xy, z = tool_pose_frames(codec, 0.05, sender.seq + 1, (0.7, 0.2, 0.1))
        link.send([z], 0.05)
        assert link.node.tool_pos_m == pytest.approx((0.5, 0.1, 0.28), abs=1e-6)
        assert link.node.unpaired_pose_frames == 1
        link.send([xy, z], 0.06)
        assert link.node.tool_pos_m == pytest.approx((0.7, 0.2, 0.1), abs=1e-6)
    finally:
        link.close()
