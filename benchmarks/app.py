"""Time the design page's response to a slider move, against a full macro run measured in the same run.

    python benchmarks/app.py                        # pollination at its defaults, 5 moves
    python benchmarks/app.py --moves 9 --repeat 5
    python benchmarks/app.py --no-browser           # the server side only
    python benchmarks/app.py --screenshots docs/figures   # also the page's screenshots for docs/app.md

Baseline: the macro run of the scenario at its own settings (finite volumes, refine 8, every
output time), median of --repeat runs after a warm-up; the preview must answer well below it.

The objectives at the end of the scenario's own run and of the preview are printed side by side
(what the coarser preview costs in accuracy). Server side (no browser):
:func:`adrswarm.app.update.compute_update` for --moves new positions of the v slider (each a new
design: a macro preview run, the violation checks, objectives, figure), then the same positions
again (from the preview cache). Browser: ``adrswarm app`` in a child
process on 127.0.0.1, headless Chromium (/usr/bin/chromium) driven by Playwright; each move is one
key press on the v slider's handle, timed until the page shows the new ratio (the figure arrives
in the same update). Every figure is a median, also given as a ratio to the baseline (CPU seconds
of this process against the baseline's CPU seconds, wall against wall). The load average is
printed: this machine is shared, and wall times include contention.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from pathlib import Path

CHROMIUM = "/usr/bin/chromium"
V = "motions.flight.velocity[0]"


def _median_time(func, repeat: int) -> tuple[float, float]:
    """Median wall and CPU seconds of ``func()`` (CPU time of this process: less sensitive to the
    other jobs of a shared machine than the wall time)."""
    walls, cpus = [], []
    for _ in range(repeat):
        start, cpu = time.perf_counter(), time.process_time()
        func()
        walls.append(time.perf_counter() - start)
        cpus.append(time.process_time() - cpu)
    return statistics.median(walls), statistics.median(cpus)


def _wait(condition, timeout: float = 300.0, poll: float = 0.01) -> float:
    start = time.perf_counter()
    while not condition():
        if time.perf_counter() - start > timeout:
            raise TimeoutError("the page did not answer")
        time.sleep(poll)
    return time.perf_counter() - start


def server_side(scenario, moves: int) -> dict:
    from adrswarm.app.controls import controls_for
    from adrswarm.app.preview import Preview
    from adrswarm.app.update import compute_update

    controls = {c.name: c for c in controls_for(scenario)}
    v = controls[V]
    step = (v.variable.upper - v.variable.lower) / 200  # one slider step, as a key press moves it
    positions = [v.value - (i + 1) * step for i in range(moves)]
    preview = Preview()
    cold, runs, cpus, cached = [], [], [], []
    for x in positions:
        cpu = time.process_time()
        update = compute_update(scenario, list(controls.values()), {V: x}, preview)
        cpus.append(time.process_time() - cpu)
        cold.append(update.total_seconds)
        runs.append(update.preview_seconds)
    for x in positions:
        cached.append(compute_update(scenario, list(controls.values()), {V: x}, preview).total_seconds)
    return {
        "update_s": statistics.median(cold),
        "update_cpu_s": statistics.median(cpus),
        "preview_run_s": statistics.median(runs),
        "cached_update_s": statistics.median(cached),
    }


def browser_side(moves: int, screenshots: Path | None) -> dict:
    from playwright.sync_api import sync_playwright

    from adrswarm.app.page import css_class
    from adrswarm.app.server import spawned

    ratio = ".adr-at-end[data-name='ratio']"
    handle_selector = "." + css_class(V) + " .noUi-handle"
    with spawned(["pollination"]) as url, sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, headless=True)
        try:
            page = browser.new_page(viewport={"width": 1280, "height": 1000})
            start = time.perf_counter()
            page.goto(url)
            page.wait_for_selector(ratio, timeout=600_000)
            load = time.perf_counter() - start
            text = lambda: page.locator(ratio).first.inner_text()  # noqa: E731
            if screenshots is not None:
                screenshots.mkdir(parents=True, exist_ok=True)
                page.screenshot(path=str(screenshots / "app.png"), full_page=True)
            handle = page.locator(handle_selector)
            times = []
            for key in ["ArrowLeft"] * moves + ["ArrowRight"] * moves:  # new designs, then cached ones
                before = text()
                handle.focus()
                handle.press(key)
                times.append(_wait(lambda old=before: text() != old))
            if screenshots is not None:
                handle.press("End")
                page.wait_for_selector(".adr-violation-list", timeout=600_000)
                page.screenshot(path=str(screenshots / "app_violation.png"), full_page=True)
        finally:
            browser.close()
    return {
        "page_load_s": load,
        "browser_move_s": statistics.median(times[:moves]),
        "browser_cached_move_s": statistics.median(times[moves:]),
        "browser_moves_s": [round(t, 3) for t in times],
    }


def main() -> None:
    import adrswarm
    from adrswarm.app.objectives import values_at
    from adrswarm.app.preview import Preview

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--moves", type=int, default=5, help="slider moves timed (each a new design)")
    parser.add_argument("--repeat", type=int, default=3, help="baseline runs")
    parser.add_argument("--browser", action=argparse.BooleanOptionalAction, default=True)
    parser.add_argument("--screenshots", type=Path, default=None, help="write app.png, app_violation.png here")
    args = parser.parse_args()

    scenario = adrswarm.scenarios.pollination()
    adrswarm.simulate(scenario, model="macro")  # warm-up: compiled kernels loaded
    load_before = os.getloadavg()[0]
    baseline, baseline_cpu = _median_time(lambda: adrswarm.simulate(scenario, model="macro"), args.repeat)
    figures = {"baseline_full_macro_s": baseline, "baseline_full_macro_cpu_s": baseline_cpu}
    figures.update(server_side(scenario, args.moves))
    figures["objectives_full"] = values_at(adrswarm.simulate(scenario, model="macro"), scenario)
    figures["objectives_preview"] = values_at(Preview().run(scenario), scenario)
    if args.browser and os.path.exists(CHROMIUM):
        figures.update(browser_side(args.moves, args.screenshots))
    elif args.browser:
        print(f"(no Chromium at {CHROMIUM}: browser timings skipped)")
    figures["load_average"] = [round(load_before, 2), round(os.getloadavg()[0], 2)]
    print(json.dumps({k: (round(v, 4) if isinstance(v, float) else v) for k, v in figures.items()}))
    for name, full in figures["objectives_full"].items():
        preview = figures["objectives_preview"][name]
        print(f"{name} at the end: full {full:.4f}, preview {preview:.4f} ({100 * (preview / full - 1):+.1f} %)")
    print(f"{'measure':<34} {'seconds':>9} {'/ full macro run':>17}")
    for key, value in figures.items():
        if key.endswith("_s") and isinstance(value, float):
            base = baseline_cpu if key.endswith("_cpu_s") else baseline  # CPU against CPU, wall against wall
            print(f"{key:<34} {value:9.3f} {value / base:17.3f}")
    print(f"load average (1 min) before / after: {figures['load_average'][0]} / {figures['load_average'][1]}")


if __name__ == "__main__":
    main()
