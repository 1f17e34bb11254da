"""The radio service (thin shell): Zenoh cmd/estop in, radio packets out, feedback back.

Owns the session, the transport and the clock; all decisions are in `soccer.radio.link.RadioCore`.

Commands come as each control instance's `CmdBatch` (`soccer/control/{instance}/cmds`, one
message per tick: the hot path) or, from a user's own controller, as per-robot
`soccer/robot/{id}/cmd`; the per-robot copies control derives from its batches carry the
`keys.DERIVED` attachment and are skipped.
"""

from __future__ import annotations

import json
import logging
import threading
import time
from typing import Literal

from pydantic import field_validator, model_validator

from soccer.fabric import bus
from soccer.fabric.bus import keys
from soccer.fabric.config import ServiceSettings
from soccer.fabric.port import Sample
from soccer.fabric.runner import Run, serve
from soccer.fabric.zenoh_bus import ZenohBus
from soccer.kernel.fastcodec import codec
from soccer.kernel.messages import Cmd, CmdBatch, Estop, Feedback, MessageError, RadioStats
from soccer.radio import codec as radio_codec
from soccer.radio.faults import FaultConfig, FaultyTransport
from soccer.radio.link import RadioCore
from soccer.radio.transport import Transport, open_link
from soccer.radio.trigger import BurstTrigger

log = logging.getLogger(__name__)
BATCH, CMD = codec(CmdBatch), codec(Cmd)


class RadioSettings(ServiceSettings):
    """`soccer-host radio` settings (env `SOCCER_...`, TOML table `[radio]`)."""

    link: str = "udp://127.0.0.1:9750"
    """The radio link: udp://HOST:PORT[?bind=ADDR[:PORT]] (sends from the wildcard address
    unless HOST is loopback or bind is given) or serial:///dev/ttyUSB0?baud=N."""
    robots: str = "0-31"
    """Robot ids: '0-10', '0,3,5-7'."""
    tick_ms: float = 1000.0 / 60.0
    """Fixed send period, ms (with `send=cmd`: the keep-alive when no commands come)."""
    send: Literal["cmd", "tick"] = "cmd"
    """`cmd`: send as soon as a control tick's commands are in (or `coalesce_ms` after the
    first of them), and on the tick when none came; `tick`: on the fixed tick only."""
    coalesce_ms: float = 2.0
    """Send at most this long after the first new command of a tick, ms."""
    stale_ms: float = 200.0
    """A command older than this is replaced by STOP, ms (until then it is resent every
    tick). Control's predictor assumes the same (`control --cmd-hold-ms`, default 200)."""
    ack_timeout_ms: float = 250.0
    """A packet not acknowledged within this long counts as lost (link stats), ms."""
    key_hex: str | None = None
    """HMAC key (hex, 16..64 bytes) to sign packets with."""
    faults: str = ""
    """Inject link faults on both directions (testing), e.g. 'loss=0.3,corrupt=0.1'."""
    fault_seed: int = 0
    """Seed of the injected faults."""
    stats_period_s: float = 0.5
    """Publish soccer/radio/stats this often, s."""

    @field_validator("key_hex")
    @classmethod
    def _hex(cls, v: str | None) -> str | None:
        if v:
            radio_codec.parse_key(v)
        return v or None

    @model_validator(mode="after")
    def _check(self) -> RadioSettings:
        bus.parse_ids(self.robots)
        if self.faults:
            FaultConfig.parse(self.faults)
        return self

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


class RadioService:
    """Everything the radio's `main` runs: cmd/e-stop intake, the link's receive thread
    and the send loop, around the pure `RadioCore`."""

    def __init__(self, settings: RadioSettings, transport: Transport | None = None) -> None:
        self.settings = settings
        self.ids = bus.parse_ids(settings.robots)
        self.link = transport or make_transport(
            settings.link, "host", settings.faults, settings.fault_seed
        )
        # auth links use a wall-clock start so a restarted host is ahead of what robots saw
        first = int(time.time() * 1000) & 0xFFFFFFFF if settings.key else 0
        self.core = RadioCore(self.ids, key=settings.key, stale_s=settings.stale_ms / 1000,
                              ack_timeout_s=settings.ack_timeout_ms / 1000, first_seq=first,
                              link_name=settings.link)
        self.lock = threading.Lock()
        self.latest: dict[int, tuple[Cmd, float]] = {}
        self.estop_active = False
        self._idset = set(self.ids)
        self._on_burst = settings.send == "cmd"
        self.trigger = BurstTrigger(coalesce_s=settings.coalesce_ms / 1000.0)
        self.wake = threading.Event()
        self.closing = threading.Event()  # ends the receive thread
        self.fb_pubs: dict[int, bus.Publisher[Feedback]] = {}

    # -- intake (zenoh callbacks) ---------------------------------------------------------
    def take(self, cmds: list[Cmd]) -> None:
        """Commands of one sample (a whole batch, or one robot's)."""
        now = time.monotonic()
        wake_loop = False
        with self.lock:
            for cmd in cmds:
                if cmd.robot_id in self._idset:
                    self.latest[cmd.robot_id] = (cmd, now)
                    if self._on_burst:
                        wake_loop |= self.trigger.on_cmd(cmd.robot_id, cmd.t_issue, now)
        if wake_loop:  # send now, or re-arm the wait for the coalescing deadline
            self.wake.set()

    def on_batch(self, sample: Sample) -> None:
        if sample.kind != "put":
            return
        try:
            self.take(BATCH.decode(sample.payload).cmds)
        except MessageError as exc:
            log.warning("dropped payload on %s: %s", sample.key, exc)

    def on_cmd(self, sample: Sample) -> None:
        if sample.kind != "put" or sample.attachment == keys.DERIVED:
            return  # control's per-robot copy of a batch already taken
        try:
            self.take([CMD.decode(sample.payload)])
        except MessageError as exc:
            log.warning("dropped payload on %s: %s", sample.key, exc)

    def on_estop(self, key: str, msg: Estop) -> None:
        with self.lock:
            changed = msg.active != self.estop_active
            self.estop_active = msg.active
            if changed:  # in either send mode: an e-stop change goes out at once
                self.trigger.urgent()
        if changed:
            self.wake.set()

    # -- the link's receive side ----------------------------------------------------------
    def receive(self) -> None:
        while not self.closing.is_set():
            try:
                data = self.link.recv(0.05)
            except Exception:  # noqa: BLE001 - a broken link must not kill the service
                log.exception("link receive failed")
                self.closing.wait(0.1)
                continue
            if data is None:
                continue
            with self.lock:
                fb = self.core.on_packet(data, time.monotonic(), time.time())
            if fb is not None:
                self.fb_pubs[fb.robot_id].put(fb)

    # -- the run --------------------------------------------------------------------------
    def run(self, run: Run) -> RadioCore:
        s, session = self.settings, run.session
        port = ZenohBus(session)
        run.keep(port.subscribe(keys.ALL_CMD_BATCHES, self.on_batch))
        run.keep(port.subscribe(keys.ALL_CMDS, self.on_cmd))
        run.keep(bus.subscribe(session, keys.ESTOP, Estop, self.on_estop))
        self.fb_pubs = {i: run.keep(bus.Publisher(session, keys.feedback(i))) for i in self.ids}
        self.stats_pub: bus.Publisher[RadioStats] = run.keep(
            bus.Publisher(session, keys.RADIO_STATS)
        )
        rx = threading.Thread(target=self.receive, name="radio-rx", daemon=True)
        rx.start()
        log.info("radio: link %s, robots %s", s.link, s.robots)
        run.announce(f"radio ready on {s.link}")
        try:
            self.send_loop(run)
            with self.lock:
                final = link_stats(self.core, self.link)
            self.stats_pub.put(final)
        finally:
            self.closing.set()
            rx.join(2)
            self.link.close()
        log.info("radio stopped; malformed %s", self.core.malformed)
        print(f"radio final stats: {final.model_dump_json()}", flush=True)
        print(f"radio malformed: {json.dumps(self.core.malformed)} replays: "
              f"{self.core.replays}", flush=True)
        return self.core

    def send_loop(self, run: Run) -> None:
        """Send each burst of commands (or on the keep-alive tick) until the run ends."""
        core, trigger, link = self.core, self.trigger, self.link
        tick = self.settings.tick_ms / 1000.0
        next_t = time.monotonic()
        next_stats = next_t
        while not run.done():
            now = time.monotonic()
            with self.lock:
                burst = trigger.due(now)  # send=tick: only an e-stop change makes it due
                if burst or now >= next_t:
                    pkts = core.tick(now, dict(self.latest), self.estop_active)
                    trigger.sent()
                else:
                    pkts = []
            for p in pkts:
                try:
                    link.send(p)
                except Exception:  # noqa: BLE001
                    log.exception("link send failed")
            if now >= next_stats:
                with self.lock:
                    st = link_stats(core, link)
                self.stats_pub.put(st)
                # a link whose sends fail takes the radio's liveliness token (its health) down
                if run.set_healthy(st.link_up):
                    log.log(logging.INFO if st.link_up else logging.ERROR,
                            "radio link %s %s: liveliness %s", self.settings.link,
                            "up" if st.link_up else f"down ({st.link_error})",
                            "declared again" if st.link_up else "withdrawn until it is up")
                next_stats = now + self.settings.stats_period_s
            if burst:
                # commands are flowing: the keep-alive tick waits until they stop
                next_t = now + 1.5 * tick
            elif now >= next_t:
                next_t += tick
                if next_t < now - tick:
                    next_t = now  # fell behind (loaded machine): skip, do not burst
            with self.lock:
                until = min(next_t, trigger.deadline(), run.end)
            if until > time.monotonic():
                self.wake.wait(until - time.monotonic())
            self.wake.clear()


def main(
    settings: RadioSettings,
    *,
    stop: threading.Event | None = None,
    ready: threading.Event | None = None,
    duration_s: float | None = None,
    transport: Transport | None = None,
) -> RadioCore:
    """Run the radio adapter until `stop`, SIGINT/SIGTERM or `duration_s`."""
    svc = RadioService(settings, transport)
    return serve(settings.connect, "radio", settings.instance, svc.run, stop=stop, ready=ready,
                 duration_s=duration_s, health_file=settings.health_file)
