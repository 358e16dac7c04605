"""QuickLog (arm_controller.nodes.node_log): rclpy's log line, the caller's place, without the lookup."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from arm_controller.engines.isolation import DomainLease

CHILD = """
import rclpy
from arm_controller.nodes.node_log import QuickLog
rclpy.init()
node = rclpy.create_node("quick")
quick = QuickLog(node.get_logger())

def caller():
    quick.info("an info line")
    quick.warning("a warning line")
    quick.error("an error line")
    quick._logger.set_level(rclpy.logging.LoggingSeverity.ERROR)
    quick.warning("below the level")
    node.get_logger().error("rclpy's own")

caller()
node.destroy_node()
rclpy.try_shutdown()
"""


def test_lines_carry_the_callers_place_and_respect_the_level(tmp_path: Path) -> None:
    with DomainLease() as lease:
        env = lease.env()
        env["RCUTILS_CONSOLE_OUTPUT_FORMAT"] = "{severity} {name} {function_name} {file_name}:{line_number} {message}"
        proc = subprocess.run([sys.executable, "-c", CHILD], env=env, capture_output=True, text=True, timeout=60,
                              check=False, cwd=Path(__file__).resolve().parents[3])
    assert proc.returncode == 0, proc.stderr
    lines = [x for x in proc.stderr.splitlines() if x.split(" ", 1)[0] in ("INFO", "WARN", "ERROR")]
    where = Path(__file__).resolve().parents[3] / "<string>"  # what rclpy gives for `python -c` code
    assert lines == [
        f"INFO quick caller {where}:9 an info line",
        f"WARN quick caller {where}:10 a warning line",
        f"ERROR quick caller {where}:11 an error line",
        f"ERROR quick caller {where}:14 rclpy's own",  # the same fields from rclpy's logger
    ], proc.stderr
