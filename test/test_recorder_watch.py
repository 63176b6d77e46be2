"""RecorderWatch: a recorder that runs but no longer writes a cell's results is told from one
that is slow, stalled, or simply has nothing new to write."""

from __future__ import annotations

from pegimp_ros.campaign.recorder_watch import RecorderWatch


def watch_at(start: float = 1000.0) -> RecorderWatch:
    watch = RecorderWatch(after_s=20.0)
    watch.recorder_started(start)
    return watch


def test_a_cell_whose_results_stop_reaching_the_bag_is_unheard():
    watch = watch_at()
    watch.on_status({"/cell1": 5, "/cell2": 5}, 1010.0)
    # Both cells go on; only cell1's count grows.
    for t in range(1012, 1060, 2):
        watch.on_status({"/cell1": 5 + (t - 1010) // 2, "/cell2": 5}, float(t))
    received = {"/cell1": [float(t) for t in range(1011, 1059, 2)],
                "/cell2": [float(t) for t in range(1011, 1059, 2)]}
    assert watch.unheard(received, 1060.0) == ["/cell2"]


def test_results_written_late_but_written_are_not_unheard():
    watch = watch_at()
    received = {"/cell1": [1001.0, 1002.0, 1003.0]}
    watch.on_status({"/cell1": 0}, 1001.5)
    watch.on_status({"/cell1": 3}, 1018.0)   # flushed 15 s late
    assert watch.unheard(received, 1030.0) == []


def test_a_stalled_recorder_is_waited_for():
    watch = watch_at()
    watch.on_status({"/cell1": 1}, 1001.0)
    received = {"/cell1": [1000.5, 1002.0, 1003.0, 1004.0]}
    # No status for 59 s (stopped, starved): not unheard, however old the results.
    assert watch.unheard(received, 1060.0) == []
    # Its status comes again and still lacks them.
    watch.on_status({"/cell1": 1}, 1061.0)
    assert watch.unheard(received, 1062.0) == ["/cell1"]


def test_one_result_missed_is_not_enough():
    watch = watch_at()
    watch.on_status({"/cell1": 1}, 1005.0)
    watch.on_status({"/cell1": 1}, 1039.0)
    assert watch.unheard({"/cell1": [1004.0, 1006.0]}, 1040.0) == []
    assert watch.unheard({"/cell1": [1004.0, 1006.0, 1007.0]}, 1040.0) == ["/cell1"]


def test_a_new_recorder_that_wrote_nothing_of_a_cell_yet_is_not_taken_for_deaf():
    """Results sent before it matched are lost to it, and no more came: not deaf."""
    watch = watch_at()
    watch.on_status({"/cell1": 0}, 1039.0)
    received = {"/cell1": [1001.0, 1002.0, 1003.0]}
    assert watch.unheard(received, 1040.0) == []


def test_results_of_the_previous_bag_do_not_count_for_a_new_recorder():
    watch = watch_at()
    watch.on_status({"/cell1": 1}, 1001.5)
    watch.on_status({"/cell1": 1}, 1039.0)
    received = {"/cell1": [1001.0, 1002.0, 1003.0]}
    assert watch.unheard(received, 1040.0) == ["/cell1"]
    watch.recorder_started(1041.0)
    watch.on_status({"/cell1": 1}, 1045.0)
    watch.on_status({"/cell1": 1}, 1069.0)
    assert watch.unheard(received, 1070.0) == []
