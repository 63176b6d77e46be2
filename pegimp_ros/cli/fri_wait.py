"""``pegimp fake-fri --wait-stream-subscribers N``: hold the first FRI sample until the PC's
``fri_monitor`` has its streams matched (in a campaign: the recorder), so that no sample is
published before the bag can take it.

The monitor's own ``/diagnostics`` says so (``stream_subscribers``: the fewest subscriptions any
of its four stream publishers has matched; ``address``: where it listens), which is the exact
condition: a subscription the graph shows may not be matched by the monitor's writers yet.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from typing import Any

#: Name of the fri_monitor's status in /diagnostics.
MONITOR_STATUS: str = "fri_monitor: FRI session"


def wait_for_stream_subscribers(address: str, subscribers: int, timeout_s: float,
                                stop: Callable[[], bool]) -> int | None:
    """Wait until the fri_monitor listening on ``address`` (``host:port``) reports at least
    ``subscribers`` matched subscriptions on every stream; returns the count, or None on
    timeout or when ``stop()`` became true."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    seen: list[int] = []

    def on_diagnostics(array: Any) -> None:
        for status in array.status:
            values = {kv.key: kv.value for kv in status.values}
            if status.name == MONITOR_STATUS and values.get("address") == address \
                    and values.get("stream_subscribers", "").isdigit():
                seen.append(int(values["stream_subscribers"]))

    context = Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = rclpy.create_node("fake_fri_waiter", context=context)
        node.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, 50)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        deadline = time.monotonic() + timeout_s
        try:
            while time.monotonic() < deadline and not stop():
                executor.spin_once(timeout_sec=0.05)
                if seen and seen[-1] >= subscribers:
                    return seen[-1]
            return None
        finally:
            executor.shutdown(timeout_sec=1.0)
            node.destroy_node()
    finally:
        context.try_shutdown()
