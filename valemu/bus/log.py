"""The candump log of a run: every frame sent and received, flushed line by line.

The file is ``candump -L`` text (python-can's `CanutilsLogWriter`), so
``cantools decode devices/force_override.dbc < run.log`` reads it. The channel
column is a fixed name given here, not the bus's own channel id (the virtual
bus writes a per-run id into each frame, which would break byte-identical logs).
Each line is flushed as it is written, so the log is valid up to any failure.
"""

from __future__ import annotations

from pathlib import Path

import can
from can.io import CanutilsLogWriter

from valemu.errors import ConfigError


class CanLog:
    """Append-only candump log; `sent` and `received` mark the direction (T / R)."""

    def __init__(self, path: str | Path, channel: str = "can0"):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)  # --can-log out/run.log works in a fresh checkout
        self.channel = channel
        self._writer = CanutilsLogWriter(str(self.path), channel=channel)
        self.frames_written = 0

    def _write(self, msg: can.Message, is_rx: bool) -> None:
        copy = can.Message(
            timestamp=msg.timestamp,
            arbitration_id=msg.arbitration_id,
            is_extended_id=msg.is_extended_id,
            is_remote_frame=msg.is_remote_frame,
            is_error_frame=msg.is_error_frame,
            channel=self.channel,
            dlc=msg.dlc,
            data=msg.data,
            is_fd=msg.is_fd,
            is_rx=is_rx,
            check=False,
        )
        try:
            self._writer.on_message_received(copy)
            self._writer.file.flush()
        except OSError as e:  # a full disk, a device file that takes no text
            raise ConfigError(str(self.path), "--can-log", f"cannot write it: {e.strerror or e}") from None
        self.frames_written += 1

    def sent(self, msg: can.Message) -> None:
        self._write(msg, is_rx=False)

    def received(self, msg: can.Message) -> None:
        self._write(msg, is_rx=True)

    def close(self) -> None:
        self._writer.stop()

    def __enter__(self) -> CanLog:  # noqa: PYI034 (Python 3.10 has no typing.Self)
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
