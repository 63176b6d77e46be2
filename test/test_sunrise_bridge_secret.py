"""The robot bridge takes the Sunrise secret from its ``secret_file`` parameter (a path, never the
value) and fails with one clear line when the file is unusable."""

from __future__ import annotations

import pytest
from rclpy.parameter import Parameter

from pegimp_ros.nodes.common import NodeParameterError
from pegimp_ros.nodes.robot_bridge import RobotBridge
from pegimp_ros.robot.base import ConnectionState
from pegimp_ros.robot.sunrise.fake_server import FakeSunriseServer


def test_bridge_reads_the_secret_from_its_secret_file_parameter(
        ros_context, tmp_path, monkeypatch: pytest.MonkeyPatch) -> None:  # type: ignore[no-untyped-def]
    secret = "bridge-file-secret-0123456789"
    secret_file = tmp_path / "sunrise.secret"
    secret_file.write_text(secret + "\n", encoding="ascii")
    monkeypatch.setenv("PEGIMP_SUNRISE_SECRET", "the-wrong-one-0123456789")  # the file wins
    with FakeSunriseServer(secret=secret) as server:
        bridge = RobotBridge(context=ros_context, parameter_overrides=[
            Parameter("backend", value="sunrise"), Parameter("port", value=server.port),
            Parameter("secret_file", value=str(secret_file))])
        try:
            bridge._backend.connect(timeout_s=5.0)
            assert bridge._backend.connection_state is ConnectionState.CONNECTED
        finally:
            bridge.destroy_node()
        assert server.connections == 1 and server.refused_handshakes == 0


def test_bridge_with_an_unreadable_secret_file_fails_with_one_line(ros_context, tmp_path) -> None:  # type: ignore[no-untyped-def]
    missing = tmp_path / "missing.secret"
    with pytest.raises(NodeParameterError, match="cannot read the Sunrise secret file") as info:
        RobotBridge(context=ros_context, parameter_overrides=[
            Parameter("backend", value="sunrise"), Parameter("port", value=1),
            Parameter("secret_file", value=str(missing))])
    assert "\n" not in str(info.value) and str(missing) in str(info.value)
