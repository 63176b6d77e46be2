"""The trial scheduler's start-up step for the suggested design: the predictor's sets.

The scheduler is constructed without waiting for anything; while it spins, a timer calls
:meth:`SuggestedPlanClient.poll`, which waits for the predictor's suggest service (up to the
service timeout), sends one request at a time and returns the sets once every peg has them.
Only then does the scheduler build its plan and start dispatching.
"""

from __future__ import annotations

import time
from typing import Final

from rclpy.node import Node
from rclpy.task import Future

from pegimp_msgs.srv import SuggestImpedance
from pegimp_ros.campaign.config import CampaignConfig, CampaignConfigError
from pegimp_ros.campaign.plan import SuggestedSets, SuggestRequest
from pegimp_ros.core.impedance import PARAMETER_NAMES
from pegimp_ros.nodes.common import SUGGEST_SERVICE, NodeParameterError

#: Time the predictor has to answer one request, beyond the service timeout (a search for
#: many feasible sets takes a while).
ANSWER_SLACK_S: Final = 60.0


class SuggestedPlanClient:
    """Asks the predictor for the suggested design's sets without blocking the node."""

    def __init__(self, node: Node, config: CampaignConfig, timeout_s: float) -> None:
        self._node = node
        self._timeout_s = timeout_s
        self._sets = SuggestedSets(config)
        self._client = node.create_client(SuggestImpedance, SUGGEST_SERVICE)
        self._service_deadline = time.monotonic() + timeout_s
        self._answer_deadline = 0.0
        self._request: SuggestRequest | None = None
        self._future: Future | None = None
        self._closed = False

    def poll(self) -> SuggestedSets | None:
        """Take the step that is due; the sets once every peg has all of them.

        :raises NodeParameterError: the service did not appear within the timeout, did not
            answer, or could not suggest the sets.
        """
        if self._future is None:
            if self._client.service_is_ready():
                self._send()
            elif time.monotonic() > self._service_deadline:
                raise NodeParameterError(
                    f"the suggested design needs the predictor: service "
                    f"{self._node.resolve_service_name(SUGGEST_SERVICE)} is not available after "
                    f"{self._timeout_s:g} s (start it with `pegimp run predictor`)")
            return None
        if not self._future.done():
            if time.monotonic() > self._answer_deadline:
                raise NodeParameterError("the predictor did not answer the suggest request")
            return None
        response = self._future.result()
        if response is None:
            raise NodeParameterError("the predictor did not answer the suggest request")
        assert self._request is not None
        rows = [[getattr(p, n) for n in PARAMETER_NAMES] for p in response.parameters]
        try:
            peg_done = self._sets.take(self._request, rows, response.error)
        except CampaignConfigError as error:
            raise NodeParameterError(str(error)) from error
        if peg_done:
            self._node.get_logger().info(
                f"predictor ({response.model_id}) suggested "
                f"{self._sets.received(self._request.peg)} sets for {self._request.peg}")
        if self._sets.next_request() is None:
            return self._sets
        self._send()
        return None

    def _send(self) -> None:
        request = self._sets.next_request()
        assert request is not None
        self._request = request
        self._future = self._client.call_async(SuggestImpedance.Request(
            peg=request.peg, count=request.count, min_probability=request.min_probability,
            seed=request.seed))
        self._answer_deadline = time.monotonic() + self._timeout_s + ANSWER_SLACK_S

    def close(self) -> None:
        """Remove the service client (once; later calls do nothing)."""
        if not self._closed:
            self._closed = True
            self._node.destroy_client(self._client)
