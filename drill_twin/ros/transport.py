"""The DDS transport's defaults for every process of the twin: a reliable writer's heartbeat every 50 ms.

Fast DDS sends a reliable writer's periodic heartbeat every 3 s. A reliable reader delivers in
order, so once it has lost a sample (its shared-memory port full while its process was
descheduled or stopped, say) it delivers nothing after it until the repair, and the repair waits
for the writer's next heartbeat. Measured on this 2-core machine (a 1 kHz reliable stream, its
reader stopped 2 s with SIGSTOP, three runs each): the longest gap between deliveries after the
SIGCONT was 0.47-1.31 s with the default, 0.004-0.040 s with a 50 ms heartbeat. In a closed loop
such a gap is a controller with no sample, or a plant with no reply, for that long: a watchdog trip.

:func:`use_twin_profile` points ``FASTDDS_DEFAULT_PROFILES_FILE`` at the packaged profile
(``fastdds_profile.xml``: the default data writer's ``heartbeat_period``, nothing else) before a
process's first participant. A user's own Fast DDS profile wins: with
``FASTDDS_DEFAULT_PROFILES_FILE`` or ``FASTRTPS_DEFAULT_PROFILES_FILE`` set, or a
``DEFAULT_FASTDDS_PROFILES.xml`` in the working directory, nothing is changed (put a
``heartbeat_period`` in it to keep the repair fast). Other RMW implementations ignore the variable.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import MutableMapping

__all__ = ["PROFILE", "HEARTBEAT_PERIOD_S", "use_twin_profile"]

PROFILE = Path(__file__).with_name("fastdds_profile.xml")
HEARTBEAT_PERIOD_S = 0.05  # the profile's value
_USER_VARS = ("FASTDDS_DEFAULT_PROFILES_FILE", "FASTRTPS_DEFAULT_PROFILES_FILE")
_CWD_FILES = ("DEFAULT_FASTDDS_PROFILES.xml", "DEFAULT_FASTRTPS_PROFILES.xml")


def use_twin_profile(env: MutableMapping[str, str] | None = None, cwd: Path | None = None) -> str | None:
    """Set ``FASTDDS_DEFAULT_PROFILES_FILE`` to the twin's profile in ``env`` (default ``os.environ``)
    unless the user has a Fast DDS profile of their own; the path set, or None when left alone.

    Call it before the process's first ``rclpy.init`` (Fast DDS reads the file once)."""
    env = os.environ if env is None else env
    if any(env.get(v) for v in _USER_VARS):
        return None
    where = Path.cwd() if cwd is None else cwd
    if any((where / f).is_file() for f in _CWD_FILES):
        return None
    env["FASTDDS_DEFAULT_PROFILES_FILE"] = str(PROFILE)
    return str(PROFILE)
