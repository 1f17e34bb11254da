"""`soccer-host bench loop`: detection frame published -> command batch received.

A router and a `soccer-host control` process are started as subprocesses; this
process plays vision (one `DetectionFrame` with every robot per frame at the camera
rate, stamped `t_sent`, then the derived per-robot poses from a worker thread, as
`soccer.vision.publish.FramePublisher` does) and the radio (receives every `CmdBatch`,
stamped on arrival). A frame's latency ("pose -> cmd") is the arrival of the first batch
whose commands used it (their `t_capture` is the frame's) minus the frame's `t_sent`
(one host: one wall clock). Frames that no batch used (a newer frame replaced them
before a tick) are counted as superseded. The split `wait` (frame published -> tick) /
`tick -> cmd` (the batch's `t_issue` -> received) shows where the time goes. The floor
(`soccer.tools.bench.floor`: one message in, one answer out, same router, same rate)
is measured in the same run, and each run reports its ratio to it.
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
    from soccer.fabric.zenoh_bus import ZenohBus
    from soccer.kernel.fastcodec import codec
    from soccer.kernel.messages import CmdBatch
    from soccer.tools.bench.floor import frames
    from soccer.vision.publish import FramePublisher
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
    received: dict[float, tuple[float, float]] = {}  # t_capture -> (t_rx, t_issue)
    lock = threading.Lock()
    batches = codec(CmdBatch)

    def on_batch(sample: Any) -> None:
        t_rx = time.time()
        b = batches.decode(sample.payload.to_bytes())
        tc = b.cmds[0].t_capture if b.cmds else None
        if tc is None:
            return
        with lock:
            if tc not in received:
                received[tc] = (t_rx, b.t_issue)

    sub = session.declare_subscriber(keys.cmd_batch(instance), on_batch)
    camera = FramePublisher(ZenohBus(session), 0)
    try:
        for i in range(n):  # far goals, slow: every robot keeps tracking through the run
            server.set(Goal(robot_id=i, x=2.5, y=-0.5 + 0.1 * i, theta=0.0, max_speed=0.05))
        if not bus.wait_alive(session, keys.alive("control", instance), timeout_s=20):
            raise RuntimeError(f"control did not start; see {tmp / f'control-{n}.log'}")
        sent: list[tuple[float, float]] = []  # (t_capture, t_sent)
        warmup = 3.0  # lets the phase aligner settle (it moves at most 3 ms per 0.25 s)
        count = int((warmup + seconds) * rate_hz)
        # the frame now, its per-robot poses after it (worker thread), as vision does
        for k, t_cap, t_sent in frames(camera.publish, n, rate_hz, count, y0=-0.5):
            if k >= warmup * rate_hz:
                sent.append((t_cap, t_sent))
        camera.flush()
        time.sleep(0.2)  # let the last commands arrive (bounded, measurement only)
        with lock:
            got = dict(received)
    finally:
        sub.undeclare()
        camera.close()
        server.undeclare()
        _stop(ctl)
    lat, wait, proc = [], [], []
    for tc, ts in sent:
        r = got.get(tc)
        if r is None:
            continue
        t_rx, t_issue = r
        lat.append(t_rx - ts)
        wait.append(t_issue - ts)
        proc.append(t_rx - t_issue)
    la, wa, pa = (np.asarray(x) * 1e3 for x in (lat, wait, proc))
    return {
        "robots": n,
        "rate_hz": rate_hz,
        "align": align,
        "cmd_express": cmd_express,
        "trigger": trigger,
        "load_avg_1min": os.getloadavg()[0],
        "frames_sent": len(sent),
        "frames_used": int(la.size),
        "superseded": len(sent) - int(la.size),
        "late_fraction": float(np.mean(la > period * 1e3 / 2)) if la.size else float("nan"),
        "latency_ms": {"p50": _pct(la, 50), "p99": _pct(la, 99), "max": float(la.max(initial=0))},
        "wait_ms": {"p50": _pct(wa, 50), "p99": _pct(wa, 99)},
        "batches_received": len(got),
        "tick_to_cmd_ms": {
            "p50": _pct(pa, 50), "p99": _pct(pa, 99), "max": float(pa.max(initial=0))
        },
    }


def tick_cost(n: int, ticks: int = 200, idle_s: float = 1.0 / 60.0) -> dict[str, float]:
    """In-process cost of one tick, ms: the hot path (loop step + the `CmdBatch` encoded),
    back to back, after `idle_s` asleep (`cold_*`: the service ticks once per camera frame)
    and after `idle_s` spinning (`busy_wait_p50_ms`); and, apart, what the outbox does
    after it (n per-robot `cmd` + n `telemetry`)."""
    from soccer.control.outbox import Outbox, Sent, cmd_batch
    from soccer.control.service import ControlService, ControlSettings

    class _Pub:
        def put(self, _b: bytes, attachment: bytes | None = None) -> None:
            pass

    st = ControlSettings(robots=f"0-{n - 1}", align=False)
    svc = ControlService(None, st)  # no bus: tick() only
    svc.batch_pub = _Pub()
    svc.board.pose[:] = np.c_[np.zeros(n), np.linspace(-0.5, 2.5, n), np.zeros(n)]
    for i in range(n):
        svc.loop.set_goal(i, (2.5, -0.5 + 3.0 * i / max(n, 1), 0.0), 0.05, None)
    outbox = Outbox(svc.robot_ids, svc.instance, lambda *_: None)
    outbox.close()  # its send() is timed here, in this thread
    costs, cpu, after = [], [], []
    for _ in range(ticks):
        svc.board.t_capture[:] = time.time() - 0.15
        a, b = time.perf_counter(), time.thread_time()
        res = svc.tick()
        costs.append(time.perf_counter() - a)
        cpu.append(time.thread_time() - b)
        batch = cmd_batch(svc.instance, res.t, svc.robot_ids, [0] * n, res, res.t_capture)
        a = time.perf_counter()
        outbox.send(Sent(batch, res))
        after.append(time.perf_counter() - a)
    cold: list[float] = []
    busy: list[float] = []
    for j in range(ticks // 2 + ticks // 5):  # one tick per period, asleep in between, and
        svc.board.t_capture[:] = time.time() - 0.15  # (the last fifth) spinning instead:
        if j < ticks // 2:  # what the idle CPU costs (its wake-up), not cache eviction
            time.sleep(idle_s)
        else:
            end = time.perf_counter() + idle_s
            while time.perf_counter() < end:
                pass
        a = time.perf_counter()
        svc.tick()
        (cold if j < ticks // 2 else busy).append(time.perf_counter() - a)
    c, u, o = (np.asarray(x[20:]) * 1e3 for x in (costs, cpu, after))
    k, w = np.asarray(cold[5:]) * 1e3, np.asarray(busy[5:]) * 1e3
    return {
        "robots": n, "p50_ms": _pct(c, 50), "p99_ms": _pct(c, 99),
        "cpu_p50_ms": _pct(u, 50), "cpu_p99_ms": _pct(u, 99),
        "after_batch_p50_ms": _pct(o, 50), "after_batch_p99_ms": _pct(o, 99),
        "cold_p50_ms": _pct(k, 50), "cold_p99_ms": _pct(k, 99), "idle_s": idle_s,
        "busy_wait_p50_ms": _pct(w, 50),
    }


def run_bench(
    robots: int, rate_hz: float, seconds: float, sweep: list[int], align: bool,
    json_path: Path | None, cmd_express: bool = False, nice: int = 0, rt: int = 0,
    trigger: str = "frame", pin: bool = False, floor: bool = True, cost_ticks: int = 200,
) -> dict[str, Any]:
    """Run the latency runs and the tick-cost sweep; print and (optionally) write JSON.

    nice < 0 raises the priority of the router, control and this process (needs the
    privilege); rt > 0 runs them SCHED_FIFO at that priority (e.g. `chrt -f 10` in a
    deployment) — what one does for a control loop on a busy host. cost_ticks: ticks per
    robot count in the in-process tick-cost sweep (`tick_cost`).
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
            robots, rate_hz, seconds, sweep, align, json_path, cmd_express, trigger, floor,
            cost_ticks,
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
    cost_ticks: int = 200,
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
            counts = [robots] + [s for s in sweep if s != robots]
            floors: dict[int, Any] = {}
            for n in counts:
                if floor:
                    f = measure_floor(session, endpoint, n, rate_hz, seconds, tmp, _spawn, _stop)
                    floors[n] = f
                    results.setdefault("floors", []).append(f)
                    if n == robots:
                        results["floor"] = f
                    fl = f["latency_ms"]
                    print(
                        f"{n:3d} robots @ {rate_hz:g} Hz, floor (echo process: one "
                        f"{f['message_bytes']} B message in, one {f['answer_bytes']} B answer "
                        f"out, no control): p50 {fl['p50']:.2f} ms  p99 {fl['p99']:.2f} ms  "
                        f"max {fl['max']:.2f} ms (answered {f['answered']}/{f['sent']})",
                        flush=True,
                    )
                r = measure(
                    session, endpoint, n, rate_hz, seconds, align, tmp, cmd_express, trigger
                )
                lat = r["latency_ms"]
                if n in floors:
                    fl = floors[n]["latency_ms"]
                    r["ratio_to_floor"] = {q: lat[q] / fl[q] for q in ("p50", "p99")}
                results["runs"].append(r)
                ratio = r.get("ratio_to_floor")
                print(
                    f"{n:3d} robots @ {rate_hz:g} Hz (trigger={trigger}, align={align}, "
                    f"express={cmd_express}, "
                    f"load {r['load_avg_1min']:.1f}): pose->cmd p50 "
                    f"{lat['p50']:.2f} ms  p99 {lat['p99']:.2f} ms  max {lat['max']:.2f} ms"
                    + (f" (x floor: p50 {ratio['p50']:.2f}, p99 {ratio['p99']:.2f})"
                       if ratio else "")
                    + f" | wait p50 {r['wait_ms']['p50']:.2f} | tick->cmd p50 "
                    f"{r['tick_to_cmd_ms']['p50']:.2f} p99 {r['tick_to_cmd_ms']['p99']:.2f} | "
                    f"used {r['frames_used']}/{r['frames_sent']} frames, later than T/2 "
                    f"{100 * r['late_fraction']:.1f}%",
                    flush=True,
                )
    finally:
        _stop(router)
    for n in (8, 16, 22, 32):
        c = tick_cost(n, ticks=cost_ticks, idle_s=period_ms / 1e3)
        results["tick_cost"].append(c)
        print(
            f"in-process tick cost {n:3d} robots (loop + batch encoded): wall p50 "
            f"{c['p50_ms']:.2f} p99 {c['p99_ms']:.2f} ms, cpu p50 {c['cpu_p50_ms']:.2f} p99 "
            f"{c['cpu_p99_ms']:.2f} ms; after {c['idle_s'] * 1e3:.1f} ms asleep p50 "
            f"{c['cold_p50_ms']:.2f} p99 {c['cold_p99_ms']:.2f} ms, spinning "
            f"{c['busy_wait_p50_ms']:.2f} | after the batch (worker: {n} cmd + {n} "
            f"telemetry encoded) p50 {c['after_batch_p50_ms']:.2f} p99 "
            f"{c['after_batch_p99_ms']:.2f} ms",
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
