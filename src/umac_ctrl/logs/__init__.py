"""Run logs: MCAP writing in a logger process, reading, repair, replay and report.

The loop side needs only ``RunLogger`` and ``SampleLayout``; reading, repair, replay and report
live in their own modules and are imported by the commands that use them.
"""

from umac_ctrl.logs.errors import LogError
from umac_ctrl.logs.logger import CloseResult, RunLogger
from umac_ctrl.logs.sample import SampleLayout

__all__ = ["CloseResult", "LogError", "RunLogger", "SampleLayout"]
