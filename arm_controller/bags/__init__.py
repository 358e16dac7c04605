"""Run bags (rosbag2 layout, MCAP storage): read, write, recover, and what a bag says of its run.

- :mod:`.read`: a bag back to a :class:`~arm_controller.result.RunResult` (``read_run``);
- :mod:`.write`: bags without ROS (``RunBagWriter``), the run's typestore, chunk CRCs;
- :mod:`.recover`: every complete chunk of a bag whose recorder was killed;
- :mod:`.runinfo`: the bags on a command line, and what each run was (content over names);
- :mod:`.runstatus`: how the run ended, stored in the bag's ``custom_data``.

One error type: :class:`BagError` (a missing, truncated, corrupt or foreign bag), which
:class:`~arm_controller.bags.recover.RecoveryError` extends.
"""

from __future__ import annotations

from arm_controller.bags.read import BagError, read_run
from arm_controller.bags.recover import RecoveryError, recover
from arm_controller.bags.runinfo import RunInfo, expand_bags, load_run
from arm_controller.bags.runstatus import read_status
from arm_controller.bags.write import RunBagWriter

__all__ = ["BagError", "RecoveryError", "RunBagWriter", "RunInfo", "expand_bags", "load_run", "read_run", "read_status",
           "recover"]
