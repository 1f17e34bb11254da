"""CLI: `soccer-host experiment` (the paper's scenario, offline) and `bench control`."""

from __future__ import annotations

import json
import math
from pathlib import Path

import typer


def _floats(text: str, n: int | None, what: str) -> list[float]:
    try:
        vals = [float(x) for x in text.replace(" ", "").split(",") if x != ""]
    except ValueError as exc:
        raise typer.BadParameter(f"{what}: expected comma-separated numbers, got {text!r}") from exc
    if n is not None and len(vals) != n:
        raise typer.BadParameter(f"{what}: expected {n} numbers, got {text!r}")
    if not all(math.isfinite(v) for v in vals):
        raise typer.BadParameter(f"{what}: numbers must be finite")
    return vals


PAPER_DELAYS_MS, SCENARIO_DELAYS_MS = "150,800", "150,800,2000"


def _scenarios(names: str, avoid: str, delays_ms: str | None, controllers: str, seed: int,
               json_path: Path | None, instances: int = 1) -> None:
    import time

    from soccer.control.avoid import AVOID_METHODS
    from soccer.control.controllers import CONTROLLER_NAMES
    from soccer.tools.scenarios import SCENARIOS, RunConfig, format_rows, run_matrix

    chosen = list(SCENARIOS) if names.strip() == "all" else [
        n.strip() for n in names.split(",") if n.strip()]
    bad = [n for n in chosen if n not in SCENARIOS]
    if bad or not chosen:
        raise typer.BadParameter(f"unknown scenario(s) {bad}; choose from {list(SCENARIOS)}")
    methods = [m.strip() for m in avoid.split(",") if m.strip()]
    if not methods or any(m not in (*AVOID_METHODS, "off") for m in methods):
        raise typer.BadParameter(f"--avoid: choose from {(*AVOID_METHODS, 'off')}")
    ctl = "pfc-delay" if controllers == ",".join(CONTROLLER_NAMES) else (
        controllers.split(",")[0].strip())
    if ctl not in CONTROLLER_NAMES:
        raise typer.BadParameter(f"unknown controller {ctl!r}")
    # an explicit --delays-ms is honoured (even "150,800"); without it, the scenario table's
    delays = _floats(SCENARIO_DELAYS_MS if delays_ms is None else delays_ms, None, "--delays-ms")
    if not delays or min(delays) < 0 or max(delays) > 3000:
        raise typer.BadParameter("--delays-ms: need delays in [0, 3000] ms")
    t0 = time.perf_counter()
    rows = run_matrix(chosen, [d / 1000 for d in delays], methods,
                      RunConfig(controller=ctl, seed=seed, instances=instances))
    typer.echo(format_rows(rows))
    typer.echo(f"({len(rows)} runs in {time.perf_counter() - t0:.1f} s wall; controller {ctl})")
    if json_path:
        json_path.parent.mkdir(parents=True, exist_ok=True)
        json_path.write_text(json.dumps({"runs": rows}))
        typer.echo(f"wrote {json_path}")


def register(app: typer.Typer, bench: typer.Typer) -> None:
    app.command()(experiment)
    bench.command("swap")(bench_swap)
    bench.command("control")(bench_control)


def experiment(
    controllers: str = typer.Option("pid,fuzzy,pfc,pfc-delay,kanayama", help="comma list"),
    delays_ms: str | None = typer.Option(
        None, "--delays-ms", show_default=False,
        help=f"sensor delays, comma list \\[default: {PAPER_DELAYS_MS}; with --scenario "
        f"{SCENARIO_DELAYS_MS}]"),
    start: str = typer.Option("0,0,0", help="x,y,deg"),
    goal: str = typer.Option("2,2,90", help="x,y,deg"),
    seed: int = typer.Option(0, help="first seed"),
    seeds: int = typer.Option(10, help="number of seeds per controller and delay"),
    noise_mm: float = typer.Option(2.0, "--noise-mm", help="pose noise std (mm)"),
    noise_deg: float = typer.Option(math.degrees(0.01), "--noise-deg", help="heading std"),
    slip: float = typer.Option(0.03, help="wheel slip noise std (per 1 ms)"),
    cmd_loss: float = typer.Option(0.0, "--cmd-loss", help="probability a command is lost"),
    actuation_delay_ms: float = typer.Option(
        0.0, "--actuation-delay-ms", help="command issue -> wheels (radio hop), < period"
    ),
    actuation_known: bool = typer.Option(
        True, "--actuation-known/--actuation-unknown",
        help="controllers are configured with the actuation delay (or not)",
    ),
    control_period_ms: float = typer.Option(1000 / 60, "--control-period-ms"),
    camera_fps: float = typer.Option(60.0, "--camera-fps"),
    plant_hz: float = typer.Option(500.0, "--plant-hz", help="plant integration rate (Hz)"),
    ref_speed: float = typer.Option(0.8, "--ref-speed", help="reference max speed m/s"),
    ref_accel: float = typer.Option(1.0, "--ref-accel", help="reference max accel m/s^2"),
    settle_s: float = typer.Option(3.0, "--settle-s", help="simulated time after t_end"),
    sweep: bool = typer.Option(False, help="sweep delays 0..1000 ms step 100 instead"),
    ablation: bool = typer.Option(False, help="print the ablation table of docs/control.md"),
    paths: str = typer.Option(
        "", "--paths", help="varied paths (comma list, or 'all'): pfc-delay vs kanayama "
        "per path x delay x seeds, the long-delay table of docs/control.md",
    ),
    slow_down: bool = typer.Option(
        True, "--slow-down/--no-slow-down",
        help="cap the reference speed at delays over 1 s (soccer/control/params.py)",
    ),
    json_path: Path | None = typer.Option(None, "--json", help="write results here"),
    plot: Path | None = typer.Option(None, help="write a Fig. 5 style PNG here"),
    scenario: str = typer.Option(
        "", help="many-robot scenario(s), comma list or 'all': single, swap6, swap22, "
        "cross, pass, occupied (docs/control.md, 'Avoidance'); uses --delays-ms "
        "(default for scenarios 150,800,2000), --seed, --controllers (first)"),
    avoid: str = typer.Option("orca", help="with --scenario: comma list of orca, "
                              "sample, none, off"),
    instances: int = typer.Option(1, "--instances", min=1, max=4, help="with --scenario: "
                                  "control instances sharing the robots"),
) -> None:
    """Reproduce the paper's experiment offline (start -> goal, two sensor delays)."""
    import time

    if scenario:
        _scenarios(scenario, avoid, delays_ms, controllers, seed, json_path, instances)
        return

    from soccer.control.controllers import CONTROLLER_NAMES
    from soccer.tools.experiment import (
        Scenario,
        format_table,
        plot_results,
        run_experiment,
        summarise,
    )

    names = tuple(c.strip() for c in controllers.split(",") if c.strip())
    bad = [c for c in names if c not in CONTROLLER_NAMES]
    if bad or not names:
        raise typer.BadParameter(f"unknown controller(s) {bad}; choose from {CONTROLLER_NAMES}")
    delays = _floats(PAPER_DELAYS_MS if delays_ms is None else delays_ms, None,
                     "--delays-ms")
    if sweep:
        delays = [float(d) for d in range(0, 1001, 100)]
    if not delays or min(delays) < 0:
        raise typer.BadParameter("--delays-ms: need non-negative delays")
    if seeds < 1 or not 0 <= cmd_loss < 1 or slip < 0 or control_period_ms <= 0:
        raise typer.BadParameter("need seeds >= 1, 0 <= cmd-loss < 1, slip >= 0, period > 0")
    if not 0 <= actuation_delay_ms < control_period_ms:
        raise typer.BadParameter("need 0 <= actuation-delay-ms < control-period-ms")
    sx, sy, sd = _floats(start, 3, "--start")
    gx, gy, gd = _floats(goal, 3, "--goal")
    sc = Scenario(
        start=(sx, sy, math.radians(sd)), goal=(gx, gy, math.radians(gd)),
        controllers=names, delays_s=tuple(d / 1000 for d in delays), seed=seed, seeds=seeds,
        noise_xy_m=noise_mm / 1000, noise_theta_rad=math.radians(noise_deg), slip=slip,
        cmd_loss=cmd_loss, actuation_delay_s=actuation_delay_ms / 1000,
        actuation_known=actuation_known,
        control_period_s=control_period_ms / 1000, camera_fps=camera_fps,
        plant_hz=plant_hz, ref_max_speed=ref_speed, ref_max_accel=ref_accel,
        settle_s=settle_s, slow_down=slow_down,
    )
    t0 = time.perf_counter()
    if paths:
        from soccer.tools.ablation import PATHS, run_paths

        chosen = list(PATHS) if paths == "all" else [p.strip() for p in paths.split(",")]
        unknown = [p for p in chosen if p not in PATHS]
        if unknown:
            raise typer.BadParameter(f"--paths: unknown {unknown}; choose from {list(PATHS)}")
        typer.echo(run_paths(sc, chosen))
        typer.echo(f"({time.perf_counter() - t0:.1f} s wall)")
        return
    if ablation:
        from soccer.tools.ablation import run_ablation

        typer.echo(run_ablation(sc))
        typer.echo(f"({time.perf_counter() - t0:.1f} s wall)")
        return
    results = run_experiment(sc, keep_series=bool(json_path or plot))
    wall = time.perf_counter() - t0
    rows = summarise(results)
    typer.echo(format_table(rows))
    typer.echo(f"({len(results)} runs simulated in {wall:.2f} s wall)")
    if json_path:
        json_path.parent.mkdir(parents=True, exist_ok=True)
        doc = {"scenario": sc.to_json(), "summary": rows, "results": results,
               "wall_s": wall}
        json_path.write_text(json.dumps(doc))
        typer.echo(f"wrote {json_path}")
    if plot:
        plot.parent.mkdir(parents=True, exist_ok=True)
        plot_results(results, str(plot), title=f"start {start} -> goal {goal}")
        typer.echo(f"wrote {plot}")


def bench_swap(
    robots: int = typer.Option(6, "--robots", min=2, max=22),
    delay_ms: float = typer.Option(150.0, "--delay-ms", min=0.0, max=3000.0),
    split: str = typer.Option("no,yes", help="control over two instances: no, yes or both"),
    avoid: str = typer.Option("orca", help="orca, sample, none or off"),
    timeout_s: float = typer.Option(60.0, "--timeout-s", min=5.0),
    json_path: Path | None = typer.Option(None, "--json"),
) -> None:
    """Live mirror swap through `up` (issue 12, must-show 2): closest centres, contacts,
    time until all arrived; one control instance and two."""
    from soccer.tools.bench.swap import format_swap, run_swap

    modes = [m.strip() for m in split.split(",") if m.strip()]
    if not modes or any(m not in ("no", "yes") for m in modes):
        raise typer.BadParameter("--split: no, yes or no,yes")
    if avoid not in ("orca", "sample", "none", "off"):
        raise typer.BadParameter("--avoid: orca, sample, none or off")
    rows = [run_swap(robots, m == "yes", delay_ms, timeout_s, avoid) for m in modes]
    typer.echo(format_swap(rows))
    if json_path:
        json_path.parent.mkdir(parents=True, exist_ok=True)
        json_path.write_text(json.dumps(rows, indent=1))
        typer.echo(f"wrote {json_path}")


def bench_control(
    robots: str = typer.Option("1,22,1000", help="robot counts, comma list"),
    repeat: int = typer.Option(200, help="steps timed per case"),
    delay_ms: float = typer.Option(800.0, "--delay-ms", help="measurement age"),
    json_path: Path | None = typer.Option(None, "--json"),
    avoid: bool = typer.Option(
        True, "--avoid/--no-avoid",
        help="also time ControlLoop.tick with avoidance through the 22-robot swap",
    ),
) -> None:
    """Microseconds per control step (vectorised), plus one scikit-fuzzy evaluation."""
    from soccer.tools.bench.control import (
        bench_avoidance,
        bench_controllers,
        format_avoidance,
        format_bench,
    )

    counts = [int(x) for x in _floats(robots, None, "--robots")]
    res = bench_controllers(counts, repeat=repeat, delay_s=delay_ms / 1000)
    typer.echo(format_bench(res))
    if avoid:
        res["avoidance"] = bench_avoidance()
        typer.echo(format_avoidance(res["avoidance"]))
    if json_path:
        json_path.parent.mkdir(parents=True, exist_ok=True)
        json_path.write_text(json.dumps(res, indent=1))
        typer.echo(f"wrote {json_path}")
