"""
What every benchmark row shares: the :class:`Row` record, the timer and the scenario.
"""

import gc
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import yaml

from trajgen_ros.config import load_scenario, scenario_path
from trajgen_ros.core.scenario import parse_scenario

#: ROS time of t = 0 in the benchmark's messages [s] (a realistic epoch: 10-digit seconds).
START_TIME = 1_700_000_000.0
#: Agreement demanded between run_ins and the baseline INS (attitude [rad], velocity [m/s]).
INS_AGREEMENT = 1e-9
#: Segment types of the quick subset (first occurrence in default.yaml, duration capped).
QUICK_TYPES = ("accelerate", "coning", "paddling", "coning_precession", "custom")
QUICK_SEGMENT_S = 3.0

RATIO_MEANING = ("ratio = how many times better ours is: ours/baseline for rates (higher is "
                 "better), baseline/ours for costs and errors (lower is better); < 1 means "
                 "ours costs more")


@dataclass
class Row:
    """One benchmark result: ours against the baseline, same data, same run."""

    section: str
    name: str
    ours: float
    baseline: float
    unit: str
    higher_is_better: bool
    note: str = ""

    @property
    def ratio(self):
        """How many times better ours is (see :data:`RATIO_MEANING`)."""
        if self.higher_is_better:
            return self.ours / self.baseline
        return self.baseline / self.ours

    def as_dict(self):
        d = asdict(self)
        d["ratio"] = self.ratio
        return d


# --- timing --------------------------------------------------------------------------------------

def best_of(fn, repeat):
    """
    Best wall time [s] of ``repeat`` calls of ``fn`` and the last call's result.

    The garbage collector is run before, and disabled during, each call.
    """
    best = math.inf
    result = None
    for _ in range(max(1, int(repeat))):
        gc.collect()
        gc.disable()
        try:
            t0 = time.perf_counter()
            result = fn()
            best = min(best, time.perf_counter() - t0)
        finally:
            gc.enable()
    return best, result


# --- data ----------------------------------------------------------------------------------------

def bench_scenario_data(quick):
    """
    The YAML mapping of the bench scenario (:func:`bench_scenario`) and the file it comes from:
    the default scenario, or for ``quick`` its subset.
    """
    path = scenario_path("default")
    data = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
    if quick:
        segs = []
        for kind in QUICK_TYPES:
            seg = next(dict(s) for s in data["segments"] if s["type"] == kind)
            seg["duration_s"] = min(float(seg["duration_s"]), QUICK_SEGMENT_S)
            segs.append(seg)
        data["segments"] = segs
    return data, path


def bench_scenario(quick):
    """
    The default scenario, or for ``quick`` its subset: the first segment of each type in
    :data:`QUICK_TYPES`, each at most :data:`QUICK_SEGMENT_S` long.

    Returns
    -------
    scenario : Scenario
    label, short : str
        A description for the report and a short name for the table.
    """
    if not quick:
        return load_scenario("default"), "default.yaml", "default.yaml"
    data, path = bench_scenario_data(quick)
    data["name"] = "default_quick"
    return (parse_scenario(data, name="default_quick", source=str(path)),
            f"default.yaml quick subset ({', '.join(QUICK_TYPES)}; {QUICK_SEGMENT_S:g} s each)",
            "default.yaml subset")
