import math

from soccer.radio.trigger import BurstTrigger


def test_complete_burst_is_due_at_once() -> None:
    tr = BurstTrigger(coalesce_s=0.002)
    for rid in range(3):  # the first burst: every robot seen has the newest t_issue
        tr.on_cmd(rid, 100.0, 1.0 + rid * 1e-4)
    assert tr.due(1.0003) and tr.deadline() == -math.inf
    tr.sent()
    assert not tr.due(1.01) and tr.deadline() == math.inf
    assert tr.on_cmd(0, 100.0167, 1.0167)  # opens a window: the sender must re-arm its wait
    assert not tr.on_cmd(1, 100.0167, 1.0168)  # nothing new for the sender
    assert not tr.due(1.0168)  # robot 2 of this tick is still on its way
    assert math.isclose(tr.deadline(), 1.0167 + 0.002)
    assert tr.on_cmd(2, 100.0167, 1.0169)  # complete: due
    assert tr.due(1.0169)


def test_incomplete_burst_goes_after_coalescing() -> None:
    tr = BurstTrigger(coalesce_s=0.002)
    for rid in range(2):
        tr.on_cmd(rid, 100.0, 1.0)
    tr.sent()
    tr.on_cmd(0, 100.0167, 1.0167)  # robot 1's command of this tick is lost
    assert not tr.due(1.0180)
    assert tr.due(1.0187)


def test_two_instances_with_their_own_t_issue() -> None:
    tr = BurstTrigger(coalesce_s=0.002)
    tr.on_cmd(0, 100.000, 1.000)  # instance A
    tr.on_cmd(1, 100.005, 1.005)  # instance B, its own tick
    tr.sent()
    tr.on_cmd(0, 100.0167, 1.0167)
    assert not tr.due(1.0170)  # B's robot has an older t_issue: not "complete"
    assert tr.due(1.0187)  # but it goes out after the coalescing window


def test_stale_robots_leave_the_view_and_reordered_cmds_are_ignored() -> None:
    tr = BurstTrigger(coalesce_s=0.002, window_s=0.25)
    tr.on_cmd(5, 50.0, 1.0)
    tr.sent()
    tr.on_cmd(0, 60.0, 2.0)  # robot 5 fell silent a second ago: not waited for
    assert tr.due(2.0)
    tr.sent()
    tr.on_cmd(0, 59.0, 2.001)  # older than what was sent
    assert not tr.due(2.1)


def test_urgent() -> None:
    tr = BurstTrigger()
    tr.urgent()
    assert tr.due(0.0) and tr.deadline() == -math.inf
    tr.sent()
    assert not tr.due(0.0)
