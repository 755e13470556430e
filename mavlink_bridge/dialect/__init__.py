"""The project MAVLink dialect: ArduPilot's (which includes common.xml) plus
``COMPANION_SNAPSHOT`` (id 42900), the full output snapshot in one message.

``companion.xml`` is the source; ``companion_v20.py`` is pymavlink-mavgen output
shipped in the package (regenerate: ``python3 -m mavlink_bridge.dialect.generate``).
Tools that know the dialect decode the snapshot; everyone else ignores it, since
MAVLink 2 lets routers forward unknown ids.

``use()`` makes it the dialect of ``pymavlink.mavutil`` (a superset of
``ardupilotmega``, so code expecting that dialect keeps working).
"""

from __future__ import annotations

import os
import sys

from . import companion_v20 as mavlink  # noqa: F401  (public: the generated module)

NAME = "companion_v20"
SNAPSHOT_VALUES_PER_MESSAGE = 40
SNAPSHOT_SENSOR_SLOTS = 8


def use():
    """Select MAVLink 2 and this dialect in ``pymavlink.mavutil``; returns mavutil."""
    os.environ["MAVLINK20"] = "1"
    import pymavlink.dialects.v20 as v20

    # mavutil.set_dialect imports pymavlink.dialects.v20.<name>; point that name at
    # the shipped module instead of letting mavutil try to generate one.
    sys.modules[f"pymavlink.dialects.v20.{NAME}"] = mavlink
    setattr(v20, NAME, mavlink)
    from pymavlink import mavutil

    if mavutil.current_dialect != NAME:
        mavutil.set_dialect(NAME)
    return mavutil
