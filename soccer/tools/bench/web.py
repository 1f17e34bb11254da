"""`soccer-host bench web`: WebSocket fan-out and goal PUT latency of the real service.

Runs an in-process Zenoh router, `soccer-host web` as a subprocess (so its CPU time can
be read from /proc), a publisher of synthetic telemetry (`robots` x `rate_hz`, stamped
with `time.time()` when published) and `clients` WebSocket clients. Reports:

- the web process's CPU share (CPU seconds / wall seconds, 1.0 = one core) over the
  measurement window, and over a window with no clients (telemetry ingest alone),
- message lag = client receive time - telemetry `t` (includes the <= 1/30 s batching),
- frames per second per client,
- goal PUT latency (HTTP round trip, keep-alive) p50/p99, and PUT -> Goal seen on Zenoh.
"""

from __future__ import annotations

import asyncio
import json
import os
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from soccer.fabric import bus
from soccer.fabric.bus import keys
from soccer.tools.launch import Launched


def _cpu_seconds(pid: int) -> float:
    """utime + stime of a process, s (Linux /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    ticks = os.sysconf("SC_CLK_TCK")
    return (int(fields[11]) + int(fields[12])) / ticks


def _telemetry_template(rid: int) -> tuple[bytes, bytes]:
    from soccer.kernel.messages import Command, Pose2D, PoseError, Telemetry

    msg = Telemetry(
        robot_id=rid, t=1.0, state="tracking", controller="pfc-delay",
        measured=Pose2D(x=0.1 * rid, y=0.5, theta=0.3),
        predicted=Pose2D(x=0.1 * rid + 0.01, y=0.5, theta=0.3),
        compensated=Pose2D(x=0.1 * rid + 0.01, y=0.5, theta=0.3),
        reference=Pose2D(x=0.1 * rid + 0.02, y=0.52, theta=0.3),
        goal=Pose2D(x=2.0, y=2.0, theta=1.57),
        error=PoseError(x=0.02, y=0.02, theta=0.01, d=0.025),
        delay=0.15, tracking_error=0.028,
        command=Command(v=0.5, omega=0.2, omega_left=24.0, omega_right=26.0),
    )  # fmt: skip
    head, tail = msg.model_dump_json().split('"t":1.0', 1)
    return (head + '"t":').encode(), tail.encode()


def _publish(session: Any, robots: int, rate_hz: float, stop: threading.Event) -> None:
    pubs = [session.declare_publisher(keys.telemetry(r), encoding=bus.JSON) for r in range(robots)]
    templates = [_telemetry_template(r) for r in range(robots)]
    period = 1.0 / rate_hz
    nxt = time.monotonic()
    while not stop.is_set():
        for pub, (head, tail) in zip(pubs, templates, strict=True):
            pub.put(head + repr(time.time()).encode() + tail)
        nxt += period
        delay = nxt - time.monotonic()
        if delay > 0:
            stop.wait(delay)
        else:
            nxt = time.monotonic()
    for p in pubs:
        p.undeclare()


async def _ws_clients(url: str, clients: int, warmup_s: float, seconds: float) -> dict:
    from websockets.asyncio.client import connect

    lags: list[list[float]] = [[] for _ in range(clients)]
    frames = [0] * clients
    t_start = time.monotonic() + warmup_s
    t_end = t_start + seconds

    async def client(i: int) -> None:
        async with connect(url, max_size=None, ping_interval=None) as ws:
            while True:
                remaining = t_end - time.monotonic()
                if remaining <= 0:
                    return
                try:
                    text = await asyncio.wait_for(ws.recv(), timeout=remaining)
                except TimeoutError:
                    return
                now = time.time()
                if time.monotonic() < t_start:
                    continue
                frames[i] += 1
                lags[i].extend(now - r["t"] for r in json.loads(text)["robots"])

    await asyncio.gather(*(client(i) for i in range(clients)))
    return {"lags": lags, "frames": frames}


def _pct(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) if values else float("nan")


def run(*, json_path: Path | None = None, clients: int = 10, robots: int = 22,
        rate_hz: float = 60.0, seconds: float = 10.0, puts: int = 200,
        warmup_s: float = 2.0) -> dict:  # fmt: skip
    import httpx

    from soccer.fabric import router
    from soccer.kernel.messages import Goal

    rt = router.BackgroundRouter()
    endpoint = rt.endpoint
    port = bus.free_port()
    tmp = tempfile.TemporaryDirectory()
    web = Launched(
        ["web", "--port", str(port), "--connect", endpoint,
         "--db", str(Path(tmp.name) / "goals.sqlite"), "--robots", str(robots)],
        env={"SOCCER_API_TOKEN": ""}, log_path=Path(tmp.name) / "web.log",
    )  # fmt: skip
    session = bus.open_session([endpoint])
    pstop = threading.Event()
    try:
        if not web.wait_alive(session, keys.alive("web", "0"), timeout_s=60):
            raise RuntimeError("web did not start: " + web.output())
        pt = threading.Thread(target=_publish, args=(session, robots, rate_hz, pstop), daemon=True)
        pt.start()
        # baseline: telemetry coming in, nobody watching (ingest + ring buffers only)
        time.sleep(warmup_s)
        c0, w0 = _cpu_seconds(web.pid), time.monotonic()
        time.sleep(seconds / 2)
        idle_share = (_cpu_seconds(web.pid) - c0) / (time.monotonic() - w0)
        url = f"ws://127.0.0.1:{port}/api/ws/telemetry"

        cpu: dict[str, float] = {}

        def sample_cpu() -> None:  # at the start and end of the window
            time.sleep(warmup_s)
            cpu["c0"], cpu["w0"] = _cpu_seconds(web.pid), time.monotonic()
            time.sleep(seconds)
            cpu["c1"], cpu["w1"] = _cpu_seconds(web.pid), time.monotonic()

        ct = threading.Thread(target=sample_cpu, daemon=True)
        ct.start()
        ws = asyncio.run(_ws_clients(url, clients, warmup_s, seconds))
        ct.join(seconds + warmup_s + 10)
        all_lags = [x for lst in ws["lags"] for x in lst]
        cpu_share = (cpu["c1"] - cpu["c0"]) / (cpu["w1"] - cpu["w0"])
        fps = [f / seconds for f in ws["frames"]]

        # goal PUT latency, telemetry still streaming
        seen: dict[float, float] = {}

        def on_goal(_k: str, g: Goal) -> None:
            seen.setdefault(g.x, time.perf_counter())

        sub = bus.subscribe(session, keys.ALL_GOALS, Goal, on_goal)
        http_ms: list[float] = []
        sent: dict[float, float] = {}
        with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=10) as c:
            c.get("/api/health")
            for k in range(puts):
                x = round(-0.9 + 3.8 * k / max(1, puts), 6)
                t0 = time.perf_counter()
                r = c.put(f"/api/robots/{k % robots}/goal", json={"x": x, "y": 1.0, "theta": 0.0})
                t1 = time.perf_counter()
                r.raise_for_status()
                http_ms.append((t1 - t0) * 1e3)
                sent[x] = t0
        deadline = time.monotonic() + 5
        while len(seen) < len(sent) and time.monotonic() < deadline:
            time.sleep(0.05)
        sub.undeclare()
        zenoh_ms = [(seen[x] - t0) * 1e3 for x, t0 in sent.items() if x in seen]
        with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=10) as c:
            received = c.get("/api/health").json()["telemetry_received"]
    finally:
        pstop.set()
        if "pt" in locals():
            pt.join(5)
        session.close()
        web.stop()
        tmp.cleanup()
        rt.stop()

    result = {
        "clients": clients, "robots": robots, "telemetry_rate_hz": rate_hz,
        "window_s": seconds, "cores": os.cpu_count(),
        "web_cpu_share": cpu_share,
        "web_cpu_share_no_clients": idle_share,
        "ws_frames_per_s_per_client": {"min": min(fps), "mean": float(np.mean(fps)),
                                       "max": max(fps)},
        "ws_lag_ms": {"p50": _pct(all_lags, 50) * 1e3, "p99": _pct(all_lags, 99) * 1e3,
                      "max": max(all_lags) * 1e3 if all_lags else float("nan"),
                      "samples": len(all_lags)},
        "telemetry_received_by_web": received,
        "goal_put_ms": {"p50": _pct(http_ms, 50), "p99": _pct(http_ms, 99), "n": len(http_ms)},
        "goal_put_to_zenoh_ms": {"p50": _pct(zenoh_ms, 50), "p99": _pct(zenoh_ms, 99),
                                 "n": len(zenoh_ms)},
    }  # fmt: skip
    print(f"bench web: {clients} WebSocket clients, {robots} robots x {rate_hz:g} Hz telemetry, "
          f"{seconds:g} s window, {os.cpu_count()} cores")  # fmt: skip
    print(f"  web process CPU share     {cpu_share * 100:6.1f} % of one core "
          f"(no clients, telemetry only: {idle_share * 100:.1f} %)")  # fmt: skip
    f = result["ws_frames_per_s_per_client"]
    print(f"  frames/s per client       min {f['min']:.1f}  mean {f['mean']:.1f}  "
          f"max {f['max']:.1f}")  # fmt: skip
    lag = result["ws_lag_ms"]
    print(f"  message lag (t -> client) p50 {lag['p50']:.1f} ms  p99 {lag['p99']:.1f} ms  "
          f"max {lag['max']:.1f} ms  ({lag['samples']} robot updates)")  # fmt: skip
    g, z = result["goal_put_ms"], result["goal_put_to_zenoh_ms"]
    for name, d in (("goal PUT (HTTP round trip)", g), ("goal PUT -> seen on Zenoh ", z)):
        print(f"  {name} p50 {d['p50']:.2f} ms  p99 {d['p99']:.2f} ms  (n={d['n']})")
    if json_path is not None:
        json_path.parent.mkdir(parents=True, exist_ok=True)
        json_path.write_text(json.dumps(result, indent=2))
    return result
