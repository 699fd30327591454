"""Images of a grid run's patterns from the per-channel transport (issue 11, item 3).

- :func:`pattern_table` lists a grid run's patterns with their ΔE (the stored
  comparison of the run with its simulation, when there is one);
- :func:`select_patterns` turns a selection (``study``, ``worst[:N]``, ``best[:N]``,
  ``default``, ``all`` or explicit ``R=..,G=..,B=..,Y=..`` patterns) into the patterns
  to render, each with why it was chosen;
- :func:`write_pattern_images` makes the patterns' images from the transport's basis
  images (no ray traced) in batches of :data:`BATCH` (one matrix product each),
  writes each as a PNG (and, for a selection, as an OpenEXR of XYZ in cd/m^2) on two
  threads, so that no more than a few batches of float images are ever in memory,
  with progress (count, rate, ETA) on stderr, and writes the index of what was
  written (``index.json``, ``index.csv``) last, also after Ctrl-C.
"""

from __future__ import annotations

import csv
import io
import json
import sys
import threading
import time
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rig.errors import InputError
from rig.io.images import Srgb8Encoder, png_bytes, write_exr
from rig.io.json_output import plain
from rig.io.output import write_output
from sim.instruments.channel_model import CHANNELS

STUDY_PATTERNS = ((100, 1000, 100, 1000), (600, 1000, 1000, 1000))
"""The study's two patterns (R, G, B, Y): its renders got the hue right and the
brightness wrong for these."""
SELECTION_WORDS = ("default", "study", "worst", "best", "all")
SELECTION_HELP = ("'default' (the study's two, R=100,G=1000,B=100,Y=1000 and "
                  "R=600,G=1000,B=1000,Y=1000, and the run's worst and best by ΔE*ab), "
                  "'study', 'worst[:N]', 'best[:N]', 'all', or a pattern R=..,G=..,B=..,Y=..; "
                  "several separated by ';'")


def pattern_name(levels) -> str:
    """``R0600_G1000_B1000_Y1000``: a pattern as a file name."""
    return "_".join(f"{c}{int(v):04d}" for c, v in zip(CHANNELS, levels, strict=True))


def pattern_text(levels, names=CHANNELS) -> str:
    """``R=600,G=1000,B=1000,Y=1000``: a pattern as ``--pattern`` takes it."""
    return ",".join(f"{c}={int(v)}" for c, v in zip(names, levels, strict=True))


@dataclass
class Chosen:
    """A pattern to render and why."""

    levels: tuple[int, int, int, int]
    roles: list[str] = field(default_factory=list)
    steps: list[int] = field(default_factory=list)
    """The grid run's step indices of this pattern (empty when not in the run)."""
    delta_e_1976: float | None = None
    delta_e_2000: float | None = None

    @property
    def name(self) -> str:
        return pattern_name(self.levels)


@dataclass(frozen=True)
class PatternTable:
    """A grid run's patterns: (N, 4) levels, their steps, ΔE*ab and ΔE00 (NaN without a
    stored comparison), one row per distinct pattern (repeats averaged)."""

    levels: np.ndarray
    steps: list
    delta_e_1976: np.ndarray
    delta_e_2000: np.ndarray
    compared: bool


def pattern_table(store, grid_run: int, char_run: int | None,
                  compared=None) -> PatternTable:
    """The run's patterns and, when it was simulated from ``char_run``, their ΔE
    (``compared``: that comparison, :func:`rig.analysis.comparison.compare_run`'s, when the
    caller has it already)."""
    from rig.analysis.comparison import compare_run
    from rig.store.readers import meter_frame, simulated_frame
    from rig.store.schema import LEVEL_COLUMNS

    readings = meter_frame(store, grid_run)
    readings = readings[readings["kind"] == "pattern"]
    if readings.empty:
        raise InputError(f"run {grid_run}: no pattern readings; --run takes a grid run "
                         "measured with the colour meter")
    simulated = char_run is not None and not simulated_frame(store, grid_run, char_run).empty
    frame = readings[["step_index", *LEVEL_COLUMNS]].copy()
    frame["dE76"], frame["dE00"] = np.nan, np.nan
    if simulated:
        found = compared if compared is not None else compare_run(store, grid_run, char_run)
        by_step = dict(zip(found.patterns["step_index"], range(len(found.patterns)),
                           strict=True))
        rows = frame["step_index"].map(by_step)
        ok = rows.notna().to_numpy()
        index = rows[ok].astype(int).to_numpy()
        frame.loc[ok, "dE76"] = found.comparison.delta_E_1976[index]
        frame.loc[ok, "dE00"] = found.comparison.delta_E_2000[index]
    grouped = frame.groupby(list(LEVEL_COLUMNS), sort=False)
    first = grouped["step_index"].min().sort_values()
    levels = np.array(first.index.to_list(), dtype=np.int64).reshape(-1, 4)
    by_pattern = grouped["step_index"].agg(lambda v: sorted(int(i) for i in v))
    steps = by_pattern.loc[first.index].tolist()
    mean = grouped[["dE76", "dE00"]].mean().loc[first.index]
    return PatternTable(levels, steps, mean["dE76"].to_numpy(), mean["dE00"].to_numpy(),
                        simulated)


def _count(word: str, item: str) -> int:
    _, _, n = item.partition(":")
    if not n:
        return 1
    if not n.isdigit() or int(n) < 1:
        raise InputError(f"--patterns {item!r}: expected {word}:N with N a whole number >= 1")
    return int(n)


def select_patterns(table: PatternTable, selection: str, grid_run: int) -> list[Chosen]:
    """The patterns a selection names, in the order named (a pattern chosen twice once,
    with both reasons); see :data:`SELECTION_HELP`."""
    from rig.analysis.rendering import parse_pattern

    chosen: dict[tuple, Chosen] = {}
    index = {tuple(int(v) for v in lv): i for i, lv in enumerate(table.levels)}

    def add(levels, role):
        levels = tuple(int(v) for v in levels)
        item = chosen.setdefault(levels, Chosen(levels))
        if role not in item.roles:
            item.roles.append(role)
        if levels in index:
            i = index[levels]
            item.steps = table.steps[i]
            d76, d00 = table.delta_e_1976[i], table.delta_e_2000[i]
            item.delta_e_1976 = None if np.isnan(d76) else float(d76)
            item.delta_e_2000 = None if np.isnan(d00) else float(d00)

    def ranked(worst: bool) -> np.ndarray:
        if not table.compared:
            raise InputError(f"run {grid_run}: the worst and best patterns need the run's "
                             "comparison with its simulation; run rig simulate --run "
                             f"{grid_run} --characterization CHAR first, or name patterns")
        values = np.where(np.isnan(table.delta_e_1976), -np.inf if worst else np.inf,
                          table.delta_e_1976)
        order = np.argsort(-values if worst else values, kind="stable")
        return order[np.isfinite(values[order])]

    items = [item.strip() for item in selection.split(";") if item.strip()]
    if not items:
        raise InputError(f"--patterns {selection!r}: nothing selected; expected "
                         f"{SELECTION_HELP}")
    for item in items:
        word = item.split(":")[0].lower()
        if ":" in item and word not in ("worst", "best"):
            raise InputError(f"--patterns {item!r}: only worst and best take a count (worst:N, "
                             f"best:N); expected {SELECTION_HELP}")
        if word == "default":
            items_default = ["study", "worst", "best"]
            for sub in items_default:
                for c in select_patterns(table, sub, grid_run):
                    for role in c.roles:
                        add(c.levels, role)
        elif word == "study":
            for levels in STUDY_PATTERNS:
                add(levels, "study")
        elif word in ("worst", "best"):
            n = _count(word, item)
            for i in ranked(word == "worst")[:n]:
                add(table.levels[i], f"{word} ΔE*ab" if n == 1 else f"{word} {n} ΔE*ab")
        elif word == "all":
            for levels in table.levels:
                add(levels, "all")
        elif "=" in item:
            add(parse_pattern(item), "named")
        else:
            raise InputError(f"--patterns {item!r}: not a selection; expected {SELECTION_HELP}")
    return list(chosen.values())


class PatternProgress:
    """``[####------] count/total images  rate/s  ETA`` on stderr at most once a second (a
    line each time, so a log file keeps the history), as the runner shows its steps."""

    def __init__(self, total: int, out=None, every_s: float = 1.0):
        self.total, self.out, self.every_s = total, out, every_s
        self.done = 0
        self.start = time.monotonic()
        self.last = self.start
        self.lock = threading.Lock()

    def step(self) -> None:
        with self.lock:
            self.done += 1
            now = time.monotonic()
            if self.out is not None and (now - self.last >= self.every_s
                                         or self.done == self.total):
                self.last = now
                self.show(now)

    WIDTH = 30

    def show(self, now: float) -> None:
        rate = self.done / max(now - self.start, 1e-9)
        left = (self.total - self.done) / rate if rate > 0 else float("inf")
        eta = time.strftime("%H:%M:%S", time.gmtime(left)) if left < 86400 * 30 else "?"
        filled = round(self.WIDTH * self.done / max(self.total, 1))
        bar = "#" * filled + "-" * (self.WIDTH - filled)
        self.out.write(f"  [{bar}] {self.done}/{self.total} images  {rate:.1f}/s  "
                       f"ETA {eta}\n")
        self.out.flush()


@dataclass(frozen=True)
class WrittenImages:
    """What :func:`write_pattern_images` wrote: the index rows, the files, the time."""

    entries: list
    index_json: Path
    index_csv: Path
    seconds: float
    interrupted: bool = False


BATCH = 16
"""Patterns whose images are made in one product of the basis images (a batch reuses the
basis from the CPU cache: 0.75 ms a pattern at 256 x 256 against 6 ms one by one)."""
IN_FLIGHT = 3 * BATCH
"""Images at most made and not yet written (memory: this many float images)."""


def write_pattern_images(synthesis, chosen: list[Chosen], out_dir: Path, *, exposure: float,
                         metadata: dict, exr: bool, progress="stderr", threads: int = 2,
                         index_extra: dict | None = None) -> WrittenImages:
    """Render and write each chosen pattern; see the module docstring.

    ``synthesis`` is a :class:`sim.render.solved.ChannelSynthesis` (CIE observer);
    every PNG has one ``exposure`` (cd/m^2 shown as sRGB 1.0), so brightness compares
    across patterns; ``metadata`` goes into every file (with the pattern's own);
    ``progress`` a stream, ``"stderr"`` (the process's at call time) or None.
    """
    if progress == "stderr":
        progress = sys.stderr
    out_dir = Path(out_dir)
    encoder = Srgb8Encoder(exposure)
    bar = PatternProgress(len(chosen), progress)
    started = time.perf_counter()
    entries: list[dict | None] = [None] * len(chosen)

    def one(i: int, XYZ: np.ndarray) -> None:
        c = chosen[i]
        meta = {**metadata, "pattern": pattern_text(c.levels),
                "exposure_cd_m2": f"{exposure:.6g}",
                "exposure": f"{exposure:.6g} cd/m^2 is shown as sRGB 1.0"}
        png = out_dir / f"{c.name}.png"
        write_output(png, png_bytes(encoder(XYZ), meta, compress_level=1), "--out", sync=False)
        entry = {"pattern": pattern_text(c.levels), **dict(zip(CHANNELS, c.levels, strict=True)),
                 "roles": c.roles, "steps": c.steps, "delta_e_1976": c.delta_e_1976,
                 "delta_e_2000": c.delta_e_2000, "png": png.name,
                 "mean_Y_cd_m2": float(XYZ[..., 1].mean())}
        if exr:
            path = out_dir / f"{c.name}.exr"
            write_exr(path, XYZ, {**meta, "units": "Y in cd/m^2 (XYZ, CIE 1931 2 degree)"},
                      "--out", sync=False)
            entry["exr"] = path.name
        entries[i] = entry
        bar.step()

    interrupted = False
    levels = np.array([c.levels for c in chosen], dtype=np.int64).reshape(-1, 4)
    with ThreadPoolExecutor(max(1, threads)) as pool:
        pending: deque = deque()
        try:
            for start in range(0, len(chosen), BATCH):
                batch = synthesis.images(levels[start:start + BATCH])
                for j, XYZ in enumerate(batch):
                    pending.append(pool.submit(one, start + j, XYZ))
                del batch
                while len(pending) > IN_FLIGHT - BATCH:
                    pending.popleft().result()
            while pending:
                pending.popleft().result()
        except KeyboardInterrupt:
            interrupted = True
            for future in pending:
                future.cancel()
    seconds = time.perf_counter() - started
    done = [e for e in entries if e is not None]
    index_json, index_csv = _write_index(out_dir, done, exposure, metadata, seconds,
                                         len(chosen), index_extra or {})
    if interrupted:
        raise KeyboardInterrupt
    return WrittenImages(done, index_json, index_csv, seconds)


def read_index(path: Path, option: str, channels=CHANNELS, hint: str = "") -> dict:
    """The ``index.json`` that :func:`write_pattern_images` writes, checked for what its
    readers take (``rig photograph --index``, ``rig report --renders``): a list ``images``
    whose entries name their ``pattern`` and ``png`` and give a whole level for each of
    ``channels``. Anything else is one :class:`InputError` naming ``option``, the file and
    what is wrong (``hint`` added where the file cannot be read)."""
    wrong = f"{option} {path}: not the index.json of rig render --run"
    try:
        index = json.loads(path.read_text(encoding="utf-8"))
    except OSError as error:
        raise InputError(f"{option} {path}: cannot read {path.name} ({error.strerror})"
                         f"{hint}") from None
    except ValueError as error:
        raise InputError(f"{wrong} ({error})") from None
    images = index.get("images") if isinstance(index, dict) else None
    if not isinstance(images, list):
        raise InputError(f"{wrong} (no list 'images')")
    for number, entry in enumerate(images, start=1):
        if not (isinstance(entry, dict) and isinstance(entry.get("png"), str)
                and isinstance(entry.get("pattern"), str)
                and all(isinstance(entry.get(c), int) and not isinstance(entry.get(c), bool)
                        for c in channels)):
            raise InputError(f"{option} {path}: image {number} has no 'pattern' and 'png' and "
                             f"whole levels {', '.join(channels)} (not the index.json of rig "
                             "render --run)")
    return index


INDEX_COLUMNS = ("pattern", *CHANNELS, "roles", "delta_e_1976", "delta_e_2000", "png", "exr",
                 "mean_Y_cd_m2", "steps")


def _write_index(out_dir: Path, entries: list, exposure: float, metadata: dict,
                 seconds: float, planned: int, extra: dict) -> tuple[Path, Path]:
    document = {"schema": "spectral-rig pattern images 1", **extra,
                "virtual": "VIRTUAL" in " ".join(map(str, metadata.values())),
                "metadata": metadata, "exposure_cd_m2": exposure, "planned": planned,
                "written": len(entries), "seconds": round(seconds, 3), "images": entries}
    if document["virtual"]:
        document["label"] = ("VIRTUAL: rendered from a virtual-lab characterisation "
                             "(simulated instruments), not from measurement")
    index_json = write_output(out_dir / "index.json",
                              json.dumps(plain(document), indent=1, allow_nan=False) + "\n")
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(INDEX_COLUMNS)
    for e in entries:
        writer.writerow(["" if e.get(k) is None else
                         ";".join(map(str, e[k])) if isinstance(e.get(k), list) else e[k]
                         for k in INDEX_COLUMNS])
    index_csv = write_output(out_dir / "index.csv", buffer.getvalue())
    return index_json, index_csv
