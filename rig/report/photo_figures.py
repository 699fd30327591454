"""The figures of a render against a photograph: side by side on one display exposure, and
the per-pixel ΔE00 map with its colour bar (``rig compare-image``, the report's
comparison images). Anything VIRTUAL says so in the figure and in its PNG metadata."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from rig.analysis.photo_comparison import FILES, VIRTUAL_TEXT
from rig.io.output import write_output


def _figure_bytes(figure, virtual: bool) -> bytes:
    import matplotlib.pyplot as plt

    from rig import __version__

    metadata = {"Software": f"spectral-rig {__version__} compare-image"}
    if virtual:
        metadata["Description"] = VIRTUAL_TEXT
        metadata["VIRTUAL"] = "yes"
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", metadata=metadata)
    plt.close(figure)
    return buffer.getvalue()


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _outline(ax, rectangle) -> None:
    if rectangle is None:
        return
    from matplotlib.patches import Rectangle

    x0, y0, x1, y1 = rectangle
    ax.add_patch(Rectangle((x0 - 0.5, y0 - 0.5), x1 - x0, y1 - y0, fill=False,
                           edgecolor="#E69F00", linewidth=1.5))


def side_by_side_figure(render_rgb, photo_rgb, summary: dict, rectangle=None):
    """Render and photograph side by side, at their pixels (nearest neighbour)."""
    plt = _pyplot()
    height, width = render_rgb.shape[:2]
    panel = 5.0
    fig, axes = plt.subplots(1, 2, figsize=(2 * panel + 0.4, panel * height / width + 1.1),
                             dpi=100, layout="constrained")
    ratio = summary["brightness_ratio"]
    titles = (f"render: {Path(summary['render']['path']).name}",
              f"photograph: {Path(summary['photo']['path']).name}"
              + ("" if not summary["display"]["photo_divided_by_ratio"]
                 else f"\n(divided by the brightness ratio {ratio:.4g})"))
    for ax, image, title in zip(axes, (render_rgb, photo_rgb), titles, strict=True):
        ax.imshow(image, interpolation="nearest")
        ax.set_title(title, fontsize=9)
        ax.set_xticks([])
        ax.set_yticks([])
        _outline(ax, rectangle)
    head = (f"exposure {summary['display']['exposure_Y_cd_m2']:.3g} cd/m² = display white; "
            f"white balance {summary['display']['white_balance']}")
    if summary["virtual"]:
        head = "VIRTUAL (simulated, not measured) — " + head
    fig.suptitle(head, fontsize=9, color="#B00000" if summary["virtual"] else "black")
    return fig


def delta_e_figure(delta_E00, summary: dict, rectangle=None):
    """The per-pixel ΔE00 map with its colour bar; invalid pixels grey."""
    plt = _pyplot()
    height, width = delta_E00.shape
    fig, ax = plt.subplots(figsize=(6.4, 5.0 * height / width + 1.0), dpi=100,
                           layout="constrained")
    finite = delta_E00[np.isfinite(delta_E00)]
    top = max(1.0, float(np.percentile(finite, 99))) if finite.size else 1.0
    cmap = plt.get_cmap("viridis").with_extremes(bad="0.6")
    shown = np.ma.masked_invalid(delta_E00)
    image = ax.imshow(shown, cmap=cmap, vmin=0.0, vmax=top, interpolation="nearest")
    bar = fig.colorbar(image, ax=ax, extend="max" if finite.size and finite.max() > top
                       else "neither")
    bar.set_label("ΔE00 (CIEDE2000)")
    stats = summary["delta_e00"]["region"]
    title = (f"ΔE00 per pixel ({summary['region']['rule']} region: mean {stats['mean']:.2f}, "
             f"median {stats['median']:.2f}, p95 {stats['p95']:.2f})\ngrey: clipped or missing"
             " in the photograph")
    if summary["virtual"]:
        title = "VIRTUAL (simulated, not measured)\n" + title
    ax.set_title(title, fontsize=9, color="#B00000" if summary["virtual"] else "black")
    ax.set_xticks([])
    ax.set_yticks([])
    _outline(ax, rectangle)
    return fig


def write_figures(out: Path, summary: dict, images: dict) -> None:
    virtual = summary["virtual"]
    figure = side_by_side_figure(images["render"], images["photo"], summary,
                                 images["rectangle"])
    write_output(out / FILES["side_by_side"], _figure_bytes(figure, virtual))
    figure = delta_e_figure(images["delta_E00"], summary, images["rectangle"])
    write_output(out / FILES["delta_e00_map"], _figure_bytes(figure, virtual))
