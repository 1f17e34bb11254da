from soccer.fabric import bus
from soccer.fabric.bus import fetch_goals
from soccer.kernel.messages import Goal
from soccer.web.goals import GoalServer, GoalStore
from tests.conftest import wait_until


def test_store_persists_across_reopen(tmp_path):
    path = tmp_path / "goals.sqlite3"
    s = GoalStore(path)
    s.set(Goal(robot_id=3, x=1.0, y=2.0, theta=0.5, controller="pfc"))
    s.set(Goal(robot_id=5, x=0.5, y=0.5, theta=0.0))
    assert s.clear(5)
    s.close()
    s2 = GoalStore(path)
    assert [g.robot_id for g in s2.all()] == [3]
    assert s2.get(3).controller == "pfc"


def test_late_joiner_fetches_goals_over_zenoh(router_endpoint):
    with bus.open_session([router_endpoint]) as web, bus.open_session([router_endpoint]) as ctl:
        server = GoalServer(web, GoalStore())
        server.set(Goal(robot_id=1, x=2.0, y=2.0, theta=1.57))
        server.set(Goal(robot_id=2, x=1.0, y=0.0, theta=0.0))
        # a just-declared queryable takes a moment to reach the router: bounded retry
        box: dict = {}
        assert wait_until(
            lambda: bool(box.setdefault("g", fetch_goals(ctl, [1], 1.0)) or box.pop("g")), 10.0
        )
        goals = box["g"]
        assert list(goals) == [1] and goals[1].x == 2.0
        assert set(fetch_goals(ctl, None, timeout_s=3.0)) == {1, 2}
        server.undeclare()


def _raw_store(path, rows):
    import sqlite3

    db = sqlite3.connect(path)
    db.execute("CREATE TABLE goals (robot_id INTEGER PRIMARY KEY, json TEXT)")
    db.executemany("INSERT INTO goals VALUES (?, ?)", rows)
    db.commit()
    db.close()


def test_rows_are_revalidated_on_load(tmp_path, caplog):
    from soccer.kernel.messages import encode

    ok = Goal(robot_id=1, x=1.0, y=1.0, theta=0.5)
    path = tmp_path / "g.sqlite"
    _raw_store(path, [
        (1, encode(ok).decode()),
        (2, '{"robot_id": 2, "x": 1e300, "y": 0.0, "theta": 0.0}'),  # off the field
        (5, encode(Goal(robot_id=0, x=1.0, y=1.0, theta=0.0)).decode()),  # id mismatch
        (6, "garbage"),
        (7, None),
        (8, '{"robot_id": 8, "x": 1.0, "y": 1.0, "theta": 0.0, "controller": "magic"}'),
        (40, '{"robot_id": 40, "x": 1.0, "y": 1.0, "theta": 0.0}'),
    ])  # fmt: skip
    s = GoalStore(path, resume=True)
    assert [g.robot_id for g in s.all()] == [1] and s.get(1) == ok
    assert s.get(5) is None and s.get(0) is None
    text = caplog.text
    assert str(path) in text and "robot_id 0" in text and "less than or equal" in text


def test_unreadable_store_is_a_configuration_error(tmp_path, capsys):
    import pytest

    from soccer.fabric.config import ConfigError

    bad = tmp_path / "bad.sqlite"
    bad.write_bytes(b"\x00garbage" * 512)
    with pytest.raises(ConfigError) as exc:
        GoalStore(bad)
    assert exc.value.code == 2 and str(bad) in exc.value.message
    wrong_table = tmp_path / "other.sqlite"
    _raw_store(wrong_table, [])
    import sqlite3

    db = sqlite3.connect(wrong_table)
    db.execute("DROP TABLE goals")
    db.execute("CREATE TABLE goals (a TEXT)")
    db.commit()
    db.close()
    with pytest.raises(ConfigError):
        GoalStore(wrong_table)


def test_restored_goals_start_disarmed_and_arm(tmp_path):
    path = tmp_path / "g.sqlite"
    s = GoalStore(path)
    s.set(Goal(robot_id=3, x=1.0, y=1.0, theta=0.0))
    assert s.is_armed(3)
    s.close()
    s2 = GoalStore(path)
    assert s2.get(3) is not None and not s2.is_armed(3)
    assert s2.armed() == [] and s2.disarmed_ids() == [3]
    assert s2.arm(3) is not None and s2.is_armed(3) and s2.disarmed_ids() == []
    assert s2.arm(9) is None
    s2.set(Goal(robot_id=4, x=1.0, y=1.0, theta=0.0))
    assert [g.robot_id for g in s2.armed()] == [3, 4]
    s2.close()
    assert GoalStore(path, resume=True).disarmed_ids() == []


def test_two_goal_servers_on_one_router_both_answer(router_endpoint):
    """Two web instances (each its own store) on one router: a fetch gets both's goals."""
    with bus.open_session([router_endpoint]) as a, bus.open_session([router_endpoint]) as b, \
            bus.open_session([router_endpoint]) as ctl:  # fmt: skip
        sa, sb = GoalServer(a, GoalStore()), GoalServer(b, GoalStore())
        sa.set(Goal(robot_id=1, x=2.0, y=2.0, theta=0.0))
        sb.set(Goal(robot_id=2, x=1.0, y=0.0, theta=0.0))
        assert wait_until(lambda: set(fetch_goals(ctl, None, timeout_s=1.0)) == {1, 2}, 15), \
            fetch_goals(ctl, None, timeout_s=1.0)
        sa.undeclare()
        sb.undeclare()


def test_disarmed_goal_is_not_served(router_endpoint):
    with bus.open_session([router_endpoint]) as web, bus.open_session([router_endpoint]) as ctl:
        store = GoalStore()
        store.set(Goal(robot_id=1, x=2.0, y=2.0, theta=0.0))
        store._armed.clear()  # as if restored from a file
        server = GoalServer(web, store)
        armed_probe = GoalServer(web, GoalStore())
        armed_probe.set(Goal(robot_id=2, x=1.0, y=1.0, theta=0.0))
        # positive signal: the armed goal of robot 2 is served, robot 1's is not
        assert wait_until(lambda: 2 in fetch_goals(ctl, None, timeout_s=1.0), 15)
        assert 1 not in fetch_goals(ctl, None, timeout_s=1.0)
        server.arm(1)
        assert fetch_goals(ctl, [1], timeout_s=2.0)[1].x == 2.0
        server.undeclare()
        armed_probe.undeclare()
