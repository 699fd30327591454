"""Exporting a run's stream as parquet or CSV, with the run's provenance kept.

Streams: ``meter``, ``spectrometer`` and ``tune`` (the frames of
:mod:`rig.store.readers`: a meter reading's ``head``, every event's ``setting`` as its
JSON text; a spectrum adds one float64 column per wavelength, named by its value in
nm, ``"380"``, ``"380.5"``), and ``simulated``: the simulated XYZ of a grid run from
a characterisation run, with the levels (and setting) of each step. Every export has a
leading ``virtual`` column, so simulated data stays marked outside the store;
parquet also keeps the run record (without the TOML texts) as schema metadata
under ``spectral_rig.run``.
"""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import pandas as pd

from rig.errors import InputError
from rig.io.output import check_output_path, write_output
from rig.io.tables import csv_text
from rig.store import readers
from rig.store.schema import LEVEL_COLUMNS
from rig.store.store import Store

FORMATS = ("parquet", "csv")
EXPORT_STREAMS = ("meter", "spectrometer", "tune", "simulated")


def _spectra_with_values(store: Store, run_id: int) -> pd.DataFrame:
    frame = readers.spectra_frame(store, run_id)
    if len(frame):
        _, wavelength_nm, values = store.spectra_array(run_id)
        names = [np.format_float_positional(w, trim="-") for w in wavelength_nm]
        frame = pd.concat([frame, pd.DataFrame(values, columns=names)], axis=1)
    return frame


def _simulated(store: Store, run_id: int, char_run_id: int | None) -> pd.DataFrame:
    if char_run_id is None:
        raise InputError(f"run {run_id}: the simulated stream needs --characterization "
                         "CHAR_RUN, the characterisation run it was simulated from")
    simulated = readers.simulated_frame(store, run_id, char_run_id)
    if simulated.empty:
        raise InputError(f"run {run_id}: not simulated from run {char_run_id}; run rig "
                         f"simulate --run {run_id} --characterization {char_run_id} first")
    record = store.run(run_id)
    stream = "meter" if "meter" in record.streams else record.streams[0]
    steps = readers.stream_frame(store, run_id, stream).drop_duplicates("step_index")
    frame = steps[["step_index", "kind", *LEVEL_COLUMNS, "setting"]].merge(simulated,
                                                                          on="step_index")
    frame.insert(1, "characterization_run", char_run_id)
    return frame


def run_frame(store: Store, run_id: int, stream: str | None,
              char_run_id: int | None = None) -> pd.DataFrame:
    """The frame of a run's stream; ``stream`` may be left out when the run has one."""
    record = store.run(run_id)
    if stream is None:
        if len(record.streams) != 1:
            raise InputError(f"{store.path}: run {run_id} has streams "
                             f"{', '.join(record.streams)}; choose one with --stream "
                             f"({', '.join(EXPORT_STREAMS)})")
        stream = record.streams[0]
    if stream not in EXPORT_STREAMS:
        raise InputError(f"--stream {stream!r}: allowed values: {', '.join(EXPORT_STREAMS)}")
    if stream == "simulated":
        frame = _simulated(store, run_id, char_run_id)
    elif stream not in record.streams:
        raise InputError(f"{store.path}: run {run_id} has no {stream!r} stream (it has "
                         f"{', '.join(record.streams)}, and simulated)")
    elif stream == "spectrometer":
        frame = _spectra_with_values(store, run_id)
    else:  # meter readings, a tune's steps: the stream's columns as stored
        frame = readers.stream_frame(store, run_id, stream)
    frame.insert(0, "virtual", record.virtual)
    return frame


def export_run(store: Store, run_id: int, path: str | Path, format: str = "parquet",
               stream: str | None = None, char_run_id: int | None = None) -> Path:
    """Write a run's stream to ``path`` as parquet or csv; return the path."""
    if format not in FORMATS:
        raise InputError(f"--format {format!r}: allowed values: {', '.join(FORMATS)}")
    path = check_output_path(path)
    frame = run_frame(store, run_id, stream, char_run_id)
    if format == "csv":
        return write_output(path, csv_text(frame))
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pandas(frame, preserve_index=False)
    record = store.run(run_id)
    run_info = {k: v for k, v in record.__dict__.items()
                if k not in ("campaign_toml", "rig_toml", "lab_toml")}
    metadata = {**(table.schema.metadata or {}),
                b"spectral_rig.run": json.dumps(run_info, default=str).encode()}
    buffer = io.BytesIO()
    pq.write_table(table.replace_schema_metadata(metadata), buffer)
    return write_output(path, buffer.getvalue())
