"""Pure robot-end firmware logic: what a robot's microcontroller does with the radio link.

Per robot: decode command packets (decoded once per packet by `FirmwareBank` and handed to
every robot, as on a shared radio channel), reject duplicates / older packets by sequence
number (wrap-around aware), apply its own entry, e-stop, and a command watchdog: when no
valid command for this robot arrived for `watchdog_s` (default 0.1 s) the wheel setpoint
ramps to zero at `ramp_rad_s2`. Feedback packets report the measured wheel speeds, the seq
of the last applied command packet, a battery model and the count of dropped packets.
Time is passed in (seconds, any monotonic origin); no clocks, no I/O.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from soccer.radio import codec
from soccer.radio.seq import SeqTracker


@dataclass(frozen=True)
class FirmwareParams:
    watchdog_s: float = 0.1
    """No valid command for this long -> wheels ramp to zero."""
    ramp_rad_s2: float = 150.0
    """Ramp-down rate of the wheel setpoint for STOP and after the watchdog fired
    (3 m/s^2 at a 2 cm wheel, the simulated motors' acceleration limit)."""
    key: bytes | None = None
    """Shared HMAC key; None = unauthenticated link."""
    battery_full_v: float = 8.4  # 2S LiPo
    battery_empty_v: float = 6.8
    battery_capacity_ah: float = 0.3
    battery_r_ohm: float = 0.15
    idle_current_a: float = 0.08
    amps_per_rad_s: float = 0.006  # per wheel, crude motor load model
    low_battery_v: float = 7.0


@dataclass
class Battery:
    """Open-circuit voltage linear in state of charge, minus an internal-resistance drop."""

    params: FirmwareParams
    soc: float = 1.0  # state of charge 0..1
    current_a: float = 0.0

    def step(self, wheels: NDArray[np.float64], dt: float) -> None:
        p = self.params
        self.current_a = p.idle_current_a + p.amps_per_rad_s * float(np.abs(wheels).sum())
        self.soc = max(0.0, self.soc - self.current_a * dt / 3600.0 / p.battery_capacity_ah)

    @property
    def voltage(self) -> float:
        p = self.params
        v_oc = p.battery_empty_v + (p.battery_full_v - p.battery_empty_v) * self.soc
        return max(0.0, v_oc - p.battery_r_ohm * self.current_a)


@dataclass
class RobotFirmware:
    robot_id: int
    params: FirmwareParams = field(default_factory=FirmwareParams)

    def __post_init__(self) -> None:
        auth = self.params.key is not None
        self.seq = SeqTracker(bits=32 if auth else 16)
        self.target = np.zeros(2)  # last commanded wheel speeds, rad/s
        self.setpoint = np.zeros(2)  # what the motor controller is told, rad/s
        self.last_valid_t: float | None = None
        self.last_seq = 0
        self.estop = False
        self.stop = False
        self.watchdog = True  # at boot nothing has been commanded
        self.rx_bad = 0
        self.applied = 0
        # the feedback counter: the first feedback after boot is 1. Nothing is kept across
        # a reboot and no clock is needed: on an authenticated link the host orders
        # feedback by the command seq it acknowledges (docs/radio-protocol.md)
        self.fb_seq = 0
        self.battery = Battery(self.params)
        self._t: float | None = None

    # -- radio ---------------------------------------------------------------------------
    def on_decoded(self, pkt: codec.Packet | codec.Malformed, t: float) -> bool:
        """Handle one received packet (already decoded); True if it carried our entry and
        was applied (answer it with one feedback packet). An ESTOP_ALL packet without our
        entry e-stops us but is not answered and does not feed the watchdog."""
        if isinstance(pkt, codec.Malformed):
            self.rx_bad = (self.rx_bad + 1) & 0xFFFF
            return False
        if not isinstance(pkt, codec.CommandPacket):
            return False  # another robot's feedback on the shared channel
        if self.watchdog and self.params.key is None:
            self.seq.resync()  # host may have restarted; unauthenticated links only
        if not self.seq.accept(pkt.seq):
            return False
        entry = next((e for e in pkt.entries if e.robot_id == self.robot_id), None)
        if pkt.estop_all:
            self.estop = True
        if entry is None:
            if pkt.estop_all:
                self.target[:] = 0.0
                self.setpoint[:] = 0.0
            return False
        self.estop = pkt.estop_all or entry.estop
        self.stop = entry.stop
        if self.estop or entry.stop:
            self.target[:] = 0.0
        else:
            self.target[:] = (entry.omega_left, entry.omega_right)
        if self.estop:
            self.setpoint[:] = 0.0  # e-stop: no ramp
        self.last_valid_t = t
        self.last_seq = pkt.seq  # 16-bit, or the full 32 bits on an authenticated link
        self.applied += 1
        self.watchdog = False
        self.update(t)
        return True

    # -- control loop --------------------------------------------------------------------
    def update(self, t: float) -> NDArray[np.float64]:
        """Wheel setpoint (rad/s) at time t: the command; for STOP and after the watchdog
        fired, a ramp to zero at `ramp_rad_s2`; for an e-stop, zero at once."""
        dt = 0.0 if self._t is None else max(0.0, t - self._t)
        self._t = t
        expired = self.last_valid_t is None or t - self.last_valid_t > self.params.watchdog_s
        if expired:
            self.watchdog = True
        if self.estop:
            self.setpoint[:] = 0.0
        elif expired or self.stop:
            step = self.params.ramp_rad_s2 * dt
            self.setpoint = np.sign(self.setpoint) * np.maximum(np.abs(self.setpoint) - step, 0)
        else:
            self.setpoint = self.target.copy()
        return self.setpoint

    def status(self) -> int:
        s = 0
        if self.watchdog:
            s |= codec.STATUS_WATCHDOG
        if self.estop:
            s |= codec.STATUS_ESTOP
        if self.stop:
            s |= codec.STATUS_STOP
        if self.battery.voltage < self.params.low_battery_v:
            s |= codec.STATUS_LOW_BATTERY
        return s

    def feedback(self, measured: NDArray[np.float64]) -> bytes:
        """Encode a feedback packet with the measured wheel speeds (rad/s)."""
        self.fb_seq = (self.fb_seq + 1) & (0xFFFFFFFF if self.params.key else 0xFFFF)
        pkt = codec.FeedbackPacket(
            seq=self.fb_seq,
            robot_id=self.robot_id,
            status=self.status(),
            last_seq=self.last_seq,
            omega_left=float(measured[0]),
            omega_right=float(measured[1]),
            battery_v=self.battery.voltage,
            rx_bad=self.rx_bad,
        )
        return codec.encode_feedback(pkt, self.params.key)


class FirmwareBank:
    """The firmware of N robots on one shared channel; decodes each packet once."""

    def __init__(self, ids: list[int], params: FirmwareParams | None = None,
                 fb_seq_start: int = 0) -> None:
        self.params = params or FirmwareParams()
        self.ids = list(ids)
        self.robots = [RobotFirmware(i, self.params) for i in self.ids]
        for r in self.robots:
            r.fb_seq = fb_seq_start
        self.malformed: dict[str, int] = {}
        self.packets = 0

    def on_packet(self, data: bytes, t: float) -> list[int]:
        """Process one raw packet; the indices of robots whose entry it carried and who
        applied it (each answers with one feedback packet)."""
        self.packets += 1
        pkt = codec.decode(data, self.params.key)
        if isinstance(pkt, codec.Malformed):
            self.malformed[pkt.reason] = self.malformed.get(pkt.reason, 0) + 1
        return [k for k, r in enumerate(self.robots) if r.on_decoded(pkt, t)]

    def setpoints(self, t: float) -> NDArray[np.float64]:
        """(N, 2) wheel setpoints, rad/s, at time t."""
        return np.array([r.update(t) for r in self.robots]).reshape(-1, 2)

    def step_battery(self, wheels: NDArray[np.float64], dt: float) -> None:
        for r, w in zip(self.robots, wheels, strict=True):
            r.battery.step(w, dt)

    @property
    def applied(self) -> int:
        return sum(r.applied for r in self.robots)

    @property
    def rx_bad(self) -> int:
        return self.robots[0].rx_bad if self.robots else 0
