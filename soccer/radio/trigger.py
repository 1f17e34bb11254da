"""When to send (pure: times are passed in): as soon as a control tick's commands are in.

Control publishes every robot's `cmd` of one tick with the same `t_issue`, in a burst.
Sending on a fixed radio tick holds each command for up to one radio period before it
leaves (on average half of one); `BurstTrigger` instead says "send now" when

- every robot commanded in the last `window_s` has a command with the newest `t_issue`
  (the burst is complete; one control instance), or
- `coalesce_s` has passed since the first command not sent yet (several control
  instances with their own `t_issue`s, or a burst with a lost message), or
- an e-stop changed (`urgent`).

The radio's fixed tick stays as the keep-alive for the robots' watchdogs; the service
pushes it back after each burst send so that a steady command stream is not sent twice.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field


@dataclass
class BurstTrigger:
    coalesce_s: float = 0.002
    window_s: float = 0.25
    _t_issue: dict[int, float] = field(default_factory=dict)
    _arrival: dict[int, float] = field(default_factory=dict)
    _first_unsent: float = math.inf
    _complete: bool = False
    _urgent: bool = False

    def on_cmd(self, robot_id: int, t_issue: float, now: float) -> bool:
        """A command arrived at monotonic time `now` (its `t_issue` is the wall stamp).

        Returns True when the sender should look again now: the commands are due, or this
        one opened a coalescing window (its deadline is new)."""
        if t_issue < self._t_issue.get(robot_id, -math.inf):
            return False  # older than what we have (reordered): nothing new to send
        opened = self._first_unsent == math.inf
        self._t_issue[robot_id] = t_issue
        self._arrival[robot_id] = now
        self._first_unsent = min(self._first_unsent, now)
        newest = max(self._t_issue.values())
        in_view = [r for r, a in self._arrival.items() if now - a <= self.window_s]
        self._complete = all(self._t_issue[r] == newest for r in in_view)
        return opened or self.due(now)

    def urgent(self) -> None:
        """Send at once (an e-stop changed)."""
        self._urgent = True

    def due(self, now: float) -> bool:
        """True when the commands received since the last send should go now."""
        return self._urgent or (
            self._first_unsent < math.inf
            and (self._complete or now - self._first_unsent >= self.coalesce_s)
        )

    def deadline(self) -> float:
        """Monotonic time by which `due` becomes true without further input (inf: never)."""
        if self._urgent or self._complete:
            return -math.inf
        return self._first_unsent + self.coalesce_s

    def sent(self) -> None:
        """Everything received so far has been sent."""
        self._first_unsent = math.inf
        self._complete = False
        self._urgent = False
