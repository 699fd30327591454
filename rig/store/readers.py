"""A store's tables as pandas frames: the readers of reports, comparisons and exports.

Each event frame has the event head (``step_index``, ``repeat``, for the meter
``head``, ``kind``, the levels), then one column per scalar data key of the
stream, named and typed as its descriptor says
(:data:`rig.store.schema.STREAM_DATA_KEYS`), then ``measured_at`` as UTC
datetimes and ``setting`` as stored (the JSON text of every luminaire's levels,
None for a one-luminaire run; :func:`rig.store.settings.decode_setting` reads it,
:func:`heads_frame` has it decoded). Booleans that a store written before the key
existed lacks are read as missing (``pd.NA``).
"""

from __future__ import annotations

import pandas as pd

from rig.errors import InputError
from rig.store.schema import (
    EVENT_KEYS,
    HEADED_STREAMS,
    LEVEL_COLUMNS,
    STREAM_DATA_KEYS,
    STREAM_TABLES,
)
from rig.store.settings import decode_setting
from rig.store.store import Store

_HEAD = {"step_index": "int64", "repeat": "int64", "kind": "object",
         **dict.fromkeys(LEVEL_COLUMNS, "int64")}
_PANDAS_DTYPES = {"number": "float64", "integer": "Int64", "boolean": "boolean",
                  "string": "object"}


def stream_columns(stream: str) -> dict[str, str]:
    """Column name -> pandas dtype of a stream's frame, in order."""
    scalars = {name: _PANDAS_DTYPES[key["dtype"]]
               for name, key in STREAM_DATA_KEYS[stream].items() if key["dtype"] != "array"}
    head = dict(_HEAD)
    if stream in HEADED_STREAMS:
        head = {"step_index": "int64", "repeat": "int64", "head": "object", **head}
    return {**head, **scalars, "measured_at": "object", "setting": "object"}


def _frame(store: Store, sql: str, params: tuple, dtypes: dict[str, str]) -> pd.DataFrame:
    columns, rows = store.rows(sql, params)
    frame = pd.DataFrame.from_records(rows, columns=columns)
    for column, dtype in dtypes.items():
        if dtype == "boolean":  # SQLite's 0/1 (or NULL) as a nullable boolean
            frame[column] = frame[column].astype("Int64").astype("boolean")
        else:
            frame[column] = frame[column].astype(dtype)
    return frame


def stream_frame(store: Store, run_id: int, stream: str) -> pd.DataFrame:
    """One row per event of ``stream`` of the run, ordered by (step_index, repeat, and
    head for the meter)."""
    store.require_runs(run_id)
    dtypes = stream_columns(stream)
    table = STREAM_TABLES[stream]
    frame = _frame(store, f"SELECT {', '.join(dtypes)} FROM {table} WHERE run_id = ? "
                   f"ORDER BY {', '.join(EVENT_KEYS[table][1:])}", (run_id,), dtypes)
    frame["measured_at"] = pd.to_datetime(frame["measured_at"], utc=True, format="ISO8601")
    return frame


def meter_frame(store: Store, run_id: int) -> pd.DataFrame:
    """The run's meter readings (X, Y, Z, Ev_lx, cie_x, cie_y in lx or 1; flags), one row
    per (step, repeat, head): ``head`` is '' where the rig has one head."""
    return stream_frame(store, run_id, "meter")


def heads_frame(store: Store, run_id: int, heads: tuple[str, ...] | None = None
                ) -> pd.DataFrame:
    """The meter readings of a many-luminaire, many-head run: :func:`meter_frame` (only
    ``heads``, when given, in the order given) with ``setting`` decoded (luminaire ->
    {channel: level}, None for a one-luminaire step) and one integer column per
    luminaire and channel of the run's settings, ``"L1.R"`` (its level; missing where a
    step's setting lacks the luminaire), after the levels."""
    frame = meter_frame(store, run_id)
    if heads is not None:
        unknown = sorted(set(heads) - set(frame["head"]))
        if unknown:
            raise InputError(f"{store.path}: run {run_id} has no readings of head(s) "
                             f"{', '.join(map(repr, unknown))} (it has "
                             f"{', '.join(map(repr, sorted(set(frame['head'])))) or 'none'})")
        order = {name: i for i, name in enumerate(heads)}
        frame = frame[frame["head"].isin(heads)]
        frame = frame.sort_values(["step_index", "repeat", "head"],
                                  key=lambda c: c.map(order) if c.name == "head" else c,
                                  kind="stable").reset_index(drop=True)
    where = f"{store.path}: run {run_id} meter reading setting"
    decoded = {text: decode_setting(text, where) for text in frame["setting"].dropna().unique()}
    flat = {text: {(luminaire, channel): level for luminaire, levels in setting.items()
                   for channel, level in levels.items()} for text, setting in decoded.items()}
    pairs = sorted(set().union(*flat.values()))
    table = pd.DataFrame([[flat[text].get(pair) for pair in pairs] for text in flat],
                         index=pd.Index(list(flat), dtype="object"),
                         columns=[f"{luminaire}.{channel}" for luminaire, channel in pairs],
                         dtype="Int64")
    levels = table.reindex(frame["setting"].to_numpy()).set_axis(frame.index)
    frame["setting"] = pd.Series([decoded.get(text) for text in frame["setting"]],
                                 index=frame.index, dtype="object")
    at = frame.columns.get_loc(LEVEL_COLUMNS[-1]) + 1
    return pd.concat([frame.iloc[:, :at], levels, frame.iloc[:, at:]], axis=1)


def spectra_frame(store: Store, run_id: int) -> pd.DataFrame:
    """The run's spectra's metadata, without the values (:meth:`Store.spectra_array`)."""
    return stream_frame(store, run_id, "spectrometer")


def simulated_frame(store: Store, grid_run_id: int, char_run_id: int) -> pd.DataFrame:
    """step_index, X, Y, Z (lx), software_version, computed_at; by step_index."""
    store.require_runs(grid_run_id, char_run_id)
    frame = _frame(store, "SELECT step_index, X, Y, Z, software_version, computed_at "
                   "FROM simulated_xyz WHERE grid_run_id = ? AND char_run_id = ? "
                   "ORDER BY step_index", (grid_run_id, char_run_id),
                   {"step_index": "int64", "X": "float64", "Y": "float64", "Z": "float64"})
    frame["computed_at"] = pd.to_datetime(frame["computed_at"], utc=True, format="ISO8601")
    return frame


def failures_frame(store: Store, run_id: int) -> pd.DataFrame:
    """The run's device failures, in the order they happened."""
    store.require_runs(run_id)
    columns, rows = store.rows("SELECT step_index, repeat, device, command, message, at "
                               "FROM failures WHERE run_id = ? ORDER BY failure_id", (run_id,))
    return pd.DataFrame.from_records(rows, columns=columns)
