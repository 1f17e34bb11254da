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
