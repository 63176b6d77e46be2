"""``predictor``: feasibility queries answered by the trained network.

Services (relative names, so namespaces work):

- ``pegimp/predict_success`` (PredictSuccess): any batch size; an invalid set gets its own error
  string, NaN probability and ``feasible = false``; an unknown peg fails the whole request
  (``request_error``).
- ``pegimp/suggest_impedance`` (SuggestImpedance): ``count`` diverse sets for a peg with
  p >= ``min_probability``, within the renderable ranges, seeded; the search is bounded and an
  impossible request says so.

Each service has its own callback group on a multi-threaded executor, so a prediction is answered
while a large suggestion is being computed.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Final

import numpy as np
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node

from pegimp_msgs.msg import ImpedanceParameters as ImpedanceParametersMsg
from pegimp_msgs.srv import PredictSuccess, SuggestImpedance
from pegimp_ros.core.impedance import (
    PARAMETER_NAMES,
    ImpedanceError,
    ImpedanceParameters,
    validate_array,
)
from pegimp_ros.nodes.common import (
    PREDICT_SERVICE,
    SUGGEST_SERVICE,
    NodeParameterError,
    ParameterSpec,
    declare_parameters,
    run_node,
)

PREDICTOR_PARAMETERS: Final[tuple[ParameterSpec, ...]] = (
    ParameterSpec("model_path", "", "model directory or authors' .pth ('' = the shipped model)"),
    ParameterSpec("feasible_threshold", 0.5, "probability at or above which a set is feasible",
                  0.0, 1.0),
    ParameterSpec("max_batch", 1_000_000, "largest PredictSuccess batch accepted", 1, 10**8),
    ParameterSpec("max_suggest_count", 1000, "largest SuggestImpedance count accepted", 1, 100_000),
    ParameterSpec("max_candidates", 200_000,
                  "candidates scored per suggest request before giving up", 1000, 10**8),
)


def _rows(parameters: Sequence[ImpedanceParametersMsg]) -> np.ndarray:
    return np.array([[getattr(p, name) for name in PARAMETER_NAMES] for p in parameters],
                    dtype=np.float64).reshape(len(parameters), len(PARAMETER_NAMES))


class Predictor(Node):
    """Thin shell around :class:`pegimp_ros.learning.service.FeasibilityModel`."""

    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__("predictor", **node_kwargs)
        values = declare_parameters(self, PREDICTOR_PARAMETERS)
        self._threshold = float(values["feasible_threshold"])
        self._max_batch = int(values["max_batch"])
        self._max_suggest = int(values["max_suggest_count"])
        self._max_candidates = int(values["max_candidates"])
        from pegimp_ros.learning.service import FeasibilityModel  # torch loads here

        try:
            self.model = FeasibilityModel.load(values["model_path"] or None)
        except (OSError, ValueError) as error:
            raise NodeParameterError(f"cannot load the model: {error}") from error
        self._predict_service = self.create_service(
            PredictSuccess, PREDICT_SERVICE, self._on_predict,
            callback_group=MutuallyExclusiveCallbackGroup())
        self._suggest_service = self.create_service(
            SuggestImpedance, SUGGEST_SERVICE, self._on_suggest,
            callback_group=MutuallyExclusiveCallbackGroup())
        self.get_logger().info(
            f"predictor ready: model {self.model.model_id} ({self.model.architecture}, pegs "
            f"{', '.join(self.model.pegs)}) on {self.resolve_service_name(PREDICT_SERVICE)} and "
            f"{self.resolve_service_name(SUGGEST_SERVICE)}")

    def _on_predict(self, request: PredictSuccess.Request,
                    response: PredictSuccess.Response) -> PredictSuccess.Response:
        response.model_id = self.model.model_id
        count = len(request.parameters)
        if count > self._max_batch:
            response.request_error = f"batch of {count} sets exceeds max_batch {self._max_batch}"
            return response
        peg_error = self.model.peg_error(request.peg)
        if peg_error:
            response.request_error = peg_error
            return response
        x = _rows(request.parameters)
        valid = validate_array(x)
        probability = np.full(count, math.nan)
        errors = [""] * count
        for index in np.flatnonzero(~valid):
            try:
                ImpedanceParameters.from_sequence(x[index])
            except ImpedanceError as error:
                errors[int(index)] = str(error)
        if valid.any():
            try:
                probability[valid] = self.model.predict(request.peg, x[valid])
            except ImpedanceError as error:
                response.request_error = str(error)
                return response
        response.probability = probability.tolist()
        response.feasible = [bool(v and p >= self._threshold) for v, p in zip(valid, probability)]
        response.error = errors
        return response

    def _on_suggest(self, request: SuggestImpedance.Request,
                    response: SuggestImpedance.Response) -> SuggestImpedance.Response:
        response.model_id = self.model.model_id
        peg_error = self.model.peg_error(request.peg)
        if peg_error:
            response.error = peg_error
            return response
        if not 1 <= request.count <= self._max_suggest:
            response.error = f"count must lie in 1..{self._max_suggest}, got {request.count}"
            return response
        if not 0.0 <= request.min_probability <= 1.0:
            response.error = f"min_probability must lie in [0, 1], got {request.min_probability}"
            return response
        suggestion = self.model.suggest(request.peg, int(request.count),
                                        float(request.min_probability), int(request.seed),
                                        max_candidates=self._max_candidates)
        response.parameters = [ImpedanceParametersMsg(**dict(zip(PARAMETER_NAMES, map(float, row))))
                               for row in suggestion.parameters]
        response.probability = [float(p) for p in suggestion.probability]
        response.error = suggestion.error
        return response


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run pegimp_ros predictor``."""
    return run_node(Predictor, args, make_executor=lambda: MultiThreadedExecutor(num_threads=2),
                    parameters=PREDICTOR_PARAMETERS,
                    summary="Answers PredictSuccess and SuggestImpedance with the trained network.")


if __name__ == "__main__":
    raise SystemExit(main())
