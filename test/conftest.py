"""Shared fixtures: the published data directory and an isolated ROS 2 environment."""

from __future__ import annotations

import os
import random
from pathlib import Path

import pytest

# DDS stays on this machine in every test, whatever the caller's environment says.
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(random.Random(os.getpid()).randint(1, 100)))

REPO = Path(__file__).resolve().parent.parent

# The shared secret of the Sunrise channel for every test: backends, fake servers, bridge nodes
# and child processes (campaigns, fake-sunrise) read it from the environment. Tests about a
# missing or wrong secret override it locally.
os.environ.pop("PEGIMP_SUNRISE_SECRET_FILE", None)
os.environ["PEGIMP_SUNRISE_SECRET"] = "pegimp-test-secret-0123456789"


@pytest.fixture(scope="session")
def paper_data_dir() -> Path:
    """The authors' published data; tests that need it skip when it is absent."""
    from pegimp_ros.core.paper_data import default_data_dir

    directory = default_data_dir()
    if directory is None or not (directory / "parameters_square.txt").is_file():
        pytest.skip("published data not found: set PEGIMP_DATA_DIR to the folder with "
                    "parameters_<peg>.txt (../shared/data/impedance_classification)")
    return directory


@pytest.fixture
def ros_context():
    """An initialised, isolated rclpy context, shut down afterwards."""
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context)
    try:
        yield context
    finally:
        context.try_shutdown()
