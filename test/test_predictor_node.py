"""The predictor node's services over real DDS: single and batch, bad inputs, suggestions."""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest
from rclpy.executors import MultiThreadedExecutor
from rclpy.parameter import Parameter

from pegimp_msgs.msg import ImpedanceParameters as ImpedanceParametersMsg
from pegimp_msgs.srv import PredictSuccess, SuggestImpedance
from pegimp_ros.campaign.designs import uniform_design
from pegimp_ros.core.impedance import PARAMETER_NAMES, ImpedanceParameters

torch = pytest.importorskip("torch")


def shipped_model_available() -> bool:
    from pegimp_ros.learning.artifact import ModelError, load_model

    try:
        load_model(None)
    except (OSError, ModelError):
        return False
    return True


@pytest.fixture(scope="module")
def model_path() -> str:
    """The shipped model ('' selects it), or PEGIMP_TEST_MODEL."""
    import os

    path = os.environ.get("PEGIMP_TEST_MODEL", "")
    if not path and not shipped_model_available():
        pytest.fail("the shipped model is missing from pegimp_ros/models")
    return path


@pytest.fixture
def predictor_graph(ros_context, model_path):
    import rclpy

    from pegimp_ros.nodes.predictor import Predictor

    node = Predictor(context=ros_context, namespace="/cell2",
                     parameter_overrides=[Parameter("model_path", value=model_path),
                                          Parameter("max_candidates", value=40_000)])
    client_node = rclpy.create_node("predictor_client", context=ros_context)
    predict = client_node.create_client(PredictSuccess, "/cell2/pegimp/predict_success")
    suggest = client_node.create_client(SuggestImpedance, "/cell2/pegimp/suggest_impedance")
    executor = MultiThreadedExecutor(num_threads=4, context=ros_context)
    executor.add_node(node)
    executor.add_node(client_node)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    assert predict.wait_for_service(timeout_sec=10.0)
    assert suggest.wait_for_service(timeout_sec=10.0)
    yield node, predict, suggest
    executor.shutdown(timeout_sec=5.0)
    thread.join(timeout=5.0)
    node.destroy_node()
    client_node.destroy_node()


def call(client, request, timeout_s: float = 30.0):
    future = client.call_async(request)
    deadline = time.monotonic() + timeout_s
    while not future.done() and time.monotonic() < deadline:
        time.sleep(0.005)
    assert future.done(), "service did not answer in time"
    return future.result()


def msg(values) -> ImpedanceParametersMsg:
    return ImpedanceParametersMsg(**dict(zip(PARAMETER_NAMES, map(float, values))))


def test_single_and_batch_predictions_match_the_model(predictor_graph):
    node, predict, _ = predictor_graph
    x = uniform_design(500, 11)
    single = call(predict, PredictSuccess.Request(peg="square", parameters=[msg(x[0])]))
    assert single.request_error == "" and len(single.probability) == 1
    batch = call(predict, PredictSuccess.Request(peg="square", parameters=[msg(r) for r in x]))
    expected = node.model.predict("square", x)
    assert np.allclose(batch.probability, expected, atol=1e-6)
    assert batch.probability[0] == pytest.approx(single.probability[0], abs=1e-6)
    assert list(batch.feasible) == [bool(p >= 0.5) for p in expected]
    assert batch.error == [""] * 500
    assert batch.model_id == node.model.model_id != ""


def test_invalid_sets_get_their_own_error_and_no_probability(predictor_graph):
    _, predict, _ = predictor_graph
    good = (600, 600, 800, 5, 120, 120, 0.7, 0.7)
    bad_nan = list(good)
    bad_nan[2] = math.nan
    bad_range = list(good)
    bad_range[6] = 0.95
    response = call(predict, PredictSuccess.Request(
        peg="hexagon", parameters=[msg(good), msg(bad_nan), msg(bad_range)]))
    assert response.request_error == ""
    assert math.isfinite(response.probability[0]) and response.error[0] == ""
    assert math.isnan(response.probability[1]) and "k_z is NaN" in response.error[1]
    assert math.isnan(response.probability[2]) and "zeta_t = 0.95" in response.error[2]
    assert list(response.feasible[1:]) == [False, False]


def test_unknown_peg_fails_the_request(predictor_graph):
    _, predict, suggest = predictor_graph
    response = call(predict, PredictSuccess.Request(peg="octagon", parameters=[
        msg((600, 600, 800, 5, 120, 120, 0.7, 0.7))]))
    assert "unknown peg 'octagon'" in response.request_error
    assert list(response.probability) == []
    response = call(suggest, SuggestImpedance.Request(peg="octagon", count=3,
                                                      min_probability=0.5, seed=1))
    assert "unknown peg" in response.error and list(response.parameters) == []


def test_suggestions_are_feasible_diverse_and_seeded(predictor_graph):
    node, _, suggest = predictor_graph
    request = SuggestImpedance.Request(peg="square", count=8, min_probability=0.6, seed=5)
    first = call(suggest, request)
    assert first.error == "", first.error
    assert len(first.parameters) == 8 and min(first.probability) >= 0.6
    rows = np.array([[getattr(p, n) for n in PARAMETER_NAMES] for p in first.parameters])
    for row in rows:
        ImpedanceParameters.from_sequence(row)  # within the renderable limits
    assert len({tuple(r) for r in rows}) == 8
    assert np.allclose(node.model.predict("square", rows), first.probability, atol=1e-6)
    again = call(suggest, request)
    assert np.allclose(rows, [[getattr(p, n) for n in PARAMETER_NAMES] for p in again.parameters])


def test_impossible_suggestion_says_so_and_predictions_still_answer(predictor_graph):
    _, predict, suggest = predictor_graph
    future = suggest.call_async(SuggestImpedance.Request(peg="triangle", count=5,
                                                         min_probability=1.0, seed=2))
    # While the bounded search runs, a prediction on the other callback group is answered.
    quick = call(predict, PredictSuccess.Request(peg="triangle", parameters=[
        msg((100, 100, 900, 5, 100, 150, 0.2, 0.2))]))
    assert len(quick.probability) == 1
    deadline = time.monotonic() + 60.0
    while not future.done() and time.monotonic() < deadline:
        time.sleep(0.01)
    response = future.result()
    assert response is not None
    assert len(response.parameters) < 5 and "of 5" in response.error
    bad = call(suggest, SuggestImpedance.Request(peg="square", count=0, min_probability=0.5))
    assert "count must lie in" in bad.error
