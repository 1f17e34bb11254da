"""The goal store: current goal per robot, persisted, published and served on Zenoh.

The web service hosts it (`GoalStore` + `GoalServer`); a control instance that starts
late asks for the current goals with `soccer.fabric.bus.fetch_goals` (a Zenoh `get` on
the goal keys).
Persistence is a small SQLite file so goals survive a restart of the web service.
"""

from __future__ import annotations

import logging
import sqlite3
import threading
from pathlib import Path

import zenoh

from soccer.fabric import bus
from soccer.fabric.bus import keys
from soccer.kernel.messages import Goal, MessageError, decode, encode

log = logging.getLogger(__name__)


class GoalStore:
    """Goals by robot id, in memory and (optionally) in SQLite. Thread-safe."""

    def __init__(self, path: Path | str | None = None) -> None:
        self._lock = threading.Lock()
        self._goals: dict[int, Goal] = {}
        self._db: sqlite3.Connection | None = None
        if path is not None:
            Path(path).parent.mkdir(parents=True, exist_ok=True)
            self._db = sqlite3.connect(str(path), check_same_thread=False)
            # WAL + synchronous=NORMAL: survives a crash of the process (the case that
            # matters: a web restart) without an fsync per goal (~15 ms -> ~0.05 ms per set)
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute("PRAGMA synchronous=NORMAL")
            self._db.execute(
                "CREATE TABLE IF NOT EXISTS goals (robot_id INTEGER PRIMARY KEY, json TEXT)"
            )
            self._db.commit()
            for rid, text in self._db.execute("SELECT robot_id, json FROM goals"):
                try:
                    self._goals[int(rid)] = decode(Goal, text)
                except MessageError as exc:
                    log.warning("goal store: dropping unreadable row for robot %s: %s", rid, exc)

    def set(self, goal: Goal) -> None:
        with self._lock:
            self._goals[goal.robot_id] = goal
            if self._db is not None:
                self._db.execute(
                    "INSERT OR REPLACE INTO goals (robot_id, json) VALUES (?, ?)",
                    (goal.robot_id, encode(goal).decode()),
                )
                self._db.commit()

    def clear(self, robot_id: int) -> bool:
        with self._lock:
            existed = self._goals.pop(robot_id, None) is not None
            if self._db is not None:
                self._db.execute("DELETE FROM goals WHERE robot_id = ?", (robot_id,))
                self._db.commit()
            return existed

    def get(self, robot_id: int) -> Goal | None:
        with self._lock:
            return self._goals.get(robot_id)

    def all(self) -> list[Goal]:
        with self._lock:
            return [self._goals[k] for k in sorted(self._goals)]

    def close(self) -> None:
        with self._lock:
            if self._db is not None:
                self._db.close()
                self._db = None


class GoalServer:
    """Publishes goal changes and answers `get` on `soccer/robot/*/goal`.

    A cleared goal is published as a Zenoh DELETE on the robot's goal key.
    """

    def __init__(self, session: zenoh.Session, store: GoalStore) -> None:
        self.session = session
        self.store = store
        self._queryable = session.declare_queryable(keys.ALL_GOALS, self._on_query, complete=True)

    def _on_query(self, query: zenoh.Query) -> None:
        for goal in self.store.all():
            key = keys.goal(goal.robot_id)
            if zenoh.KeyExpr(key).intersects(query.selector.key_expr):
                query.reply(key, encode(goal), encoding=bus.JSON)

    def set(self, goal: Goal) -> None:
        self.store.set(goal)
        bus.put(
            self.session, keys.goal(goal.robot_id), goal, priority=zenoh.Priority.INTERACTIVE_HIGH
        )

    def clear(self, robot_id: int) -> bool:
        existed = self.store.clear(robot_id)
        self.session.delete(keys.goal(robot_id))
        return existed

    def undeclare(self) -> None:
        self._queryable.undeclare()
