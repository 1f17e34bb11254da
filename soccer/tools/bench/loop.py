"""`soccer-host bench loop`: pose published -> cmd received, across processes.

A router and a `soccer-host control` process are started as subprocesses; this
process plays vision (publishes one pose per robot per frame at the camera rate, all
robots of a frame in one burst, stamped `t_sent`) and the radio (receives every cmd,
stamped on arrival). A pose's latency is the arrival of the first cmd whose
`t_capture` is that pose's, minus the pose's `t_sent` (one host: one wall clock).
Poses that no command ever used (a newer frame replaced them before a tick) are
counted as superseded. The split `wait` (pose published -> tick) / `tick -> cmd`
(the cmd's `t_issue` -> received) shows where the time goes.
"""

from __future__ import annotations

import functools
import json
import os
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from soccer.fabric import bus
from soccer.fabric.bus import keys
from soccer.kernel.messages import Goal
from soccer.tools.launch import Launched

NICE = 0  # niceness increment for the bench's own processes (set by run_bench)
RT = 0  # SCHED_FIFO priority for the bench's own processes, 0 = normal scheduling
PIN = False  # control (or the echo) on the last CPU, router and this process on the others


def _set_autogroup_nice(value: int) -> None:
    """Linux autogroup scheduling: `nice` only ranks threads inside one session's group,
    so the group's own niceness is what counts against other sessions' processes."""
    try:
        Path("/proc/self/autogroup").write_text(str(value))
    except OSError:
        pass


def _set_rt(prio: int) -> None:
    if prio:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(prio))
    else:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))


def _cpus() -> tuple[set[int], set[int]]:
    """(CPUs for router + bench, CPUs for the control process)."""
    cpus = sorted(os.sched_getaffinity(0))
    return (set(cpus[:-1]) or set(cpus)), {cpus[-1]}


def _renice(control: bool = False) -> None:
    if PIN:
        os.sched_setaffinity(0, _cpus()[1] if control else _cpus()[0])
    if RT:
        _set_rt(RT)
    if NICE:
        if os.getsid(0) != os.getpid():  # the launcher already gave it a session of its own
            os.setsid()  # a group of its own, so its priority does not lift the caller's shell
        _set_autogroup_nice(NICE)
        os.nice(NICE)


def _spawn(args: list[str], log_path: Path) -> Launched:
    """`soccer-host ARGS` (or `python ARGS` when ARGS start with -m) as a child; with PIN,
    everything but the router (control, or the floor's echo) runs on the control CPU."""
    control = args[0] != "router"
    argv = [sys.executable, *args] if args[0] == "-m" else None
    return Launched(args, argv=argv, log_path=log_path,
                    preexec_fn=functools.partial(_renice, control))


def _stop(p: Launched) -> None:
    p.stop()


def _pct(a: np.ndarray, q: float) -> float:
    return float(np.percentile(a, q)) if a.size else float("nan")


def measure(
    session: Any, endpoint: str, n: int, rate_hz: float, seconds: float, align: bool, tmp: Path,
    cmd_express: bool = False, trigger: str = "frame",
) -> dict[str, Any]:
    """One run: a control process for robots 0..n-1; returns latency statistics (ms)."""
    from soccer.tools.bench.floor import pose_bursts
    from soccer.web.goals import GoalServer, GoalStore

    period = 1.0 / rate_hz
    instance = f"bench{n}"
    ctl = _spawn(
        [
            "control", "--robots", f"0-{n - 1}", "--connect", endpoint,
            "--period-ms", f"{period * 1e3:.6f}", "--instance", instance,
            "--align" if align else "--no-align",
            "--cmd-express" if cmd_express else "--no-cmd-express",
            "--trigger", trigger,
        ],
        tmp / f"control-{n}.log",
    )
    server = GoalServer(session, GoalStore())
    received: dict[tuple[int, float], tuple[float, float]] = {}
    lock = threading.Lock()

    def on_cmd(sample: Any) -> None:
        t_rx = time.time()
        d = json.loads(sample.payload.to_bytes())
        tc = d.get("t_capture")
        if tc is None:
            return
        k = (int(d["robot_id"]), float(tc))
        with lock:
            if k not in received:
                received[k] = (t_rx, float(d["t_issue"]))

    sub = session.declare_subscriber(keys.ALL_CMDS, on_cmd)
    pubs = [session.declare_publisher(keys.pose(i), encoding=bus.JSON) for i in range(n)]
    try:
        for i in range(n):  # far goals, slow: every robot keeps tracking through the run
            server.set(Goal(robot_id=i, x=2.5, y=-0.5 + 0.1 * i, theta=0.0, max_speed=0.05))
        if not bus.wait_alive(session, keys.alive("control", instance), timeout_s=20):
            raise RuntimeError(f"control did not start; see {tmp / f'control-{n}.log'}")
        sent: list[tuple[int, float, float]] = []  # (robot, t_capture, t_sent)
        bursts: list[float] = []  # last t_sent - first t_sent of a frame, s
        spans: list[tuple[float, float]] = []  # (start, end) of each frame's pose burst
        warmup = 3.0  # lets the phase aligner settle (it moves at most 3 ms per 0.25 s)
        frames = int((warmup + seconds) * rate_hz)
        for k, t_cap, stamps in pose_bursts(pubs, rate_hz, frames, y0=-0.5):
            if k >= warmup * rate_hz:
                sent.extend((i, t_cap, ts) for i, ts in enumerate(stamps))
                bursts.append(stamps[-1] - t_cap)
                spans.append((t_cap, stamps[-1]))
        time.sleep(0.2)  # let the last commands arrive (bounded, measurement only)
        with lock:
            got = dict(received)
    finally:
        sub.undeclare()
        for p in pubs:
            p.undeclare()
        server.undeclare()
        _stop(ctl)
    lat, wait, proc = [], [], []
    for rid, tc, ts in sent:
        r = got.get((rid, tc))
        if r is None:
            continue
        t_rx, t_issue = r
        lat.append(t_rx - ts)
        wait.append(t_issue - ts)
        proc.append(t_rx - t_issue)
    la, wa, pa, ba = (np.asarray(x) * 1e3 for x in (lat, wait, proc, bursts))
    # this process both sends poses and receives cmds: a cmd arriving while the sender
    # holds the GIL for a burst could be stamped late; count how often that can happen
    rx = np.sort([r[0] for r in got.values()])
    if spans and rx.size:
        s0, s1 = np.asarray(spans).T
        rx_in_burst = int((np.searchsorted(rx, s1) - np.searchsorted(rx, s0)).sum())
    else:
        rx_in_burst = 0
    return {
        "robots": n,
        "rate_hz": rate_hz,
        "align": align,
        "cmd_express": cmd_express,
        "trigger": trigger,
        "load_avg_1min": os.getloadavg()[0],
        "poses_sent": len(sent),
        "poses_used": int(la.size),
        "superseded": len(sent) - int(la.size),
        "late_fraction": float(np.mean(la > period * 1e3 / 2)) if la.size else float("nan"),
        "latency_ms": {"p50": _pct(la, 50), "p99": _pct(la, 99), "max": float(la.max(initial=0))},
        "wait_ms": {"p50": _pct(wa, 50), "p99": _pct(wa, 99)},
        "pose_burst_ms": {"p50": _pct(ba, 50), "p99": _pct(ba, 99)},
        "cmds_received_during_a_pose_burst": rx_in_burst,
        "cmds_received": int(rx.size),
        "tick_to_cmd_ms": {
            "p50": _pct(pa, 50), "p99": _pct(pa, 99), "max": float(pa.max(initial=0))
        },
    }


def tick_cost(n: int, ticks: int = 200) -> dict[str, float]:
    """In-process cost of one tick (loop step + encoding 2 messages per robot), ms."""
    from soccer.control.service import ControlService, ControlSettings

    class _Pub:
        def put(self, _b: bytes) -> None:
            pass

    st = ControlSettings(robots=f"0-{n - 1}", align=False)
    svc = ControlService(None, st)  # type: ignore[arg-type]  # no session: tick() only
    svc.cmd_pubs = svc.tel_pubs = [_Pub()] * n  # type: ignore[list-item]
    svc.board.pose[:] = np.c_[np.zeros(n), np.linspace(-0.5, 2.5, n), np.zeros(n)]
    for i in range(n):
        svc.loop.set_goal(i, (2.5, -0.5 + 3.0 * i / max(n, 1), 0.0), 0.05, None)
    costs, cpu = [], []
    for _ in range(ticks):
        svc.board.t_capture[:] = time.time() - 0.15
        a, b = time.perf_counter(), time.thread_time()
        svc.tick()
        costs.append(time.perf_counter() - a)
        cpu.append(time.thread_time() - b)
    c, u = np.asarray(costs[20:]) * 1e3, np.asarray(cpu[20:]) * 1e3
    return {
        "robots": n, "p50_ms": _pct(c, 50), "p99_ms": _pct(c, 99),
        "cpu_p50_ms": _pct(u, 50), "cpu_p99_ms": _pct(u, 99),
    }


def run_bench(
    robots: int, rate_hz: float, seconds: float, sweep: list[int], align: bool,
    json_path: Path | None, cmd_express: bool = False, nice: int = 0, rt: int = 0,
    trigger: str = "frame", pin: bool = False, floor: bool = True,
) -> dict[str, Any]:
    """Run the latency runs and the tick-cost sweep; print and (optionally) write JSON.

    nice < 0 raises the priority of the router, control and this process (needs the
    privilege); rt > 0 runs them SCHED_FIFO at that priority (e.g. `chrt -f 10` in a
    deployment) — what one does for a control loop on a busy host.
    """

    global NICE, RT, PIN
    NICE = nice
    PIN = pin and len(os.sched_getaffinity(0)) > 1
    own_cpus = os.sched_getaffinity(0)
    if PIN:
        os.sched_setaffinity(0, _cpus()[0])
    if rt:
        try:
            _set_rt(rt)
            RT = rt
        except PermissionError:
            print(f"cannot use SCHED_FIFO {rt}: not permitted; normal scheduling")
    if nice:
        try:
            os.nice(nice)
            _set_autogroup_nice(nice)
        except PermissionError:
            print(f"cannot renice by {nice}: not permitted; running at normal priority")
            NICE = 0
    try:
        return _run_bench(
            robots, rate_hz, seconds, sweep, align, json_path, cmd_express, trigger, floor
        )
    finally:
        if PIN:
            os.sched_setaffinity(0, own_cpus)
            PIN = False
        if NICE:
            _set_autogroup_nice(0)
        if RT:
            _set_rt(0)
            RT = 0


def _run_bench(
    robots: int, rate_hz: float, seconds: float, sweep: list[int], align: bool,
    json_path: Path | None, cmd_express: bool, trigger: str = "frame", floor: bool = True,
) -> dict[str, Any]:
    import tempfile

    from soccer.tools.bench.floor import measure_floor

    period_ms = 1e3 / rate_hz
    tmp = Path(tempfile.mkdtemp(prefix="bench-loop-"))
    endpoint = f"tcp/127.0.0.1:{bus.free_port()}"
    router = _spawn(["router", "--listen", endpoint], tmp / "router.log")
    results: dict[str, Any] = {
        "period_ms": period_ms, "nice": NICE, "sched_fifo": RT, "pinned": PIN, "runs": [],
        "tick_cost": [], "cpus": os.cpu_count(), "floor": None,
    }
    try:
        with bus.open_session([endpoint]) as session:
            if not bus.wait_alive(session, keys.alive("router", "0"), timeout_s=20):
                raise RuntimeError("router did not start")
            if floor:
                f = measure_floor(session, endpoint, robots, rate_hz, seconds, tmp, _spawn, _stop)
                results["floor"] = f
                fl = f["latency_ms"]
                print(
                    f"{robots:3d} robots @ {rate_hz:g} Hz, transport floor (echo process, same "
                    f"messages, no control): p50 {fl['p50']:.2f} ms  p99 {fl['p99']:.2f} ms  "
                    f"max {fl['max']:.2f} ms (answered {f['answered']}/{f['sent']})",
                    flush=True,
                )
            counts = [robots] + [s for s in sweep if s != robots]
            for n in counts:
                r = measure(
                    session, endpoint, n, rate_hz, seconds, align, tmp, cmd_express, trigger
                )
                results["runs"].append(r)
                lat = r["latency_ms"]
                print(
                    f"{n:3d} robots @ {rate_hz:g} Hz (trigger={trigger}, align={align}, "
                    f"express={cmd_express}, "
                    f"load {r['load_avg_1min']:.1f}): pose->cmd p50 "
                    f"{lat['p50']:.2f} ms  p99 {lat['p99']:.2f} ms  max {lat['max']:.2f} ms | "
                    f"wait p50 {r['wait_ms']['p50']:.2f} (pose burst "
                    f"{r['pose_burst_ms']['p50']:.2f}) | tick->cmd p50 "
                    f"{r['tick_to_cmd_ms']['p50']:.2f} p99 {r['tick_to_cmd_ms']['p99']:.2f} | "
                    f"rx during a burst {r['cmds_received_during_a_pose_burst']}/"
                    f"{r['cmds_received']} | "
                    f"used {r['poses_used']}/{r['poses_sent']}, later than T/2 "
                    f"{100 * r['late_fraction']:.1f}%",
                    flush=True,
                )
    finally:
        _stop(router)
    for n in (8, 16, 22, 32):
        c = tick_cost(n)
        results["tick_cost"].append(c)
        print(
            f"in-process tick cost {n:3d} robots (loop + 2 msgs/robot encoded): wall p50 "
            f"{c['p50_ms']:.2f} p99 {c['p99_ms']:.2f} ms, cpu p50 {c['cpu_p50_ms']:.2f} p99 "
            f"{c['cpu_p99_ms']:.2f} ms",
            flush=True,
        )
    ok = [r["robots"] for r in results["runs"] if r["latency_ms"]["p99"] < period_ms]
    results["max_robots_p99_under_period"] = max(ok) if ok else 0
    tc = results["tick_cost"]
    n0, c0 = tc[0]["robots"], tc[0]["cpu_p50_ms"]
    n1, c1 = tc[-1]["robots"], tc[-1]["cpu_p50_ms"]
    slope = (c1 - c0) / (n1 - n0) if n1 > n0 else float("nan")
    fixed = c0 - slope * n0
    cap = int((period_ms - fixed) / slope) if slope > 0 else None
    results["tick_cpu_ms_per_robot"] = slope
    results["tick_cpu_ms_fixed"] = fixed
    results["extrapolated_robots_per_period_cpu"] = cap
    print(
        f"most robots measured with pose->cmd p99 < one period ({period_ms:.2f} ms): "
        f"{results['max_robots_p99_under_period']} (robot ids are 0..31, so 32 is the ceiling "
        f"of one instance); tick CPU {fixed:.2f} ms + {slope:.3f} ms/robot -> a period's CPU "
        f"would hold about {cap} robots",
        flush=True,
    )
    if json_path is not None:
        json_path.write_text(json.dumps(results, indent=2))
    return results
