"""Benchmarks (not tests): the cost of the hot paths, reported, never asserted.

``python -m maglev_bringup.bench`` (or ``make bench``) prints one line per benchmark: the median
over repeated batches of the wall time per call in microseconds.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from typing import Callable, Dict

import numpy as np


def _per_call_us(fn: Callable[[], None], calls: int, batches: int) -> Dict[str, float]:
    fn()  # warm up
    samples = []
    for _ in range(batches):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        samples.append((time.perf_counter() - t0) / calls * 1e6)
    return {"median_us": statistics.median(samples), "min_us": min(samples),
            "max_us": max(samples), "calls": calls * batches}


def plant_step(calls: int, batches: int) -> Dict[str, float]:
    """One 1 ms step of the nonlinear plant (voltage drive, 1 substep), hovering."""
    from maglev_sim.plant import Plant

    plant = Plant()
    plant.reset(np.zeros(6))
    trim = plant.trim_currents()
    rng = np.random.default_rng(0)
    currents = [trim + 1e-3 * rng.standard_normal(14) for _ in range(16)]
    k = [0]

    def step():
        k[0] = (k[0] + 1) % 16
        plant.step(currents[k[0]], 1e-3)
    return _per_call_us(step, calls, batches)


def hall_measure_and_invert(calls: int, batches: int) -> Dict[str, float]:
    """Six Hall outputs from the plant's pose plus their exact inversion to gaps."""
    from maglev_sim.plant import Plant

    plant = Plant()
    plant.reset(np.zeros(6))

    def once():
        plant.hall.gaps(plant.hall_voltages())
    return _per_call_us(once, calls, batches)


BENCHMARKS = {"plant_step_1ms": plant_step, "hall_measure_invert": hall_measure_and_invert}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="maglev-bench", description=__doc__)
    parser.add_argument("--calls", type=int, default=2000)
    parser.add_argument("--batches", type=int, default=5)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    results = {name: fn(args.calls, args.batches) for name, fn in BENCHMARKS.items()}
    if args.json:
        json.dump(results, sys.stdout, indent=2)
        print()
    else:
        for name, r in results.items():
            print(f"{name:24s} median {r['median_us']:8.1f} us  (min {r['min_us']:.1f}, "
                  f"max {r['max_us']:.1f}, {r['calls']} calls)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
