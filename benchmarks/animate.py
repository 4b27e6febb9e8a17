"""Speed of ``adrswarm.plot.animate``: seconds per GIF frame, blitted (what ``animate`` does)
against matplotlib's ``FuncAnimation.save`` with its PillowWriter (every frame redrawn whole),
on the same figure in the same run, rounds interleaved and the fastest of each kept.

The flight: a tracked micro pollination run (2 000 robots, 100 tracked, 1.0 s, 11 outputs), drawn
with a second Result (the fields halved) and the difference: 2 species x 3 panels.

Usage: ``python benchmarks/animate.py [--rounds N] [--dpi D]``
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
import time
from pathlib import Path


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--dpi", type=int, default=80)
    args = parser.parse_args(argv)

    from matplotlib import animation

    from adrswarm.plot.animate import _animation, _build, _species, _write_gif, flight_frames
    from adrswarm.result import make_result
    from adrswarm.scenarios import pollination
    from adrswarm.simulate import simulate

    sc = pollination(
        "par1", n_robots=2000, flowers_per_plant=160, t_end=1.0, output_every=0.1, hive=((4.0, 7.0), (6.0, 10.0))
    )
    a = simulate(sc, model="micro", seed=1, track=100)
    b = make_result(sc, "half", a["time"].values, 0.5 * a["concentration"].values, 0.5 * a["mass"].values)
    names = _species([a, b], ["B0", "B1"])
    n = a.sizes["time"]

    class _NoBar:
        def update(self, k):
            pass

    def figure():
        frames = [flight_frames(r, names) for r in (a, b)]
        return _build([a, b], ["micro", "half"], names, frames, True, None, 2, "viridis")

    best = {"blitted": math.inf, "redrawn": math.inf}
    with tempfile.TemporaryDirectory() as d:
        for _ in range(args.rounds):
            fig, draw = figure()
            t0 = time.perf_counter()
            _write_gif(fig, draw, n, Path(d) / "blit.gif", 8.0, args.dpi, _NoBar())
            best["blitted"] = min(best["blitted"], (time.perf_counter() - t0) / n)
            fig, draw = figure()
            t0 = time.perf_counter()
            _animation(fig, draw, n, 8.0).save(Path(d) / "full.gif", writer=animation.PillowWriter(fps=8), dpi=args.dpi)
            best["redrawn"] = min(best["redrawn"], (time.perf_counter() - t0) / n)
    report = {
        "frames": n,
        "dpi": args.dpi,
        "load_average": os.getloadavg()[0],
        **{f"{k}_s_per_frame": v for k, v in best.items()},
        "speed_up": best["redrawn"] / best["blitted"],
    }
    print(
        f"animate, {n} frames of 6 panels at dpi {args.dpi} (load average {report['load_average']:.1f}): "
        f"blitted {best['blitted']:.3f} s per frame, redrawn whole {best['redrawn']:.3f} s per frame: "
        f"{report['speed_up']:.1f}x faster"
    )
    return report


if __name__ == "__main__":
    main()
