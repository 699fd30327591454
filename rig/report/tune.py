"""``rig report`` of a tune run: its convergence and its final pattern, into one folder.

``summary.json`` (:func:`rig.tune.summary.tune_summary`: the target, every step's
levels, predicted and measured XYZ, ΔE*ab and illuminance error, the final pattern's
Ra, Rf, CCT, Duv and spectrum), ``tune-convergence.png`` (ΔE*ab and the illuminance
error per step against the tolerances), ``tune-spectrum.png`` (the final pattern's
characterised spectrum, each channel's part beneath it) and ``report.html``.
"""

from __future__ import annotations

import io
from html import escape
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from rig.io.output import prepare_output_dir, write_output  # noqa: E402
from rig.report.html import Image, image_html, page_html, table_html  # noqa: E402
from rig.report.summary import summary_json  # noqa: E402
from rig.report.write import VIRTUAL_BANNER  # noqa: E402
from rig.tune.model import tune_model  # noqa: E402
from rig.tune.request import TuneRequest  # noqa: E402
from rig.tune.summary import tune_summary  # noqa: E402
from sim.colour.grid import CANONICAL_GRID  # noqa: E402


def _png(figure) -> bytes:
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png")
    plt.close(figure)
    return buffer.getvalue()


def convergence_figure(summary: dict):
    steps = summary["steps"]
    target = summary["target"]
    index = np.arange(len(steps))
    figure, (left, right) = plt.subplots(1, 2, figsize=(10, 3.6), layout="constrained")
    left.semilogy(index, [s["delta_e"] for s in steps], "o-", color="C0")
    left.axhline(target["tolerance_de"], ls="--", color="grey", label="tolerance")
    left.set(xlabel="step", ylabel="ΔE*ab to target (Y = 100, D65)", xticks=index)
    left.legend()
    right.semilogy(index, [100 * max(abs(s["e_error"]), 1e-6) for s in steps], "s-",
                   color="C1")
    right.axhline(100 * target["tolerance_e"], ls="--", color="grey", label="tolerance")
    right.set(xlabel="step", ylabel="|illuminance error| (%)", xticks=index)
    right.legend()
    tag = " (VIRTUAL lab)" if summary["virtual"] else ""
    figure.suptitle(f"Tune {target['text']}, objective {target['objective']}{tag}")
    return figure


def spectrum_figure(summary: dict, model):
    final = summary["final"]
    levels = np.array(list(final["levels"].values()))
    wl = CANONICAL_GRID.wavelengths_nm
    figure, ax = plt.subplots(figsize=(8, 3.6), layout="constrained")
    ax.plot(wl, final["spectrum_W_m2_nm"], color="k", label="pattern")
    dark = model.spectra(np.zeros((1, 4), dtype=int))[0]
    for c, name in enumerate("RGBY"):
        alone = np.zeros((1, 4), dtype=int)
        alone[0, c] = levels[c]
        ax.plot(wl, model.spectra(alone)[0] - dark, lw=1, label=f"{name} at {levels[c]}",
                color=("C3", "C2", "C0", "C1")[c])
    ax.set(xlabel="wavelength (nm)", ylabel="spectral irradiance (W/(m² nm))",
           title=f"Final pattern: Ra {final['ra']:.1f}, Rf {final['rf']:.1f}, "
                 f"CCT {final['cct']:.0f} K, Duv {final['duv']:+.4f}")
    ax.legend(fontsize="small")
    return figure


def _pm(sem, form: str, scale: float = 1.0) -> str:
    """`` ± sem`` (a step's standard error); nothing for a step of one reading."""
    return "" if sem is None else f" ± {scale * sem:{form}}"


def write_tune_report(db, run_id: int, out_dir) -> Path:
    """Write the tune run's report into ``out_dir``; return the path of ``report.html``.
    A tune of several luminaires (``rig tune --targets``) has its own
    (:func:`rig.report.lighting_tune.write_lighting_tune_report`)."""
    from rig.report.lighting_tune import is_lighting_tune, write_lighting_tune_report
    from rig.store.store import Store

    with Store.existing(db, read_only=True) as store:
        store.require_runs(run_id)
        if is_lighting_tune(store.run(run_id)):
            return write_lighting_tune_report(db, run_id, out_dir)
    out_dir = prepare_output_dir(out_dir)
    summary = tune_summary(db, run_id)
    write_output(out_dir / "summary.json", summary_json(summary))
    target = summary["target"]
    rows = [[str(i), escape(s["phase"]), ", ".join(f"{k}={v}" for k, v in s["levels"].items()),
             " ".join(f"{v:.4g}" for v in s["predicted"].values()),
             " ".join(f"{v:.4g}" for v in s["measured"].values()),
             " ".join("–" if v is None else f"{v:.2g}" for v in s["measured_sem"].values()),
             str(s["readings"]), f"{s['delta_e']:.3f}{_pm(s['delta_e_sem'], '.3f')}",
             f"{100 * s['e_error']:+.2f}{_pm(s['e_error_sem'], '.2f', 100)} %",
             "–" if s["delta_uv"] is None else f"{s['delta_uv']:.4f}"]
            for i, s in enumerate(summary["steps"])]
    state = "converged" if summary["converged"] else f"not converged ({summary['reason']})"
    glance = (f"<p>Target {escape(target['text'])} (E = {target['E_lx']:.4g} lx, x = "
              f"{target['x']:.4f}, y = {target['y']:.4f}) at "
              f"{escape(target['sensor'] and 'sensor ' + target['sensor'] or 'the meter')}; "
              f"objective {escape(target['objective'])}; tolerances ΔE*ab "
              f"{target['tolerance_de']:g}, illuminance {100 * target['tolerance_e']:g} %; "
              f"{len(summary['steps'])} step(s), {escape(state)}. Data: "
              f"{escape(summary['measured_by'])}.</p>")
    body = [("glance", "At a glance", glance)]
    if summary["steps"]:
        convergence = Image("tune-convergence.png", _png(convergence_figure(summary)),
                            "delta E and illuminance error per step",
                            "ΔE*ab of each step's reading to the target (left) and its "
                            "illuminance error (right), the dashed lines the tolerances; "
                            "step 0 is the model's first guess.")
        steps_table = ("<p>Each step's reading is the mean of its readings, ± its standard "
                       "error; a target is met when each error plus twice its standard error "
                       "is within its tolerance.</p>"
                       + table_html(["step", "phase", "levels", "predicted X Y Z (lx)",
                                     "measured X Y Z (lx)", "standard error X Y Z (lx)",
                                     "readings", "ΔE*ab", "E error", "Δu'v'"], rows,
                                    "tune-steps", text_columns=3))
        model = tune_model(db, TuneRequest(target["text"], target["characterization"],
                                           scene=target["scene"], sensor=target["sensor"]))
        spectrum = Image("tune-spectrum.png", _png(spectrum_figure(summary, model)),
                         "spectrum of the final pattern",
                         "The final pattern's spectrum as characterised (black) and each "
                         "channel's part; Ra (CIE 13.3) and Rf (ANSI/IES TM-30-18) by "
                         "colour-science, CCT and Duv (Ohno 2013) of the last reading.")
        for image in (convergence, spectrum):
            write_output(out_dir / image.file_name, image.png)
        body += [("convergence", "Convergence", image_html(convergence) + steps_table),
                 ("spectrum", "Final pattern", image_html(spectrum))]
    page = out_dir / "report.html"
    title = f"Tune report: run {run_id}, {target['text']}"
    write_output(page, page_html(title, VIRTUAL_BANNER if summary["virtual"] else None, body))
    return page
