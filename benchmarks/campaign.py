"""Feedback against the best fixed policy on a pollination campaign (docs/campaigns.md).

Every flight is flown on the micro model (the orchard) from the flowers the last one left. The
decision is the hive lane: the lower y edge of the 2 ft x 3 ft hive (the robots fly in +x, so the
lane decides which plants they sweep). Feedback plans each flight on the macro model from the
observed state (``--budget`` evenly spaced lanes, one macro run each); the fixed policy flies one
lane every flight, the best of every lane in ``--lanes`` by a whole macro campaign, then flown on
the micro model. Prints flights to the target, pollinated fraction and total waste per flight for
both, and the planning time as a ratio to the micro flight time measured in the same run.

    python benchmarks/campaign.py                  # 2000 robots, 2000 flowers per plant, 4 flights, target 0.45
    python benchmarks/campaign.py --flights 3 --lanes 0:15:5 --budget 4   # quicker
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

import adrswarm
from adrswarm.design import objectives as obj
from adrswarm.design.best_fixed import best_fixed_policy
from adrswarm.design.campaign import FixedPolicy, RecedingHorizon, campaign, moving_region


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", type=int, default=2000)
    ap.add_argument("--flowers", type=int, default=2000, help="flowers per plant")
    ap.add_argument("--flights", type=int, default=4)
    ap.add_argument("--target", type=float, default=0.45, help="pollinated fraction of all flowers")
    ap.add_argument("--budget", type=int, default=8, help="lanes tried per planned flight (evenly spaced over 0-14 ft)")
    ap.add_argument("--lanes", default="0:14:2", help="fixed lanes tried, start:stop:step [ft]")
    ap.add_argument("--refine", type=int, default=2, help="FV refine of the planning macro model")
    ap.add_argument("--lost-fraction", type=float, default=0.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", default=None, help="directory for both campaigns' files and the plot")
    args = ap.parse_args(argv)

    plan = adrswarm.scenarios.pollination(n_robots=args.robots, flowers_per_plant=args.flowers, output_every=None)
    template, lane, keep = moving_region(plan, 0, 1, 0.0, 14.0, name="lane")
    ties = [keep]
    lane_path = lane.targets[0]
    macro = {"fv": {"refine": args.refine}}
    common = {
        "flights": args.flights,
        "progress_objective": obj.eta_poll(),
        "waste_objective": obj.eta_waste(),
        "ties": ties,
        "lost_fraction": args.lost_fraction,
    }

    start, stop, step = (float(x) for x in args.lanes.split(":"))
    lanes = list(np.arange(start, stop + step / 2, step))
    t0 = time.perf_counter()
    best, macro_fixed = best_fixed_policy(
        template, [{lane_path: y} for y in lanes], target=args.target, options=macro, **common
    )
    t_sweep = time.perf_counter() - t0
    print(
        f"fixed lanes tried on macro ({len(lanes)} campaigns of {args.flights} flights, {t_sweep:.1f} s): "
        + ", ".join(f"{y:g}: {float(ds['progress'].values[-1]):.4f}" for y, ds in zip(lanes, macro_fixed))
    )
    print(f"best fixed lane: {best[lane_path]:g} ft")

    out = None if args.out is None else __import__("pathlib").Path(args.out)
    runs = {}
    for name, controller in (
        ("feedback", RecedingHorizon((lane,), obj.eta_poll(), method="grid", budget=args.budget, options=macro)),
        ("fixed", FixedPolicy(best)),
    ):
        runs[name] = campaign(
            template,
            controller,
            target=args.target,
            model="micro",
            seed=args.seed,
            out=None if out is None else out / name,
            overwrite=True,
            **common,
        )

    for name, ds in runs.items():
        print(f"\n{name}: {ds.attrs['controller']}")
        print("flight  lane[ft]  robots  pollinated  predicted  waste    total waste  plan[s]  flight[s]  plan/flight")
        for i in range(ds.sizes["flight"]):
            plan_t, fly_t = float(ds["plan_time_s"][i]), float(ds["flight_time_s"][i])
            print(
                f"{i + 1:>6}  {float(ds['decision:' + lane_path][i]):8.3f}  {float(ds['robots_flown'][i]):6.0f}  "
                f"{float(ds['progress'][i]):10.4f}  {float(ds['predicted'][i]):9.4f}  {float(ds['waste'][i]):.4f}"
                f"   {float(ds['total_waste'][i]):10.4f}  {plan_t:7.1f}  {fly_t:9.1f}  {plan_t / fly_t:11.2f}"
            )
        print(
            f"flights to {args.target:g}: {ds.attrs['flights_to_target']}; final pollinated "
            f"{float(ds['progress'][-1]):.4f}; total waste {float(ds['total_waste'][-1]):.4f}"
        )
    summary = {
        name: {
            "flights_to_target": ds.attrs["flights_to_target"],
            "pollinated": [round(float(v), 5) for v in ds["progress"].values],
            "total_waste": round(float(ds["total_waste"][-1]), 5),
        }
        for name, ds in runs.items()
    }
    print("\n" + json.dumps(summary))
    if out is not None:
        from adrswarm.design.campaign_plot import plot_campaign

        path = plot_campaign(list(runs.values()), out / "campaign.png", labels=list(runs), overwrite=True)
        print(f"plot -> {path}")


if __name__ == "__main__":
    main()
