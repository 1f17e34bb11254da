import numpy as np
import pytest

from soccer.control.schedule import PhaseAligner, Schedule


def test_schedule_is_drift_free_and_skips_missed_ticks():
    s = Schedule(origin=100.0, period=0.01)
    assert s.next_time == 100.0
    # a tick that ran a bit long does not shift the grid
    assert s.advance(100.004) == 100.01
    assert s.advance(100.012) == 100.02
    # far behind (3.5 periods past the next tick): missed ticks are skipped, not bunched
    nxt = s.advance(100.055)
    assert nxt > 100.055 - 0.01 and abs((nxt - 100.0) / 0.01 - round((nxt - 100.0) / 0.01)) < 1e-9
    assert s.skipped == 2
    s.shift(0.001)
    assert abs(s.next_time - (nxt + 0.001)) < 1e-12


def _simulate(arrival_phase: float, jitter: float, ticks: int, seed: int = 1):
    """Poses arrive at k*T + arrival_phase (+jitter); ticks at origin + k*T; aligner shifts."""
    T = 1 / 60
    rng = np.random.default_rng(seed)
    sched = Schedule(origin=0.0, period=T)
    al = PhaseAligner(T, margin_s=0.0005)
    waits = []
    for _ in range(ticks):
        tick = sched.next_time
        # the newest arrival at or before this tick
        k = np.floor((tick - arrival_phase) / T)
        arrival = k * T + arrival_phase + abs(rng.normal(0, jitter))
        if arrival > tick:
            arrival -= T
        wait = tick - arrival
        waits.append(wait)
        sched.shift(al.observe(wait))
        sched.advance(tick)
    return np.asarray(waits)


def test_aligner_moves_ticks_just_after_arrivals():
    w = _simulate(arrival_phase=0.003, jitter=0.0001, ticks=2000)
    assert w[0] > 0.010  # unaligned: poses wait ~13.7 ms
    late = w[-300:]
    assert np.median(late) < 0.0015 and np.quantile(late, 0.95) < 0.003


def test_aligner_handles_arrivals_just_after_the_tick():
    w = _simulate(arrival_phase=0.0002, jitter=0.0001, ticks=2000)
    assert np.median(w[-300:]) < 0.0015


def test_aligner_ignores_ticks_without_new_poses():
    al = PhaseAligner(1 / 60, window=5)
    assert all(al.observe(None) == 0.0 for _ in range(100))


def test_aligner_reacts_to_a_miss_at_once_and_creeps_back_slowly():
    T = 1 / 60
    al = PhaseAligner(T, margin_s=0.0005, window=10, gain=0.5)
    # a pose that arrived 1 ms after the tick waits T - 1 ms for the next one
    assert al.observe(T - 0.001) == pytest.approx(0.0015)
    # ten ticks with 3 ms of slack each: one damped step earlier
    shifts = [al.observe(0.0035) for _ in range(10)]
    assert shifts[:-1] == [0.0] * 9 and shifts[-1] == pytest.approx(-0.0015)
