"""The goal store: current goal per robot, persisted, published and served on Zenoh.

The web service hosts it (`GoalStore` + `GoalServer`); a control instance that starts
late asks for the current goals with `soccer.fabric.bus.fetch_goals` (a Zenoh `get` on
the goal keys).
Persistence is a small SQLite file so goals survive a restart of the web service.

Start disarmed (docs/web.md "Goals after a restart"): goals read back from the file are
shown but not *armed*: they are neither published nor served to control until an
operator arms them or sets a new goal, unless the store is opened with `resume=True`
(SOCCER_RESUME_GOALS). A goal set during the run is armed at once.
"""

from __future__ import annotations

import logging
import sqlite3
import threading
from pathlib import Path

import zenoh

from soccer.fabric import bus
from soccer.fabric.bus import keys
from soccer.fabric.config import ConfigError
from soccer.kernel.messages import MAX_ROBOTS, Goal, MessageError, decode, encode
from soccer.web.models import check_stored_goal

log = logging.getLogger(__name__)


class GoalStore:
    """Goals by robot id, in memory and (optionally) in SQLite, each armed or not.

    Thread-safe. A file that is not a readable goal store is a ConfigError (exit 2, one
    line naming the file); rows that do not hold a valid goal for their robot id are
    dropped with a warning."""

    def __init__(self, path: Path | str | None = None, *, resume: bool = False) -> None:
        self._lock = threading.Lock()
        self._goals: dict[int, Goal] = {}
        self._armed: set[int] = set()
        self._db: sqlite3.Connection | None = None
        if path is not None:
            try:
                self._open(Path(path))
            except (sqlite3.Error, OSError) as exc:
                if self._db is not None:
                    self._db.close()
                raise ConfigError(
                    f"goal store {path}: {exc} (not a readable goal database: move it away "
                    "or choose another with --db / SOCCER_DB)"
                ) from None
            if resume:
                self._armed = set(self._goals)

    def _open(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self._db = db = sqlite3.connect(str(path), check_same_thread=False)
        # WAL + synchronous=NORMAL: survives a crash of the process (the case that
        # matters: a web restart) without an fsync per goal (~15 ms -> ~0.05 ms per set)
        db.execute("PRAGMA journal_mode=WAL")
        db.execute("PRAGMA synchronous=NORMAL")
        db.execute("CREATE TABLE IF NOT EXISTS goals (robot_id INTEGER PRIMARY KEY, json TEXT)")
        db.commit()
        for rid, text in db.execute("SELECT robot_id, json FROM goals"):
            why = self._read_row(rid, text)
            if isinstance(why, Goal):
                self._goals[why.robot_id] = why
            else:
                log.warning("goal store %s: dropping the row of robot %r: %s", path, rid, why)

    @staticmethod
    def _read_row(rid: object, text: object) -> Goal | str:
        """The row's goal if it is valid for its robot id, else why not."""
        if not isinstance(rid, int) or not 0 <= rid < MAX_ROBOTS:
            return f"robot id {rid!r} is not 0..{MAX_ROBOTS - 1}"
        if not isinstance(text, str | bytes):
            return f"not a JSON text ({type(text).__name__})"
        try:
            goal = decode(Goal, text)
        except MessageError as exc:
            return str(exc)[:200]
        if goal.robot_id != rid:
            return f"stored under robot {rid} but says robot_id {goal.robot_id}"
        return check_stored_goal(goal) or goal

    def set(self, goal: Goal) -> None:
        """Store (and arm) a goal."""
        with self._lock:
            self._goals[goal.robot_id] = goal
            self._armed.add(goal.robot_id)
            if self._db is not None:
                self._db.execute(
                    "INSERT OR REPLACE INTO goals (robot_id, json) VALUES (?, ?)",
                    (goal.robot_id, encode(goal).decode()),
                )
                self._db.commit()

    def clear(self, robot_id: int) -> bool:
        with self._lock:
            existed = self._goals.pop(robot_id, None) is not None
            self._armed.discard(robot_id)
            if self._db is not None:
                self._db.execute("DELETE FROM goals WHERE robot_id = ?", (robot_id,))
                self._db.commit()
            return existed

    def arm(self, robot_id: int) -> Goal | None:
        """Arm the stored goal of one robot; None if it has none."""
        with self._lock:
            goal = self._goals.get(robot_id)
            if goal is not None:
                self._armed.add(robot_id)
            return goal

    def get(self, robot_id: int) -> Goal | None:
        with self._lock:
            return self._goals.get(robot_id)

    def is_armed(self, robot_id: int) -> bool:
        with self._lock:
            return robot_id in self._armed

    def all(self) -> list[Goal]:
        with self._lock:
            return [self._goals[k] for k in sorted(self._goals)]

    def armed(self) -> list[Goal]:
        """The goals control may drive (published and served)."""
        with self._lock:
            return [self._goals[k] for k in sorted(self._goals) if k in self._armed]

    def disarmed_ids(self) -> list[int]:
        with self._lock:
            return sorted(set(self._goals) - self._armed)

    def close(self) -> None:
        with self._lock:
            if self._db is not None:
                self._db.close()
                self._db = None


class GoalServer:
    """Publishes goal changes and answers `get` on `soccer/robot/*/goal` (armed goals only).

    A cleared goal is published as a Zenoh DELETE on the robot's goal key. On start, a
    DELETE goes out for every restored, disarmed goal, so a control instance that kept
    running through the web's restart stops driving it too.

    The queryable is not declared `complete`: with several web instances on one router
    every one of them is asked (zenoh sends a `get` to the nearest complete queryable only).
    """

    def __init__(self, session: zenoh.Session, store: GoalStore) -> None:
        self.session = session
        self.store = store
        self._queryable = session.declare_queryable(keys.ALL_GOALS, self._on_query)
        for rid in store.disarmed_ids():
            session.delete(keys.goal(rid))

    def _on_query(self, query: zenoh.Query) -> None:
        for goal in self.store.armed():
            key = keys.goal(goal.robot_id)
            if zenoh.KeyExpr(key).intersects(query.selector.key_expr):
                query.reply(key, encode(goal), encoding=bus.JSON)

    def _publish(self, goal: Goal) -> None:
        bus.put(
            self.session, keys.goal(goal.robot_id), goal, priority=zenoh.Priority.INTERACTIVE_HIGH
        )

    def set(self, goal: Goal) -> None:
        self.store.set(goal)
        self._publish(goal)

    def arm(self, robot_id: int) -> Goal | None:
        """Arm a restored goal: publish it and serve it from now on."""
        goal = self.store.arm(robot_id)
        if goal is not None:
            self._publish(goal)
        return goal

    def clear(self, robot_id: int) -> bool:
        existed = self.store.clear(robot_id)
        self.session.delete(keys.goal(robot_id))
        return existed

    def undeclare(self) -> None:
        self._queryable.undeclare()
