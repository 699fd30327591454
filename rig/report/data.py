"""What a tolerance report reads from the store: the runs, the comparison, the references.

Every failure a user can act on (no such store, unknown run, a run that was
never simulated, a characterisation run that is ambiguous) is an
:class:`rig.errors.InputError` with a one-line message saying what to do.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from rig.analysis.comparison import RunComparison, compare_run
from rig.errors import InputError, StoreError
from rig.store.device_changes import device_changes, steps_after
from rig.store.readers import meter_frame, simulated_frame
from rig.store.schema import LEVEL_COLUMNS
from rig.store.store import RunRecord, Store

WHITE = "D65"
"""CIELAB reference white of the report; colours are compared at Y = 100 (relative)."""


@dataclass(frozen=True)
class ReportData:
    """Everything the summary, the figures and the page are made from."""

    store_path: Path | str
    """The store, as --db named it (a file, or a PostgreSQL URL)."""
    grid: RunRecord
    characterization: RunRecord
    compared: RunComparison
    references: pd.DataFrame
    """The grid run's kind == 'reference' meter readings, by step (may be empty)."""
    simulation_software_version: str
    device_changes: tuple = ()
    """The grid run's accepted device changes (``rig resume --accept-device-change``), each
    with the steps measured after it (:func:`rig.store.device_changes.steps_after`)."""

    @property
    def virtual(self) -> bool:
        """True when any of the data came from the virtual (simulated) lab."""
        return self.grid.virtual or self.characterization.virtual

    @property
    def levels(self) -> np.ndarray:
        """(N, 4) int64 dimmer levels R, G, B, Y of each compared reading."""
        return self.compared.patterns[list(LEVEL_COLUMNS)].to_numpy(dtype=np.int64)

    @property
    def delta_E_1976(self) -> np.ndarray:
        return self.compared.comparison.delta_E_1976

    @property
    def delta_E_2000(self) -> np.ndarray:
        return self.compared.comparison.delta_E_2000


def _record(store: Store, run_id: int, role: str) -> RunRecord:
    try:
        return store.run(run_id)
    except StoreError as error:
        raise InputError(f"{role} run {run_id}: {error}") from None


def simulated_from(store: Store, grid_run_id: int) -> list[int]:
    """Ids of the characterisation runs the grid run has a stored simulation from."""
    return [r.run_id for r in store.runs() if r.run_id != grid_run_id
            and not simulated_frame(store, grid_run_id, r.run_id).empty]


def resolve_characterization(store: Store, grid_run_id: int, char_run_id: int | None) -> int:
    """The given characterisation run, or the only one the grid run was simulated from."""
    if char_run_id is not None:
        return char_run_id
    found = simulated_from(store, grid_run_id)
    if len(found) == 1:
        return found[0]
    if not found:
        raise InputError(f"run {grid_run_id}: not simulated yet; run rig simulate --db "
                         f"{store.path} --run {grid_run_id} --characterization CHAR_RUN")
    raise InputError(f"run {grid_run_id} was simulated from runs "
                     f"{', '.join(map(str, found))}; choose one with --characterization")


def load_report_data(store_path: str | Path, grid_run_id: int,
                     char_run_id: int | None = None,
                     compared: RunComparison | None = None) -> ReportData:
    """Read a grid run, its simulation from ``char_run_id`` (or the only one), and compare
    (``compared``: the comparison with white :data:`WHITE`, when the caller has it)."""
    with Store.existing(store_path) as store:
        grid = _record(store, grid_run_id, "grid")
        if "meter" not in grid.streams:
            raise InputError(f"run {grid_run_id} ({grid.campaign_name}) has no meter readings; "
                             "a report needs a grid run measured with the colour meter")
        char_run_id = resolve_characterization(store, grid_run_id, char_run_id)
        characterization = _record(store, char_run_id, "characterisation")
        if compared is None:
            compared = compare_run(store, grid_run_id, char_run_id, white=WHITE)
        readings = meter_frame(store, grid_run_id)
        simulated = simulated_frame(store, grid_run_id, char_run_id)
        changes = device_changes(store.run_log(grid_run_id))
    references = readings[readings["kind"] == "reference"].reset_index(drop=True)
    versions = sorted(set(simulated["software_version"]))
    measured = list(zip(readings["step_index"].tolist(),
                        readings["measured_at"].dt.to_pydatetime(), strict=True))
    return ReportData(store_path, grid, characterization, compared, references,
                      ", ".join(versions), tuple(steps_after(changes, measured)))
