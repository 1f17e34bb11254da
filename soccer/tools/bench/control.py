"""Timing of the control step (for `soccer-host bench control`). Reads a clock: not pure."""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Any

import numpy as np

from soccer.control.avoid import AvoidParams
from soccer.control.controllers import CONTROLLER_NAMES, make_controller
from soccer.control.fuzzy import paper_fuzzy
from soccer.control.loop import ControlLoop
from soccer.control.params import loop_params


def _time_controller(name: str, n: int, repeat: int, delay_s: float) -> tuple[float, float]:
    p = loop_params(expected_delay_s=delay_s).control  # what the service runs at this delay
    assert p is not None
    rng = np.random.default_rng(0)
    c = make_controller(name, n, p)
    pose = np.column_stack([rng.uniform(0, 2, n), rng.uniform(0, 2, n), rng.uniform(-3, 3, n)])
    ref = pose + rng.normal(0, 0.05, (n, 3))
    vel = np.column_stack([rng.uniform(0, 1, n), rng.uniform(-1, 1, n)])
    goal = np.tile([2.0, 2.0, 1.57], (n, 1))
    T = p.period_s
    warm = int(delay_s / T) + 5  # fill the command history so the rollout has full work
    for k in range(warm):
        c.step(k * T, pose, np.full(n, k * T - delay_s), ref, vel, goal)
    best = best_cpu = np.inf
    k = warm
    block = max(1, repeat // 5)
    for _ in range(5):  # best of 5 blocks: robust to other load on a shared machine
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(block):
            c.step(k * T, pose, np.full(n, k * T - delay_s), ref, vel, goal)
            k += 1
        best = min(best, (time.perf_counter() - t0) / block)
        best_cpu = min(best_cpu, (time.process_time() - c0) / block)
    return best * 1e6, best_cpu * 1e6


def _time_loop(n: int, repeat: int, delay_s: float, avoid: bool = False
               ) -> tuple[float, float]:
    """us per `ControlLoop.tick` (the loop step the service runs: supervisor, reference
    lookup, pfc-delay prepare + command) for n robots tracking their references: each is fed
    its own reference at the capture time plus 2 mm noise, `delay_s` old. avoid: with the
    service's avoidance (`orca`), the robots starting on a 0.3 m grid."""
    lp = loop_params(expected_delay_s=delay_s)
    rng = np.random.default_rng(0)
    if avoid:
        lp = replace(lp, avoid=AvoidParams())
    loop = ControlLoop(range(n), lp)
    start = np.column_stack([rng.uniform(0, 1, n), rng.uniform(0, 1, n), rng.uniform(-3, 3, n)])
    if avoid:
        cols = int(np.ceil(np.sqrt(n)))
        start[:, 0], start[:, 1] = 0.3 * (np.arange(n) % cols), 0.3 * (np.arange(n) // cols)
    goal = start + np.column_stack([rng.uniform(2, 3, n), rng.uniform(-1, 1, n), np.zeros(n)])
    T = lp.period_s
    k_total = 5 * max(1, repeat // 5) + int(delay_s / T) + 10
    pose, tc = start.copy(), np.full(n, -delay_s)
    loop.tick(0.0, pose, tc, False)
    loop.set_goals(goal)
    feeds = []
    for k in range(1, k_total + 1):  # poses from the references, prepared outside the timing
        tc = np.full(n, k * T - delay_s)
        feeds.append((k * T, tc))
    best = best_cpu = np.inf
    warm = int(delay_s / T) + 10
    block = max(1, repeat // 5)
    noise = rng.normal(0.0, 0.002, (k_total + 1, n, 3))

    def feed(j: int) -> tuple[float, Any, Any]:
        t, tcj = feeds[j]
        p = loop.refs.sample(tcj)[0]
        return t, np.where(np.isfinite(p), p + noise[j], start), tcj

    for j in range(warm):
        t, p, tcj = feed(j)
        loop.tick(t, p, tcj, False)
    j = warm
    for _ in range(5):
        batch = [feed(j + b) for b in range(block)]
        t0, c0 = time.perf_counter(), time.process_time()
        for t, p, tcj in batch:
            loop.tick(t, p, tcj, False)
        best = min(best, (time.perf_counter() - t0) / block)
        best_cpu = min(best_cpu, (time.process_time() - c0) / block)
        j += block
    return best * 1e6, best_cpu * 1e6


def _time_replan(n: int, repeat: int = 5) -> dict[str, float]:
    """A replan's cost, ms: the reference of one slow path (0.05 m/s, 2.5 m, 50 s)
    tabulated on the loop's grid, compiled (`Trajectory.sample_array`) and in numpy
    (`sample_numpy`, the baseline in the same run), and the first `ControlLoop.tick` (with
    avoidance) after n such goals at once (what a stalled host replans), best and median."""
    from soccer.control.reference import plan_reference

    lp = replace(loop_params(expected_delay_s=0.15), avoid=AvoidParams())
    tr = plan_reference([0.0, 0.0, 0.0], [2.5, 0.0, 0.0], 0.0, 0.05)
    grid = tr.t0 + lp.period_s / 4 * np.arange(int(tr.t_end / (lp.period_s / 4)) + 2)

    def best_of(f: Any) -> float:
        f()
        out = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            f()
            out.append(time.perf_counter() - t0)
        return min(out) * 1e3

    res = {"tabulate_ms": best_of(lambda: tr.sample_array(grid)),
           "tabulate_numpy_ms": best_of(lambda: tr.sample_numpy(grid))}
    loop = ControlLoop(range(n), lp)
    y = np.linspace(-0.5, 2.5, n)
    pose, T = np.column_stack([np.zeros(n), y, np.zeros(n)]), lp.period_s
    loop.tick(0.0, pose, np.full(n, -0.15), False)
    ticks = []
    for k in range(1, repeat + 2):
        for i in range(n):
            loop.set_goal(i, (2.5 - 0.5 * (k % 2), y[i], 0.0), 0.05)
        t0 = time.perf_counter()
        loop.tick(k * T, pose, np.full(n, k * T - 0.15), False)
        ticks.append(time.perf_counter() - t0)
    ms = np.asarray(ticks[1:]) * 1e3  # the first also compiles or loads what it needs
    res["replan_tick_ms"], res["replan_tick_p50_ms"] = float(ms.min()), float(np.median(ms))
    return res


def _time_skfuzzy() -> float | None:
    try:
        import warnings

        import skfuzzy as fuzz
        from skfuzzy import control as ctrl
    except ImportError:
        return None
    from soccer.control.fuzzy import SET_NAMES, TABLE_I

    def var(obj: Any, U: float) -> Any:
        w = U / 3
        for k, s in enumerate(SET_NAMES):
            c = (k - 3) * w
            obj[s] = fuzz.trimf(obj.universe, [c - w, c, c + w])
        return obj

    et = var(ctrl.Antecedent(np.linspace(-np.pi, np.pi, 601), "e_theta"), np.pi)
    ed = var(ctrl.Antecedent(np.linspace(-0.2, 0.2, 601), "e_d"), 0.2)
    v = var(ctrl.Consequent(np.linspace(-2, 2, 1201), "v", defuzzify_method="mom"), 2.0)
    w = var(ctrl.Consequent(np.linspace(-2 * np.pi, 2 * np.pi, 1201), "omega",
                            defuzzify_method="mom"), 2 * np.pi)
    rules = [ctrl.Rule(et[a] if b is None else et[a] & ed[b], (w[co], v[cv]))
             for a, b, co, cv in TABLE_I]
    sim = ctrl.ControlSystemSimulation(ctrl.ControlSystem(rules), cache=False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sim.input["e_theta"], sim.input["e_d"] = 0.3, 0.05
        sim.compute()  # first call builds caches
        best = np.inf
        for i in range(5):
            t0 = time.perf_counter()
            sim.input["e_theta"], sim.input["e_d"] = 0.3 + 0.01 * i, 0.05
            sim.compute()
            best = min(best, time.perf_counter() - t0)
    return float(best * 1e6)


def bench_controllers(counts: list[int], repeat: int = 200, delay_s: float = 0.8) -> dict[str, Any]:
    """us per step for every controller and robot count, the numpy fuzzy engine alone, and one
    scikit-fuzzy evaluation (one robot) for reference."""
    out: dict[str, Any] = {
        "delay_s": delay_s, "repeat": repeat, "step_us": {}, "step_cpu_us": {},
        "fuzzy_infer_us": {}, "loop_step_us": {}, "loop_step_cpu_us": {},
        "loop_step_avoid_us": {}, "loop_step_avoid_cpu_us": {},
    }
    f = paper_fuzzy("centroid")
    for n in counts:
        times = {nm: _time_controller(nm, n, repeat, delay_s) for nm in CONTROLLER_NAMES}
        out["step_us"][str(n)] = {nm: w for nm, (w, _) in times.items()}
        out["step_cpu_us"][str(n)] = {nm: c for nm, (_, c) in times.items()}
        x, y = np.random.default_rng(1).uniform(-1, 1, (2, n))
        best = np.inf
        for _ in range(5):
            t0 = time.perf_counter()
            for _ in range(max(1, repeat // 5)):
                f.infer(x, 0.2 * y)
            best = min(best, (time.perf_counter() - t0) / max(1, repeat // 5))
        out["fuzzy_infer_us"][str(n)] = best * 1e6
        w, c = _time_loop(n, repeat, delay_s)
        out["loop_step_us"][str(n)], out["loop_step_cpu_us"][str(n)] = w, c
        w, c = _time_loop(n, repeat, delay_s, avoid=True)
        out["loop_step_avoid_us"][str(n)], out["loop_step_avoid_cpu_us"][str(n)] = w, c
    out["skfuzzy_one_eval_us"] = _time_skfuzzy()
    out["replan"] = {str(n): _time_replan(n) for n in counts}
    return out


def format_bench(res: dict[str, Any]) -> str:
    names = CONTROLLER_NAMES
    lines = [f"control step, us per tick, wall (process CPU) (measurement age "
             f"{res['delay_s'] * 1000:.0f} ms, best of 5 blocks of {max(1, res['repeat'] // 5)} "
             "steps)",
             f"{'robots':>7} " + " ".join(f"{n:>15}" for n in names) + f" {'fuzzy only':>11}"]
    for n, row in res["step_us"].items():
        cpu = res["step_cpu_us"][n]
        cells = " ".join(f"{f'{row[nm]:.0f} ({cpu[nm]:.0f})':>15}" for nm in names)
        lines.append(f"{n:>7} {cells} {res['fuzzy_infer_us'][n]:>11.1f}")
    lines.append("loop step (ControlLoop.tick: supervisor, references, pfc-delay), us wall "
                 "(process CPU): " + ", ".join(
                     f"{n} robots {w:.0f} ({res['loop_step_cpu_us'][n]:.0f})"
                     for n, w in res["loop_step_us"].items()))
    lines.append("loop step with avoidance (orca), us wall (process CPU): " + ", ".join(
        f"{n} robots {w:.0f} ({res['loop_step_avoid_cpu_us'][n]:.0f})"
        for n, w in res["loop_step_avoid_us"].items()))
    rp = res["replan"]
    if rp:
        one = next(iter(rp.values()))
        lines.append(f"replan: a 50 s reference tabulated in {one['tabulate_ms']:.2f} ms "
                     f"(numpy {one['tabulate_numpy_ms']:.2f} ms); first tick after n goals at "
                     "once, ms best / p50: " + ", ".join(
                         f"{n} robots {r['replan_tick_ms']:.0f} / {r['replan_tick_p50_ms']:.0f}"
                         for n, r in rp.items()))
    sk = res["skfuzzy_one_eval_us"]
    lines.append("scikit-fuzzy, one evaluation (1 robot): "
                 + ("not installed" if sk is None else f"{sk:.0f} us"))
    return "\n".join(lines)


def bench_avoidance(scenario: str = "swap22", delay_s: float = 0.15,
                    methods: tuple[str, ...] = ("off", "none", "orca", "sample")
                    ) -> dict[str, Any]:
    """ControlLoop.tick time (all robots, avoidance included) through a whole offline
    scenario (`soccer.tools.scenarios`), per avoidance method: wall mean, p99 and max, and
    the thread's CPU time (a second, identical run; robust to other load), ms."""
    from dataclasses import replace

    from soccer.tools.scenarios import RunConfig, run_scenario

    out: dict[str, Any] = {"scenario": scenario, "delay_s": delay_s, "tick_ms": {}}
    for m in methods:
        cfg = replace(RunConfig(delay_s=delay_s), avoid=m)
        r = run_scenario(scenario, cfg, clock=time.perf_counter)
        ts = np.asarray(r["tick_s"]) * 1000.0
        cpu = np.asarray(run_scenario(scenario, cfg, clock=time.thread_time)["tick_s"]) * 1000.0
        out["tick_ms"][m] = {"robots": r["driven"], "ticks": int(ts.size),
                             "mean": float(ts.mean()), "p99": float(np.percentile(ts, 99)),
                             "max": float(ts.max()), "cpu_mean": float(cpu.mean()),
                             "cpu_p99": float(np.percentile(cpu, 99)),
                             "contacts": r["contacts"]}
    return out


def format_avoidance(res: dict[str, Any]) -> str:
    lines = [f"ControlLoop.tick with avoidance, {res['scenario']} at "
             f"{res['delay_s'] * 1000:.0f} ms (ms per tick, whole run)",
             f"{'avoid':<7} {'robots':>6} {'ticks':>6} {'mean':>7} {'p99':>7} {'max':>7} "
             f"{'cpu mean':>8} {'cpu p99':>8} {'contacts':>8}"]
    for m, r in res["tick_ms"].items():
        lines.append(f"{m:<7} {r['robots']:>6} {r['ticks']:>6} {r['mean']:>7.2f} "
                     f"{r['p99']:>7.2f} {r['max']:>7.2f} {r['cpu_mean']:>8.2f} "
                     f"{r['cpu_p99']:>8.2f} {r['contacts']:>8}")
    return "\n".join(lines)
