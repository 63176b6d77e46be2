"""Helpers for tests with real rclpy nodes on loopback DDS: bounded waits, message capture."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node


class Collector:
    """Collects messages of one subscription; waits with a deadline."""

    def __init__(self, node: Node, msg_type: type, topic: str, qos: Any) -> None:
        self.messages: list[Any] = []
        self._condition = threading.Condition()
        self.subscription = node.create_subscription(msg_type, topic, self._on_message, qos)

    def _on_message(self, msg: Any) -> None:
        with self._condition:
            self.messages.append(msg)
            self._condition.notify_all()

    def wait_for(self, predicate: Callable[[list[Any]], bool], timeout_s: float = 10.0) -> bool:
        deadline = time.monotonic() + timeout_s
        with self._condition:
            while not predicate(self.messages):
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return False
                self._condition.wait(remaining)
            return True

    def wait_count(self, count: int, timeout_s: float = 10.0) -> bool:
        return self.wait_for(lambda messages: len(messages) >= count, timeout_s)


class Spinner:
    """Spins nodes on a multi-threaded executor in a background thread."""

    def __init__(self, context: Any, *nodes: Node) -> None:
        self.executor = MultiThreadedExecutor(num_threads=4, context=context)
        for node in nodes:
            self.executor.add_node(node)
        self._thread = threading.Thread(target=self.executor.spin, daemon=True)

    def __enter__(self) -> Spinner:
        self._thread.start()
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.executor.shutdown(timeout_sec=5.0)
        self._thread.join(timeout=5.0)


def wait_until(predicate: Callable[[], bool], timeout_s: float = 10.0,
               period_s: float = 0.02) -> bool:
    """Poll ``predicate`` until it holds or the deadline passes."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(period_s)
    return predicate()


def pids_of(fragment: str) -> list[int]:
    """Live (not zombie) processes whose command line contains ``fragment``."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            command = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
            state = (entry / "stat").read_text().rsplit(")", 1)[1].split()[0]
        except (OSError, IndexError):
            continue
        if fragment in command and state != "Z":
            found.append(int(entry.name))
    return found
