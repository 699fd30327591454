"""``rig bench tune --luminaires 12 --sensors 6``: least-power tunes of the virtual office.

Characterises every luminaire of the built-in office (``characterize-quick`` on the rig of
several luminaires: each luminaire's channels alone, into a temporary store) unless a
characterisation is given, draws ``sets`` target sets the model reaches by construction
(every head's predicted XYZ at random levels of all 48 channels, as E, x, y), and tunes
each on the virtual office (its heat sinks warm: :data:`WARM_S` virtual seconds at the
first levels). Reports the sets converged and their steps, each head's final ΔE*ab and
illuminance error, the final power against the least power of the linear programme on the
simulated gains (the model's optimum for the same targets), and the model step's time.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from rig.config.campaigns import load_campaign
from rig.config.rigs import load_rig
from rig.errors import InputError
from rig.run.session import start
from rig.tune import lighting
from rig.tune.targets import TargetsRequest
from sim.instruments.lighting_control import least_power, scale_model

WARM_S = 1800.0
LEVELS = (200, 800)
"""The random levels' range of each channel (a channel near full is where the warm
luminaire gives less than the model; near 0 the colour is below what the meter resolves)."""
OFFICE = ("virtual-office", 12, 6)
"""The built-in rig of several luminaires: its name, luminaires and heads."""


def targets_text(model, levels) -> str:
    """A targets file meeting every head's predicted XYZ at ``levels`` (J,)."""
    XYZ = model.predict(levels)
    lines = []
    for sensor, (X, Y, Z) in zip(model.sensors, XYZ, strict=True):
        s = X + Y + Z
        lines += ["[[targets]]", f'sensor = "{sensor}"', f"E = {Y:.6g}",
                  f"x = {X / s:.6f}", f"y = {Y / s:.6f}", ""]
    return "\n".join(lines)


def _stats(values) -> dict:
    values = np.asarray(values, dtype=np.float64)
    return {"median": float(np.median(values)), "max": float(values.max())}


def run_benchmark(sets: int = 100, seed: int = 23, luminaires: int = 12, sensors: int = 6,
                  db=None, characterization: int = 1, progress=None) -> dict:
    name, lum_count, head_count = OFFICE
    if (luminaires, sensors) != (lum_count, head_count):
        raise InputError(f"--luminaires {luminaires} --sensors {sensors}: the built-in rig of "
                         f"several luminaires, {name}, has {lum_count} and {head_count}; give "
                         "those (or --luminaires 1 --sensors 1 for the one-luminaire lab)")
    rig = load_rig(name)
    with tempfile.TemporaryDirectory() as folder:
        if db is None:
            db = Path(folder) / "office.sqlite"
            if progress:
                progress(f"characterising every luminaire of {name} (characterize-quick)")
            outcome = start(db, load_campaign("characterize-quick"), rig, progress=None)
            assert outcome.status == "completed", outcome.reason
            characterization = outcome.run_id
        from rig.config.virtual_lab import load_virtual_lab

        probe = TargetsRequest('[[targets]]\nsensor = "desk-1"\nE = 100\n', characterization,
                               meter_model="lab")
        model = lighting.lighting_model(db, probe, rig, load_virtual_lab().toml_text)
        rng = np.random.default_rng(seed)
        chosen = rng.integers(LEVELS[0], LEVELS[1] + 1, (sets, len(model.columns)))
        requests = [TargetsRequest(targets_text(model, levels), characterization,
                                   warmup_s=WARM_S, settle_s=0.0, source=f"set {i}",
                                   meter_model="lab")
                    for i, levels in enumerate(chosen)]
        if progress:
            progress(f"timing the model step on {sets} target sets")
        times = []
        for request in requests:
            mine = lighting.with_targets(model, request, rig)
            started = time.perf_counter()
            lighting.model_step(mine, _tolerances(request))
            times.append(1000 * (time.perf_counter() - started))
        if progress:
            progress(f"tuning {sets} target sets on the VIRTUAL office")
        started = time.perf_counter()
        results = lighting.start_many(db, requests, rig, model=model)
        wall_s = time.perf_counter() - started
    return _summary(results, requests, times, wall_s, seed)


def _tolerances(request):
    from sim.instruments.tuning import Tolerances

    return Tolerances(request.tolerance_de, request.tolerance_e)


def _summary(results, requests, times, wall_s, seed) -> dict:
    converged, steps, worst_de, worst_e, power_excess, plan_excess = 0, [], [], [], [], []
    for mine, outcome in results:
        last = outcome.steps[-1]
        converged += outcome.converged
        if outcome.converged:
            steps.append(len(outcome.steps))
        worst_de.append(float(np.nanmax(last.delta_e)))
        worst_e.append(float(np.nanmax(np.abs(last.e_error))))
        # against the programme's optimum on the simulated gains at full level: a lower bound
        # (a channel gives less than its full-level share below full: its dimming curve)
        optimum = least_power(mine.G, mine.D, mine.targets, mine.power).power_w
        power_excess.append(outcome.power_w / optimum - 1.0)
        # and against the programme's optimum on the model as the loop's last reading
        # corrected it (where the loop ended): is its end the least power it knows of?
        G, D = scale_model(mine.secant_G(last.levels), mine.D, last.levels / mine.max_level,
                           last.measured)
        corrected = least_power(G, D, mine.targets, mine.power).power_w
        plan_excess.append(outcome.power_w / corrected - 1.0)
    first = requests[0]
    return {
        "sets": len(results), "seed": seed, "levels": list(LEVELS), "warmup_s": WARM_S,
        "readings_per_step": first.readings, "max_steps": first.max_steps,
        "tolerance_de": first.tolerance_de, "tolerance_e": first.tolerance_e,
        "converged": converged, "steps": _stats(steps) if steps else None,
        "steps_histogram": {str(n): steps.count(n) for n in range(1, first.max_steps + 1)},
        "final_worst_head_delta_e": _stats(worst_de),
        "final_worst_head_e_error": _stats(worst_e),
        "power_above_lp_optimum": _stats(power_excess),
        "power_above_corrected_lp": _stats(plan_excess),
        "model_step_ms": _stats(times), "wall_s": wall_s,
    }


def format_result(result: dict) -> str:
    steps = result["steps"]
    p = result["power_above_lp_optimum"]
    return "\n".join([
        f"{result['sets']} target sets on the VIRTUAL office (12 luminaires, 6 heads; random "
        f"levels {result['levels'][0]}..{result['levels'][1]}, seed {result['seed']}), "
        f"{result['readings_per_step']} readings per step",
        f"converged: {result['converged']}/{result['sets']} (every head within ΔE*ab "
        f"{result['tolerance_de']:g} and {100 * result['tolerance_e']:g} %)",
        f"steps to converge: median {steps['median']:g}, max {steps['max']:g}  (histogram "
        f"{result['steps_histogram']})" if steps else "steps: none converged",
        f"final worst head: ΔE*ab median {result['final_worst_head_delta_e']['median']:.3f}, "
        f"max {result['final_worst_head_delta_e']['max']:.3f}; E error median "
        f"{100 * result['final_worst_head_e_error']['median']:.2f} %, max "
        f"{100 * result['final_worst_head_e_error']['max']:.2f} %",
        f"power against the LP optimum on the simulated gains at full level (a lower bound): "
        f"median {100 * p['median']:+.2f} %, max {100 * p['max']:+.2f} %",
        f"power against the LP optimum on the model as the last reading corrected it: median "
        f"{100 * result['power_above_corrected_lp']['median']:+.2f} %, max "
        f"{100 * result['power_above_corrected_lp']['max']:+.2f} %",
        f"model step (LP, whole levels, refinement on the tables): median "
        f"{result['model_step_ms']['median']:.1f} ms, max {result['model_step_ms']['max']:.1f} ms",
        f"wall time of the tunes: {result['wall_s']:.1f} s",
    ])
