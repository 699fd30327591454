"""The report's comparison images: renders of chosen patterns set against photographs.

The renders are a ``rig render --run`` folder (its ``index.json``: each pattern's PNG and,
for a selection, its OpenEXR of XYZ); the photographs, when there are any, a folder of
files named as the renders (``R0600_G1000_B1000_Y1000.tif``, or ``.tiff``, ``.exr``,
``.dng``, ``.nef``, ``.cr2``, ``.arw``, ``.jpg``), as ``rig photograph --index`` writes
them. For each of the first :data:`MAX_SHOWN` patterns of the index with a photograph,
:func:`rig.analysis.photo_comparison.compare_photo` sets the render against it (the same
rules as ``rig compare-image``) and its figures and ``summary.json`` are written into
``comparisons/<pattern>/`` of the report folder; a pattern without a photograph shows its
render alone.
"""

from __future__ import annotations

from dataclasses import dataclass
from html import escape
from pathlib import Path

from rig.analysis.pattern_images import read_index
from rig.errors import InputError
from rig.io.output import prepare_output_dir, write_output
from rig.report.html import Image, image_html, table_html

MAX_SHOWN = 12
"""Patterns shown at most (the index's first: a default selection lists the study's two,
then the worst and best)."""
PHOTO_SUFFIXES = (".tif", ".tiff", ".exr", ".dng", ".nef", ".cr2", ".arw", ".jpg", ".jpeg")


@dataclass(frozen=True)
class ImageSources:
    """Where the report finds its comparison images."""

    renders: Path
    """A ``rig render --run`` folder."""
    photos: Path | None = None
    camera: str = "nikon-5100"
    """The camera of the photographs (its sensitivities, for the chart fit)."""


def _photo(photos: Path | None, stem: str) -> Path | None:
    if photos is None:
        return None
    found = [photos / f"{stem}{suffix}" for suffix in PHOTO_SUFFIXES
             if (photos / f"{stem}{suffix}").is_file()]
    return found[0] if found else None


def _check_runs(index: dict, renders: Path, grid_run: int, char_run: int) -> None:
    for key, wanted, what in (("grid_run", grid_run, "grid run"),
                              ("characterization_run", char_run, "characterisation run")):
        if key in index and index[key] != wanted:
            raise InputError(f"--renders {renders}: rendered from {what} {index[key]}, but the "
                             f"report is of {what} {wanted}; render that run's patterns "
                             "(rig render --run) or report on the other run")


def build_comparisons(sources: ImageSources, out_dir: Path, grid_run: int,
                      char_run: int) -> dict:
    """Compare and write each shown pattern's images; returns the report's
    ``image_comparisons`` (plain values) with ``_images`` (HTML figures) for the page.
    The renders must come from ``grid_run`` and ``char_run``, the report's runs."""
    from rig.analysis.photo_comparison import FILES, compare_photo, summary_text
    from rig.report.photo_figures import write_figures
    from sim.camera.sensor import dataset_name
    from sim.errors import SimError

    try:
        dataset_name(sources.camera)
    except SimError as error:
        raise InputError(f"--camera {sources.camera}: {error}") from None
    renders = Path(sources.renders)
    photos = None if sources.photos is None else Path(sources.photos)
    if photos is not None and not photos.is_dir():
        raise InputError(f"--photos {photos}: not a folder")
    index = read_index(renders / "index.json", "--renders",
                       hint="; give the --out folder of rig render --run")
    _check_runs(index, renders, grid_run, char_run)
    entries = index["images"]
    shown, figures = [], []
    for entry in entries[:MAX_SHOWN]:
        stem = Path(entry["png"]).stem
        row = {key: entry.get(key) for key in ("pattern", "roles", "delta_e_1976",
                                               "delta_e_2000", "mean_Y_cd_m2")}
        row["render_png"] = str(renders / entry["png"])
        photo = _photo(photos, stem)
        row["photo"] = None if photo is None else str(photo)
        row["warnings"] = []
        try:
            render_png = (renders / entry["png"]).read_bytes()
        except OSError as error:
            raise InputError(f"--renders {renders}: cannot read {entry['png']}, listed in its "
                             f"index.json ({error.strerror})") from None
        caption = f"{entry['pattern']} ({', '.join(entry.get('roles') or [])})"
        if photo is None or not entry.get("exr"):
            row["comparison"] = None
            why = ("no photograph" if photo is None else
                   "no OpenEXR render (an --all folder has PNGs only)")
            figures.append(Image(f"render-{stem}.png", render_png, f"render of {caption}",
                                 f"Render of {caption}; {why}, so no comparison."))
            shown.append(row)
            continue
        try:
            summary, images = compare_photo(renders / entry["exr"], photo, sources.camera)
        except SimError as error:
            raise InputError(f"{photo}: {error}") from None
        folder = prepare_output_dir(out_dir / "comparisons" / stem)
        write_figures(folder, summary, images)
        write_output(folder / FILES["summary"], summary_text(summary))
        row["warnings"] = [f"{photo.name} {w}" for w in summary["warnings"]]
        row["comparison"] = {"folder": str(folder),
                             "brightness_ratio": summary["brightness_ratio"],
                             "delta_e00_region": summary["delta_e00"]["region"],
                             "chart_fit": summary["chart_fit"],
                             "virtual": summary["virtual"],
                             "photo_virtual": bool(summary["photo"]["virtual"])}
        stats = summary["delta_e00"]["region"]
        warned = "".join(f" Warning: {escape(w)}." for w in row["warnings"])
        for name, what in (("side_by_side", "render and photograph"),
                           ("delta_e00_map", "ΔE00 per pixel")):
            figures.append(Image(
                f"comparison-{stem}-{FILES[name].removesuffix('.png')}.png",
                (folder / FILES[name]).read_bytes(), f"{what}, {caption}",
                f"{what[0].upper()}{what[1:]}: {escape(caption)}. Brightness ratio photo / render "
                f"{summary['brightness_ratio']:.3f}; ΔE00 median {stats['median']:.2f}, "
                f"p95 {stats['p95']:.2f} over {stats['n']} pixels"
                + (" (VIRTUAL photograph)" if summary["photo"]["virtual"] else "") + "."
                + warned))
        shown.append(row)
    return {"renders": str(renders), "photos": None if photos is None else str(photos),
            "camera": sources.camera, "patterns_in_index": len(entries),
            "shown": shown, "renders_virtual": bool(index.get("virtual")),
            "photos_virtual": any(r["comparison"] and r["comparison"]["photo_virtual"]
                                  for r in shown),
            "warnings": [w for r in shown for w in r["warnings"]], "_images": figures}


def comparisons_section(comparisons: dict) -> str:
    def number(value, digits=2):
        return "–" if value is None else f"{value:.{digits}f}"

    rows = []
    for row in comparisons["shown"]:
        c = row["comparison"]
        rows.append([escape(row["pattern"]), escape(", ".join(row["roles"] or [])),
                     number(row["delta_e_1976"]),
                     number(c["brightness_ratio"], 3) if c else "–",
                     number(c["delta_e00_region"]["median"]) if c else "–",
                     number(c["delta_e00_region"]["p95"]) if c else "–",
                     ("VIRTUAL photograph" if c["photo_virtual"] else "photograph")
                     if c else "render only"])
    more = comparisons["patterns_in_index"] - len(comparisons["shown"])
    intro = (f"<p>Renders of chosen patterns (from <code>{escape(comparisons['renders'])}"
             "</code>) set against photographs of the room"
             + (f" (from <code>{escape(comparisons['photos'])}</code>, camera "
                f"{escape(comparisons['camera'])}, through its chart fit)" if comparisons["photos"]
                else "") + ". ΔE*ab is the meter's reading against the simulation of that "
             "pattern; the brightness ratio is photo / render luminance (median over the "
             "well-exposed region), the ΔE00 is per pixel over that region, after dividing "
             "the photograph by the ratio (docs/photographs.md)."
             + (f" {more} more patterns in the index are not shown." if more > 0 else "")
             + "</p>")
    virtual = [what for what, flag in (
        ("the renders come from a virtual-lab characterisation", comparisons["renders_virtual"]),
        ("the photographs from the virtual camera", comparisons["photos_virtual"])) if flag]
    if virtual:
        intro += f"<p><b>VIRTUAL</b> (simulated, not measured): {' and '.join(virtual)}.</p>"
    for warning in comparisons["warnings"]:
        intro += f'<p class="virtual">Warning: {escape(warning)}</p>'

    table = table_html(["pattern", "chosen as", "ΔE*ab meter", "brightness ratio",
                        "ΔE00 median", "ΔE00 p95", "against"], rows,
                       table_id="image-comparisons", text_columns=2)
    return intro + table + "".join(image_html(image) for image in comparisons["_images"])
