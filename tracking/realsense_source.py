"""Depth frames from an Intel RealSense camera or recording, through ``pyrealsense2``.

Optional: ``pip install 'celhair[realsense]'``. Raw z16 depth is converted to
metres with the device's depth scale (``first_depth_sensor().get_depth_scale()``);
intrinsics come from the depth stream profile; timestamps are the frames'
(milliseconds in the SDK, seconds here). ``realsense`` opens the first attached
camera, ``realsense:FILE.bag`` plays a recording without repeating it.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np

from celhair.errors import CelHairError
from celhair.tracking.depth_frame import DepthFrame, Intrinsics

INSTALL_FIX = "pip install 'celhair[realsense]' (the pyrealsense2 package)"


def import_pyrealsense2():
    try:
        import pyrealsense2 as rs
    except ImportError:
        raise CelHairError(
            "pyrealsense2 is not installed, so RealSense cameras cannot be read", fix=INSTALL_FIX
        ) from None
    return rs


class RealSenseSource:
    """A live RealSense camera (``file=None``) or a ``.bag`` recording."""

    def __init__(
        self, file: str | None = None, *, width: int = 640, height: int = 480, fps: int = 30
    ) -> None:
        rs = import_pyrealsense2()
        self.live = file is None
        self.events = []
        config = rs.config()
        if file is not None:
            if not Path(file).is_file():
                raise CelHairError("no such RealSense recording", file=file, fix="pass realsense:FILE.bag")
            config.enable_device_from_file(str(file), repeat_playback=False)
        else:
            if len(rs.context().query_devices()) == 0:
                raise CelHairError(
                    "no RealSense camera is attached",
                    fix="plug one in (USB 3), or replay a recording: --source realsense:FILE.bag",
                )
            config.enable_stream(rs.stream.depth, width, height, rs.format.z16, fps)
        self.pipeline = rs.pipeline()
        try:
            profile = self.pipeline.start(config)
        except RuntimeError as exc:
            raise CelHairError(
                f"the RealSense pipeline did not start ({exc})",
                file=file,
                fix="check the camera or the recording",
            ) from None
        device = profile.get_device()
        if file is not None:
            device.as_playback().set_real_time(False)
        self.depth_scale = float(device.first_depth_sensor().get_depth_scale())
        stream = profile.get_stream(rs.stream.depth).as_video_stream_profile()
        k = stream.get_intrinsics()
        self.intrinsics = Intrinsics(
            int(k.width), int(k.height), float(k.fx), float(k.fy), float(k.ppx), float(k.ppy)
        )
        self.name = f"realsense:{file}" if file else "realsense"
        self._rs = rs

    def __iter__(self) -> Iterator[DepthFrame]:
        index = 0
        while True:
            try:
                frames = self.pipeline.wait_for_frames(5000)
            except RuntimeError:
                return  # end of a recording, or the camera stopped sending
            depth = frames.get_depth_frame()
            if not depth:
                continue
            raw = np.asanyarray(depth.get_data())
            metres = raw.astype(np.float32) * np.float32(self.depth_scale)
            yield DepthFrame(metres, float(depth.get_timestamp()) / 1000.0, self.intrinsics, index)
            index += 1

    def close(self) -> None:
        try:
            self.pipeline.stop()
        except RuntimeError:
            pass
