"""The radio service (thin shell): Zenoh cmd/estop in, radio packets out, feedback back.

Owns the session, the transport and the clock; all decisions are in `soccer.radio.link.RadioCore`.
"""

from __future__ import annotations

import json
import logging
import threading
import time
from typing import Literal

import zenoh
from pydantic import field_validator

from soccer.fabric import bus
from soccer.fabric.bus import keys
from soccer.fabric.config import ServiceSettings, stop_event
from soccer.kernel.messages import Cmd, Estop, Feedback, RadioStats
from soccer.radio import codec
from soccer.radio.faults import FaultConfig, FaultyTransport
from soccer.radio.link import RadioCore
from soccer.radio.transport import Transport, open_link
from soccer.radio.trigger import BurstTrigger

log = logging.getLogger(__name__)


class RadioSettings(ServiceSettings):
    link: str = "udp://127.0.0.1:9750"
    """`udp://HOST:PORT[?bind=ADDR[:PORT]]` (sends from the wildcard address unless HOST
    is loopback or `bind` is given) or `serial:///dev/ttyUSB0?baud=1000000`."""
    robots: str = "0-31"
    tick_ms: float = 1000.0 / 60.0
    """Fixed send period (with `send=cmd`: the keep-alive when no commands come)."""
    send: Literal["cmd", "tick"] = "cmd"
    """`cmd`: send as soon as a control tick's commands are in (or `coalesce_ms` after the
    first of them), and on the tick when none came; `tick`: on the fixed tick only."""
    coalesce_ms: float = 2.0
    stale_ms: float = 200.0
    ack_timeout_ms: float = 250.0
    key_hex: str | None = None
    faults: str = ""  # e.g. "loss=0.3,corrupt=0.1,duplicate=0.1" on both directions (testing)
    fault_seed: int = 0
    stats_period_s: float = 0.5

    @field_validator("key_hex")
    @classmethod
    def _hex(cls, v: str | None) -> str | None:
        if v:
            codec.parse_key(v)
        return v or None

    @property
    def key(self) -> bytes | None:
        return bytes.fromhex(self.key_hex) if self.key_hex else None


def make_transport(url: str, role: str, faults: str, seed: int) -> Transport:
    t = open_link(url, role=role)
    if faults:
        cfg = FaultConfig.parse(faults)
        return FaultyTransport(t, tx=cfg, rx=cfg, seed=seed)
    return t


def link_stats(core: RadioCore, link: Transport) -> RadioStats:
    """The core's stats with the transport's link health (caller holds the core's lock)."""
    err = link.errors
    return core.stats(time.time(), extra_corrupt=link.bad_frames, link_up=err.link_up,
                      link_errors=err.counts, link_error=err.last)


class AliveWhileLinkUp:
    """The radio's liveliness token, declared while its link is up: a link whose sends fail
    makes `soccer-host health --service radio` (and docker's healthcheck) fail."""

    def __init__(self, session: zenoh.Session, key: str) -> None:
        self.session = session
        self.key = key
        self.token: zenoh.LivelinessToken | None = None

    def update(self, link_up: bool) -> None:
        if link_up and self.token is None:
            self.token = self.session.liveliness().declare_token(self.key)
        elif not link_up and self.token is not None:
            log.error("radio link down: liveliness %s withdrawn until it is up", self.key)
            self.close()

    def close(self) -> None:
        if self.token is not None:
            self.token.undeclare()
            self.token = None


def main(
    settings: RadioSettings,
    *,
    stop: threading.Event | None = None,
    ready: threading.Event | None = None,
    duration_s: float | None = None,
    transport: Transport | None = None,
) -> RadioCore:
    stop = stop_event(stop)
    ids = bus.parse_ids(settings.robots)
    link = transport or make_transport(settings.link, "host", settings.faults, settings.fault_seed)
    # auth links use a wall-clock start so a restarted host is ahead of what robots saw
    first = int(time.time() * 1000) & 0xFFFFFFFF if settings.key else 0
    core = RadioCore(ids, key=settings.key, stale_s=settings.stale_ms / 1000,
                     ack_timeout_s=settings.ack_timeout_ms / 1000, first_seq=first,
                     link_name=settings.link)
    lock = threading.Lock()
    latest: dict[int, tuple[Cmd, float]] = {}
    estop = {"active": False}
    idset = set(ids)
    on_burst = settings.send == "cmd"
    trigger = BurstTrigger(coalesce_s=settings.coalesce_ms / 1000.0)
    wake = threading.Event()

    def on_cmd(key: str, cmd: Cmd) -> None:
        if cmd.robot_id in idset:
            now = time.monotonic()
            with lock:
                latest[cmd.robot_id] = (cmd, now)
                if not on_burst:
                    return
                wake_loop = trigger.on_cmd(cmd.robot_id, cmd.t_issue, now)
            if wake_loop:  # send now, or re-arm the wait for the coalescing deadline
                wake.set()

    def on_estop(key: str, msg: Estop) -> None:
        with lock:
            changed = msg.active != estop["active"]
            estop["active"] = msg.active
            if changed:  # in either send mode: an e-stop change goes out at once
                trigger.urgent()
        if changed:
            wake.set()

    with bus.open_session(settings.connect) as session:
        subs = [bus.subscribe(session, keys.ALL_CMDS, Cmd, on_cmd),
                bus.subscribe(session, keys.ESTOP, Estop, on_estop)]
        fb_pubs: dict[int, bus.Publisher[Feedback]] = {
            i: bus.Publisher(session, keys.feedback(i)) for i in ids
        }
        stats_pub: bus.Publisher[RadioStats] = bus.Publisher(session, keys.RADIO_STATS)

        def receiver() -> None:
            while not stop.is_set():
                try:
                    data = link.recv(0.05)
                except Exception:  # noqa: BLE001 - a broken link must not kill the service
                    log.exception("link receive failed")
                    time.sleep(0.1)
                    continue
                if data is None:
                    continue
                with lock:
                    fb = core.on_packet(data, time.monotonic(), time.time())
                if fb is not None:
                    fb_pubs[fb.robot_id].put(fb)

        rx = threading.Thread(target=receiver, name="radio-rx", daemon=True)
        rx.start()
        token = AliveWhileLinkUp(session, keys.alive("radio", settings.instance))
        token.update(link.errors.link_up)
        log.info("radio ready: link %s, robots %s", settings.link, settings.robots)
        print(f"radio ready on {settings.link}", flush=True)
        if ready is not None:
            ready.set()
        tick = settings.tick_ms / 1000.0
        t_end = None if duration_s is None else time.monotonic() + duration_s
        next_t = time.monotonic()
        next_stats = next_t
        while not stop.is_set():
            now = time.monotonic()
            if t_end is not None and now >= t_end:
                break
            with lock:
                burst = trigger.due(now)  # send=tick: only an e-stop change makes it due
                if burst or now >= next_t:
                    pkts = core.tick(now, dict(latest), estop["active"])
                    trigger.sent()
                else:
                    pkts = []
            for p in pkts:
                try:
                    link.send(p)
                except Exception:  # noqa: BLE001
                    log.exception("link send failed")
            if now >= next_stats:
                with lock:
                    st = link_stats(core, link)
                stats_pub.put(st)
                token.update(st.link_up)
                next_stats = now + settings.stats_period_s
            if burst:
                # commands are flowing: the keep-alive tick waits until they stop
                next_t = now + 1.5 * tick
            elif now >= next_t:
                next_t += tick
                if next_t < now - tick:
                    next_t = now  # fell behind (loaded machine): skip, do not burst
            with lock:
                until = min(next_t, trigger.deadline())
            if until > time.monotonic():
                wake.wait(until - time.monotonic())
            wake.clear()
        with lock:
            final = link_stats(core, link)
        stats_pub.put(final)
        stop.set()
        rx.join(2)
        token.close()
        bus.close_quietly(subs)
        link.close()
        log.info("radio stopped; malformed %s", core.malformed)
        print(f"radio final stats: {final.model_dump_json()}", flush=True)
        print(f"radio malformed: {json.dumps(core.malformed)} replays: {core.replays}", flush=True)
    return core
