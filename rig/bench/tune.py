"""``rig bench tune``: ``rig tune`` over random reachable targets on the virtual lab.

Characterises the virtual lab (``characterize-quick``, into a temporary store) unless a
characterisation is given, draws ``targets`` random targets the model reaches (the
predicted XYZ of random levels in 250..800: a dim, saturated colour is below what the
meter resolves to ΔE*ab 0.5, and the warm luminaire gives less than the model near full
level), and tunes each on the virtual lab with its heat sink warm (1800 virtual seconds
at the first levels). Reports the steps to converge (median, max), the model's first
guess against the meter (ΔE*ab and illuminance error, median and max), and the time of
the model step per objective (median and max over the targets of each one's best of
:data:`REPEATS`, after one warm-up call).
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from rig.config.campaigns import load_campaign
from rig.config.rigs import load_rig
from rig.run.session import start
from rig.tune import session
from rig.tune.model import tune_model
from rig.tune.request import TuneRequest
from sim.instruments.tuning import OBJECTIVES, LevelTables, model_step, xy_text

WARM_S = 1800.0
REPEATS = 3
"""Timed model steps per target and objective; the best is kept, as ``rig bench colour``
keeps the best of its repeats."""
LEVELS = (250, 800)


def random_targets(tables: LevelTables, count: int, seed: int, low: int = LEVELS[0],
                   high: int = LEVELS[1]) -> list[str]:
    """``count`` targets (``E=..,x=..,y=..``) the tables reach: random levels' XYZ."""
    levels = np.random.default_rng(seed).integers(low, high + 1, (count, 4))
    return [xy_text(Y, X / (X + Y + Z), Y / (X + Y + Z)) for X, Y, Z in tables.XYZ(levels)]


def _stats(values) -> dict:
    values = np.asarray(values, dtype=np.float64)
    return {"median": float(np.median(values)), "max": float(values.max())}


def _model_step_times(model, targets: list[str]) -> dict:
    out = {}
    for objective in OBJECTIVES:
        request = TuneRequest(targets[0], 1, objective=objective)
        model_step(model.tables, model.spectra, *request.target_xy(), objective=objective)
        times = []
        for target in targets:
            E, x, y = TuneRequest(target, 1).target_xy()
            best = np.inf
            for _ in range(REPEATS):  # the best of a few: a busy machine's pauses left out
                started = time.perf_counter()
                model_step(model.tables, model.spectra, E, x, y, objective=objective)
                best = min(best, 1000 * (time.perf_counter() - started))
            times.append(best)
        out[objective] = _stats(times)
    return out


def run_benchmark(targets: int = 100, seed: int = 19, db=None, characterization: int = 1,
                  progress=None) -> dict:
    with tempfile.TemporaryDirectory() as folder:
        if db is None:
            db = Path(folder) / "tune.sqlite"
            if progress:
                progress("characterising the virtual lab (characterize-quick)")
            assert start(db, load_campaign("characterize-quick"), load_rig("virtual"),
                         progress=None).status == "completed"
            characterization = 1
        model = tune_model(db, TuneRequest("E=1,x=0.3,y=0.3", characterization))
        chosen = random_targets(model.tables, targets, seed)
        if progress:
            progress(f"timing the model step on {targets} targets per objective")
        times = _model_step_times(model, chosen)
        if progress:
            progress(f"tuning {targets} targets on the virtual lab")
        requests = [TuneRequest(t, characterization, warmup_s=WARM_S, settle_s=0.0)
                    for t in chosen]
        started = time.perf_counter()
        outcomes = session.start_many(db, requests, load_rig("virtual"))
        wall_s = time.perf_counter() - started
    converged = [o for o in outcomes if o.converged]
    unresolved = [o for o in outcomes if not o.converged and "cannot resolve" in o.reason]
    first = [o.steps[0] for o in outcomes]
    return {
        "targets": targets, "seed": seed, "levels": list(LEVELS), "warmup_s": WARM_S,
        "readings_per_step": requests[0].readings, "max_steps": requests[0].max_steps,
        "tolerance_de": requests[0].tolerance_de, "tolerance_e": requests[0].tolerance_e,
        "max_readings": requests[0].max_readings,
        "converged": len(converged),
        "unresolved": len(unresolved),
        "unresolved_E_lx": [TuneRequest(chosen[outcomes.index(o)], 1).target_xy()[0]
                            for o in unresolved],
        "readings": _stats([s.readings for o in outcomes for s in o.steps]),
        "steps": _stats([len(o.steps) for o in converged]) if converged else None,
        "steps_histogram": {str(n): sum(len(o.steps) == n for o in converged)
                            for n in range(1, requests[0].max_steps + 1)},
        "first_guess_delta_e": _stats([s.delta_e for s in first]),
        "first_guess_e_error": _stats([abs(s.e_error) for s in first]),
        "model_step_ms": times,
        "wall_s": wall_s,
    }


def format_result(result: dict) -> str:
    steps = result["steps"]
    lines = [
        f"{result['targets']} random targets (levels {result['levels'][0]}..."
        f"{result['levels'][1]}, seed {result['seed']}), heat sink warmed "
        f"{result['warmup_s']:g} s, {result['readings_per_step']} readings per step",
        f"converged: {result['converged']}/{result['targets']} within ΔE*ab "
        f"{result['tolerance_de']:g} and {100 * result['tolerance_e']:g} % by two standard "
        f"errors; {result['unresolved']} stopped where the meter cannot resolve them "
        f"(at {', '.join(f'{E:g}' for E in result['unresolved_E_lx']) or '-'} lx)",
        f"readings per step: median {result['readings']['median']:g}, max "
        f"{result['readings']['max']:g} (at least {result['readings_per_step']}, at most "
        f"{result['max_readings']})",
        f"steps to converge: median {steps['median']:g}, max {steps['max']:g}  "
        f"(histogram {result['steps_histogram']})" if steps else "steps: none converged",
        f"model's first guess: ΔE*ab median {result['first_guess_delta_e']['median']:.2f}, "
        f"max {result['first_guess_delta_e']['max']:.2f}; illuminance error median "
        f"{100 * result['first_guess_e_error']['median']:.2f} %, max "
        f"{100 * result['first_guess_e_error']['max']:.2f} %",
    ]
    for objective, t in result["model_step_ms"].items():
        lines.append(f"model step, objective {objective:<4}: median {t['median']:.1f} ms, "
                     f"max {t['max']:.1f} ms")
    lines.append(f"wall time of the {result['targets']} tunes: {result['wall_s']:.1f} s")
    return "\n".join(lines)
