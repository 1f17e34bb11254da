"""Pure host end of the radio link: what to send each tick, and what the feedback means.

`RadioCore.tick(now, latest, estop)` turns the latest `Cmd` of each robot into as few
command packets as fit (fresh commands as given, stale ones as STOP, e-stop as ESTOP_ALL).
`RadioCore.on_packet(data, now, wall)` decodes robot feedback, rejects replays (plain
links: the robot's counter, resynchronised after 1 s of silence; authenticated links:
`seq.FeedbackWindow`, which follows a rebooted robot without opening a replay hole),
maps the acknowledged packet seq back to the control `Cmd.seq`, and keeps per-robot stats
(sent, acked, lost after `ack_timeout_s`, corrupt as reported by the robot).
`now` is a monotonic time (s), `wall` a wall-clock stamp (s). No clocks, no I/O.
"""

from __future__ import annotations

import collections
from dataclasses import dataclass, field

from soccer.kernel.messages import Cmd, Feedback, RadioRobotStats, RadioStats
from soccer.radio import codec
from soccer.radio.seq import FeedbackWindow, SeqTracker, seq_diff


@dataclass
class RobotLinkStats:
    sent: int = 0
    acked: int = 0
    lost: int = 0
    corrupt: int = 0  # malformed packets the robot reports having dropped (rx_bad)
    quality: float = 1.0  # EMA of acked (1) / lost (0)
    rx_bad_last: int = 0
    pending: collections.OrderedDict[int, tuple[float, int]] = field(
        default_factory=collections.OrderedDict
    )  # packet seq (16-bit, 32 with a key) -> (t_sent, cmd seq)
    fb_seq: SeqTracker = field(default_factory=SeqTracker)  # plain links
    fb_window: FeedbackWindow = field(default_factory=FeedbackWindow)  # authenticated links
    last_fb_t: float | None = None


class RadioCore:
    def __init__(
        self,
        ids: list[int],
        *,
        key: bytes | None = None,
        stale_s: float = 0.2,
        ack_timeout_s: float = 0.25,
        first_seq: int = 0,
        link_name: str = "",
    ) -> None:
        self.ids = list(ids)
        self.key = key
        self.stale_s = stale_s
        self.ack_timeout_s = ack_timeout_s
        self.seq_bits = 32 if key is not None else 16
        self.next_seq = first_seq & ((1 << self.seq_bits) - 1)
        self.first_seq = self.next_seq  # the first seq this run sends (auth freshness)
        self.link_name = link_name
        self.robots = {i: RobotLinkStats(fb_seq=SeqTracker(self.seq_bits)) for i in self.ids}
        self.packets_sent = 0
        self.packets_received = 0
        self.corrupt = 0
        self.malformed: dict[str, int] = {}
        self.replays = 0

    def tick(
        self, now: float, latest: dict[int, tuple[Cmd, float]], estop: bool = False
    ) -> list[bytes]:
        """Encoded packets for this tick. `latest[id] = (cmd, monotonic arrival time)`."""
        self._expire(now)
        entries: list[codec.WheelEntry] = []
        cmd_seq: dict[int, int] = {}
        for rid in self.ids:
            got = latest.get(rid)
            if got is None:
                continue  # never commanded: its watchdog keeps it at rest
            cmd, t_arr = got
            fresh = now - t_arr <= self.stale_s
            if estop:
                entries.append(codec.WheelEntry(rid, 0.0, 0.0, stop=True, estop=True))
            elif fresh and not cmd.stop:
                entries.append(codec.WheelEntry(rid, cmd.omega_left, cmd.omega_right))
            else:
                entries.append(codec.WheelEntry(rid, 0.0, 0.0, stop=True))
            cmd_seq[rid] = cmd.seq
        pkts = codec.pack_commands(entries, self.next_seq, key=self.key, estop_all=estop,
                                   seq_bits=self.seq_bits)
        out = []
        for p in pkts:
            out.append(codec.encode_command(p, self.key))
            for e in p.entries:
                st = self.robots[e.robot_id]
                st.sent += 1
                st.pending[p.seq] = (now, cmd_seq[e.robot_id])
        self.next_seq = (self.next_seq + len(pkts)) & ((1 << self.seq_bits) - 1)
        self.packets_sent += len(out)
        return out

    def _expire(self, now: float) -> None:
        for st in self.robots.values():
            while st.pending:
                seq, (t_sent, _) = next(iter(st.pending.items()))
                if now - t_sent <= self.ack_timeout_s:
                    break
                del st.pending[seq]
                st.lost += 1
                st.quality += 0.05 * (0.0 - st.quality)

    def on_packet(self, data: bytes, now: float, wall: float) -> Feedback | None:
        """Handle one received packet; a Feedback to publish, or None (counted)."""
        self.packets_received += 1
        pkt = codec.decode(data, self.key)
        if isinstance(pkt, codec.Malformed):
            self.corrupt += 1
            self.malformed[pkt.reason] = self.malformed.get(pkt.reason, 0) + 1
            return None
        if not isinstance(pkt, codec.FeedbackPacket) or pkt.robot_id not in self.robots:
            self.malformed["unexpected"] = self.malformed.get("unexpected", 0) + 1
            return None
        st = self.robots[pkt.robot_id]
        if self.key is not None:
            fresh = st.fb_window.accept(pkt.last_seq, pkt.seq, self.first_seq, self.next_seq)
        else:
            if st.last_fb_t is not None and now - st.last_fb_t > 1.0:
                st.fb_seq.resync()  # robot rebooted (unauthenticated links only)
            fresh = st.fb_seq.accept(pkt.seq)
        if not fresh:
            self.replays += 1
            return None
        st.last_fb_t = now
        st.corrupt += max(0, seq_diff(pkt.rx_bad, st.rx_bad_last))  # uint16, wraps
        st.rx_bad_last = pkt.rx_bad
        acked = st.pending.pop(pkt.last_seq, None)
        if acked is not None:
            st.acked += 1
            st.quality += 0.05 * (1.0 - st.quality)
            last_cmd_seq = acked[1]
        else:
            last_cmd_seq = pkt.last_seq
        return Feedback(
            robot_id=pkt.robot_id,
            t=wall,
            omega_left=pkt.omega_left,
            omega_right=pkt.omega_right,
            battery_v=pkt.battery_v,
            last_seq=last_cmd_seq,
            link_quality=min(1.0, max(0.0, st.quality)),
            flags=pkt.status,
        )

    @property
    def feedback_resyncs(self) -> int:
        """Robot reboots followed on authenticated links (counter restarts accepted)."""
        return sum(st.fb_window.resyncs for st in self.robots.values())

    def stats(
        self, wall: float, extra_corrupt: int = 0, *, link_up: bool = True,
        link_errors: dict[str, int] | None = None, link_error: str | None = None,
    ) -> RadioStats:
        """Stats as of `wall`; the link_* arguments are the transport's (its `errors`)."""
        errors = dict(link_errors or {})
        return RadioStats(
            t=wall,
            link=self.link_name,
            packets_sent=self.packets_sent,
            packets_received=self.packets_received,
            corrupt=self.corrupt + extra_corrupt,
            robots=[
                RadioRobotStats(robot_id=i, sent=s.sent, acked=s.acked, lost=s.lost,
                                corrupt=max(0, s.corrupt))
                for i, s in self.robots.items()
            ],
            link_up=link_up,
            send_errors=sum(errors.values()),
            link_errors=errors,
            link_error=None if link_error is None else link_error[:300],
        )
