"""SequenceGaps: messages lost before the recorder, from sequence numbers (no ROS)."""

from igp_sim.recording.gaps import SequenceGaps


def test_skips_are_counted_restarts_and_unknown_numbers_are_not():
    gaps = SequenceGaps()
    assert [gaps.skipped('/a', s) for s in (1, 2, 3, 7, 8, 10)] == [0, 0, 0, 3, 0, 1]
    assert gaps.skipped('/a', 1) == 0  # a restarted publisher starts over
    assert gaps.skipped('/a', 2) == 0
    assert gaps.skipped('/a', 0) == 0 and gaps.skipped('/a', 3) == 0  # 0: not known
    assert gaps.skipped('/b', 5) == 0  # the first message of a topic skips nothing
    gaps.count('/a', 3)
    gaps.count('/a', 1)
    gaps.count('/b', 0)
    assert gaps.lost == {'/a': 4} and gaps.summary() == '/a 4'


def test_reports_are_due_at_once_then_at_most_every_interval():
    gaps = SequenceGaps(report_every_ns=5_000)
    assert gaps.due('/a', 0) == 0  # nothing lost
    gaps.count('/a', 2)
    assert gaps.due('/a', 100) == 2
    gaps.count('/a', 3)
    assert gaps.due('/a', 4_000) == 0  # too soon
    assert gaps.due('/a', 5_200) == 3
    assert gaps.due('/a', 20_000) == 0  # nothing new
