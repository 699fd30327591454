"""The store's schema as data: tables, columns, the streams' data keys, and their SQL.

One definition serves every SQL dialect the store speaks: :func:`schema_sql`
renders it for a dialect (``sqlite``, ``postgresql``). The event tables are not written
out by hand: each stream's columns follow from its data keys
(:data:`STREAM_DATA_KEYS`), the same keys its descriptor stores and every
event is checked against. Column by column, with units: ``docs/storage.md``.

Kept apart from :mod:`rig.store.store`, which writes and reads it, as data is
kept apart from the code that uses it.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

from rig.errors import StoreError
from sim.instruments.channels import CHANNELS

SCHEMA_VERSION = 4
"""Version 2 added ``battery_low`` to meter readings and ``averages`` and ``saturated``
to spectra; version 3 the runs' ``run_kind`` and the ``tune`` stream of ``rig tune``;
version 4 the meter readings' ``head`` and every event's ``setting`` (many luminaires,
many meter heads) (see :data:`MIGRATIONS`)."""
RUN_KINDS = ("campaign", "tune")
"""What a run is: a campaign's plan (``rig run``), or a closed loop (``rig tune``)."""
STATUSES = ("running", "completed", "interrupted", "failed", "stopped")
FINAL_STATUSES = STATUSES[1:]
KINDS = ("pattern", "dark", "reference")
OVEREXPOSED_COMMAND = "measure (overexposed)"
"""``failures.command`` of a step the spectroradiometer refused as overexposed (the
specbos's error code 120): the step saturated; it has no spectrum (rig.analysis.saturation)."""
BLOB_DTYPES = {"<f4": 4, "<f8": 8}
BUSY_TIMEOUT_S = 10.0
"""How long a write waits for another connection's write lock before failing."""
LEVEL_COLUMNS = tuple(f"level_{c}" for c in CHANNELS)
"""The columns of a reading that hold its pattern, in channel order."""
DTYPES = ("number", "integer", "boolean", "string", "array")
"""The dtypes a data key may have (event-model's names, ``integer`` added)."""


def _key(dtype: str, units: str | None = None, *, nullable: bool = False, **extra) -> dict:
    return {"dtype": dtype, "shape": ["wavelength_count"] if dtype == "array" else [],
            "units": units, "nullable": nullable, **extra}


METER_DATA_KEYS: dict[str, dict[str, Any]] = {
    "X": _key("number", "lx", source="meter XYZ mode"),
    "Y": _key("number", "lx", source="meter XYZ mode"),
    "Z": _key("number", "lx", source="meter XYZ mode"),
    "Ev_lx": _key("number", "lx", source="meter Evxy mode"),
    "cie_x": _key("number", "1", source="meter Evxy mode"),
    "cie_y": _key("number", "1", source="meter Evxy mode"),
    "error_code": _key("string", nullable=True),
    "low_luminance": _key("boolean"),
    "battery_low": _key("boolean"),
    "raw_frames": _key("string"),
}


def spectrometer_data_keys(spectral_unit: str = "W/(m^2 nm)") -> dict[str, dict[str, Any]]:
    """The spectrometer stream's keys; ``spectral_unit`` is the unit of the values."""
    return {
        "wavelength_nm": _key("array", "nm", encoding="grid"),
        "spectral_values": _key("array", spectral_unit, encoding="blob"),
        "integration_time_s": _key("number", "s", nullable=True,
                                   source="the time the instrument integrated (auto or fixed)"),
        "averages": _key("integer", "1"),
        "saturated": _key("boolean", nullable=True,
                          source="the instrument's saturation flag; null: it did not say"),
        "X": _key("number", "lx", nullable=True, source="spectrometer"),
        "Y": _key("number", "lx", nullable=True, source="spectrometer"),
        "Z": _key("number", "lx", nullable=True, source="spectrometer"),
        "raw_header": _key("string"),
    }


TUNE_DATA_KEYS: dict[str, dict[str, Any]] = {
    **{f"predicted_{c}": _key("number", "lx", source="the channel model at the step's levels")
       for c in "XYZ"},
    **{f"measured_{c}": _key("number", "lx", source="the step's meter reading") for c in "XYZ"},
    "delta_e": _key("number", "1", source="ΔE*ab measured to target, each at Y = 100, D65"),
    "e_error": _key("number", "1", source="measured illuminance / target - 1"),
    "phase": _key("string", source="'model' (the model step) or 'correction'"),
}
"""A ``rig tune`` step: what the model predicted at its levels and what the meter read."""

STREAM_DATA_KEYS = {"meter": METER_DATA_KEYS, "spectrometer": spectrometer_data_keys(),
                    "tune": TUNE_DATA_KEYS}
STREAMS = tuple(STREAM_DATA_KEYS)
"""A campaign run's streams are named after the instruments of its campaign; a tune run
has ``meter`` and ``tune``."""
STREAM_TABLES = {"meter": "meter_readings", "spectrometer": "spectra", "tune": "tune_steps"}


@dataclass(frozen=True)
class Column:
    name: str
    type: str
    """``integer``, ``real``, ``text``, ``blob`` or ``boolean``."""
    not_null: bool = False
    check: str | None = None
    """An SQL condition on the column, valid in every dialect."""
    references: str | None = None
    """``table(column)`` of a foreign key."""
    default: str | None = None
    """An SQL literal the column takes when an insert leaves it out (and, added to a
    table, in the rows already there)."""


@dataclass(frozen=True)
class Table:
    name: str
    columns: tuple[Column, ...]
    key: str | None = None
    """A column that is an integer primary key the database numbers itself."""
    primary_key: tuple[str, ...] = ()
    unique: tuple[tuple[str, ...], ...] = ()
    checks: tuple[str, ...] = ()
    """Table conditions; ``{octet_length}`` stands for the dialect's byte-length function."""


_STORED_TYPE = {"number": "real", "integer": "integer", "boolean": "boolean", "string": "text"}


def event_columns(data_keys: dict[str, dict[str, Any]]) -> tuple[Column, ...]:
    """The storage columns of a stream's data keys: scalars one column each (NOT NULL
    unless nullable), an ``grid`` array three (start, step, count), a ``blob`` array two
    (the values' dtype and their bytes)."""
    columns: list[Column] = []
    for name, key in data_keys.items():
        if key["dtype"] != "array":
            columns.append(Column(name, _STORED_TYPE[key["dtype"]],
                                  not_null=not key.get("nullable", False)))
        elif key["encoding"] == "grid":
            stem = name.removesuffix("_nm")
            columns += [Column(f"{stem}_start_nm", "real", not_null=True),
                        Column(f"{stem}_step_nm", "real", not_null=True,
                               check=f"{stem}_step_nm > 0"),
                        Column(f"{stem}_count", "integer", not_null=True,
                               check=f"{stem}_count > 0")]
        else:
            columns += [Column("value_dtype", "text", not_null=True,
                               check="value_dtype IN ('<f4', '<f8')"),
                        Column(name, "blob", not_null=True)]
    return tuple(columns)


_EVENT_HEAD = (
    Column("run_id", "integer", not_null=True, references="runs(run_id)"),
    Column("step_index", "integer", not_null=True, check="step_index >= 0"),
    Column("repeat", "integer", not_null=True, check="repeat >= 0"),
    Column("kind", "text", not_null=True, check=f"kind IN {KINDS}"),
    *(Column(c, "integer", not_null=True) for c in LEVEL_COLUMNS),
)
_MEASURED_AT = Column("measured_at", "text", not_null=True)
HEAD = Column("head", "text", not_null=True, default="''")
"""The meter head that read (its name in the rig); '' is the one head of a one-head rig
and of every reading stored before version 4."""
SETTING = Column("setting", "text")
"""The levels of every luminaire at the step, as JSON (:mod:`rig.store.settings`); NULL
for a one-luminaire run (its levels are the whole truth) and before version 4."""
HEADED_STREAMS = ("meter",)
"""The streams whose events are one per meter head: several rows per step, keyed by head."""


ADDED_IN_2 = {"meter": ("battery_low",), "spectrometer": ("averages", "saturated"),
              "tune": ()}
"""Data keys that version 2 added, per stream: NULL in rows written before it."""


def _event_table(stream: str) -> Table:
    checks = ()
    if stream == "spectrometer":
        checks = ("{octet_length}(spectral_values) = wavelength_count * "
                  "CASE value_dtype WHEN '<f4' THEN 4 ELSE 8 END",)
    # The columns version 2 added take NULL in every store, new or upgraded, as an upgraded
    # one's older rows hold it: one table definition, so rows move between stores (`rig
    # sync`); a new run's descriptor still requires them.
    columns = tuple(Column(c.name, c.type) if c.name in ADDED_IN_2[stream] else c
                    for c in event_columns(STREAM_DATA_KEYS[stream]))
    key: tuple[str, ...] = ("run_id", "step_index", "repeat")
    head = _EVENT_HEAD
    if stream in HEADED_STREAMS:  # the head after the step it read, as it keys the row
        key += ("head",)
        head = (*_EVENT_HEAD[:3], HEAD, *_EVENT_HEAD[3:])
    # the setting last: where adding it to an older table puts it
    return Table(STREAM_TABLES[stream], head + columns + (_MEASURED_AT, SETTING),
                 unique=(key,), checks=checks)


_RUN_KIND = Column("run_kind", "text", not_null=True, check=f"run_kind IN {RUN_KINDS}",
                   default="'campaign'")
_DESCRIPTORS = Table("descriptors", (
    Column("run_id", "integer", not_null=True, references="runs(run_id)"),
    Column("stream", "text", not_null=True, check=f"stream IN {STREAMS}"),
    Column("data_keys", "text", not_null=True), Column("created_at", "text", not_null=True)),
    primary_key=("run_id", "stream"))

TABLES = (
    Table("schema_version", (Column("version", "integer", not_null=True),
                             Column("created_at", "text", not_null=True))),
    Table("migrations", (Column("from_version", "integer", not_null=True),
                         Column("to_version", "integer", not_null=True),
                         Column("software_version", "text", not_null=True),
                         Column("at", "text", not_null=True))),
    Table("runs", (
        Column("run_id", "integer"), Column("uid", "text", not_null=True),
        Column("campaign_name", "text", not_null=True),
        Column("campaign_toml", "text", not_null=True), Column("rig_toml", "text", not_null=True),
        Column("software_version", "text", not_null=True),
        Column("device_identities", "text", not_null=True),
        Column("virtual", "boolean", not_null=True), Column("plan_steps", "integer"),
        Column("started_at", "text", not_null=True), Column("stopped_at", "text"),
        Column("status", "text", not_null=True, check=f"status IN {STATUSES}"),
        Column("stop_reason", "text"), Column("lab_toml", "text"), _RUN_KIND),
        key="run_id", unique=(("uid",),)),
    _DESCRIPTORS,
    *(_event_table(stream) for stream in STREAMS),
    Table("failures", (
        Column("failure_id", "integer"),
        Column("run_id", "integer", not_null=True, references="runs(run_id)"),
        Column("step_index", "integer", not_null=True), Column("repeat", "integer"),
        Column("device", "text", not_null=True), Column("command", "text", not_null=True),
        Column("message", "text", not_null=True), Column("at", "text", not_null=True)),
        key="failure_id"),
    Table("run_log", (
        Column("log_id", "integer"),
        Column("run_id", "integer", not_null=True, references="runs(run_id)"),
        Column("at", "text", not_null=True), Column("message", "text", not_null=True)),
        key="log_id"),
    Table("simulated_xyz", (
        Column("grid_run_id", "integer", not_null=True, references="runs(run_id)"),
        Column("char_run_id", "integer", not_null=True, references="runs(run_id)"),
        Column("step_index", "integer", not_null=True),
        Column("X", "real"), Column("Y", "real"), Column("Z", "real"),
        Column("software_version", "text", not_null=True),
        Column("computed_at", "text", not_null=True)),
        unique=(("grid_run_id", "char_run_id", "step_index"),)),
)
TABLE_NAMES = tuple(t.name for t in TABLES)
TABLES_BY_NAME = {t.name: t for t in TABLES}
EVENT_KEYS = {table: TABLES_BY_NAME[table].unique[0] for table in STREAM_TABLES.values()}
"""Per event table: the columns that key an event (one row per step and repeat, and per
head for the meter's)."""
COLUMN_NAMES = {c.name.lower(): c.name for t in TABLES for c in t.columns}
"""Lower-case column name -> its spelling in the schema (``x`` -> ``X``)."""

DIALECTS = {
    "sqlite": {"integer": "INTEGER", "real": "REAL", "text": "TEXT", "blob": "BLOB",
               "boolean": "INTEGER", "key": "INTEGER PRIMARY KEY AUTOINCREMENT",
               "octet_length": "length"},
    "postgresql": {"integer": "BIGINT", "real": "DOUBLE PRECISION", "text": "TEXT",
                   "blob": "BYTEA", "boolean": "BOOLEAN",
                   "key": "BIGINT GENERATED ALWAYS AS IDENTITY PRIMARY KEY",
                   "octet_length": "octet_length"},
}
"""Per dialect: the SQL type of each column type, of a self-numbering key, and the name
of the byte-length function. SQLite keeps booleans as 0/1 integers; PostgreSQL's integers
are 64-bit as SQLite's are, and its keys, like AUTOINCREMENT's, are never reused.

Column names are written unquoted, so PostgreSQL folds them to lower case (``X`` is
``x`` there); :data:`COLUMN_NAMES` gives each its spelling here, for the names a query
returns."""


def column_sql(column: Column, dialect: str) -> str:
    words = DIALECTS[dialect]
    parts = [column.name, words[column.type]]
    if column.not_null:
        parts.append("NOT NULL")
    if column.default is not None:
        parts.append(f"DEFAULT {column.default}")
    checks = [column.check] if column.check else []
    if column.type == "boolean" and dialect == "sqlite":
        checks.append(f"{column.name} IN (0, 1)")
    parts += [f"CHECK ({check})" for check in checks]
    if column.references:
        parts.append(f"REFERENCES {column.references}")
    return " ".join(parts)


def table_sql(table: Table, dialect: str) -> str:
    words = DIALECTS[dialect]
    lines = [f"{c.name} {words['key']}" if c.name == table.key else column_sql(c, dialect)
             for c in table.columns]
    if table.primary_key:
        lines.append(f"PRIMARY KEY ({', '.join(table.primary_key)})")
    lines += [f"UNIQUE ({', '.join(u)})" for u in table.unique]
    lines += [f"CHECK ({check.format(octet_length=words['octet_length'])})"
              for check in table.checks]
    return f"CREATE TABLE {table.name} (\n    " + ",\n    ".join(lines) + "\n)"


def schema_sql(dialect: str = "sqlite") -> list[str]:
    """The statements that create an empty store of :data:`SCHEMA_VERSION`."""
    return [table_sql(table, dialect) for table in TABLES]


def add_column_sql(table: str, column: Column, dialect: str = "sqlite") -> str:
    return f"ALTER TABLE {table} ADD COLUMN {column_sql(column, dialect)}"


def migrations_sql(dialect: str = "sqlite") -> dict[int, list[str]]:
    """Statements that take a store from version N to N + 1, in ``dialect``. A run's
    descriptors are rewritten by the migration too (the keys added, nullable, since older
    rows lack them)."""
    return {
        1: [add_column_sql("meter_readings", Column("battery_low", "boolean"), dialect),
            add_column_sql("spectra", Column("averages", "integer"), dialect),
            add_column_sql("spectra", Column("saturated", "boolean"), dialect),
            table_sql(TABLES_BY_NAME["migrations"], dialect)],
        # 3: the run's kind, the tune stream's table, and descriptors that accept the
        # stream: a column's CHECK cannot be altered in SQLite, so the table is rebuilt
        2: [add_column_sql("runs", _RUN_KIND, dialect),
            table_sql(_before_4(TABLES_BY_NAME["tune_steps"]), dialect),
            table_sql(Table("descriptors_v3", _DESCRIPTORS.columns,
                            primary_key=_DESCRIPTORS.primary_key), dialect),
            "INSERT INTO descriptors_v3 (run_id, stream, data_keys, created_at) "
            "SELECT run_id, stream, data_keys, created_at FROM descriptors",
            "DROP TABLE descriptors",
            "ALTER TABLE descriptors_v3 RENAME TO descriptors"],
        3: _to_4_sql(dialect),
    }


def _before_4(table: Table) -> Table:
    """An event table as versions before 4 created it: without the setting."""
    return Table(table.name, tuple(c for c in table.columns if c != SETTING),
                 unique=table.unique, checks=table.checks)


def added_in_4_sql(dialect: str) -> list[str]:
    """The columns of version 4, added: the meter readings' ``head`` (every row so far
    read by a rig's one head: '') and every event's ``setting`` (NULL)."""
    return [add_column_sql("meter_readings", HEAD, dialect),
            *(add_column_sql(STREAM_TABLES[s], SETTING, dialect) for s in STREAMS)]


def _to_4_sql(dialect: str) -> list[str]:
    """4: the meter readings' ``head`` (in their key) and every event's ``setting``."""
    added = added_in_4_sql(dialect)
    if dialect == "postgresql":  # the key altered in place, so the grants on the table stay
        return [*added,
                # the name PostgreSQL gave the key of version 1's CREATE TABLE
                "ALTER TABLE meter_readings DROP CONSTRAINT "
                "meter_readings_run_id_step_index_repeat_key",
                "ALTER TABLE meter_readings ADD UNIQUE "
                f"({', '.join(EVENT_KEYS['meter_readings'])})"]
    # as versions 2 and 3 created the table, the columns of 4 added at its end
    table = TABLES_BY_NAME["meter_readings"]
    before = Table(table.name, (*(c for c in table.columns if c not in (HEAD, SETTING)),
                                HEAD, SETTING), unique=(EVENT_KEYS[table.name][:-1],))
    return [*added, *meter_rebuild_sql(table_sql(before, dialect))]


_OLD_KEY = re.compile(r"UNIQUE\s*\(\s*run_id\s*,\s*step_index\s*,\s*repeat\s*\)",
                      re.IGNORECASE)
_CREATE = re.compile(r"^\s*CREATE\s+TABLE\s+\"?meter_readings\"?\s*\(", re.IGNORECASE)


def meter_rebuild_sql(create_sql: str) -> list[str]:
    """SQLite statements that give the table ``meter_readings`` the key of version 4,
    (run_id, step_index, repeat, head): SQLite cannot alter a table's UNIQUE, so the table
    is made again from its own definition (``create_sql``, as ``sqlite_master`` holds it,
    the columns of 4 added), the key alone changed, and every row copied, as it is.

    Its own definition, not this code's: a store upgraded from version 1 keeps version
    1's columns (nullable values), and each of its rows must fit the new table."""
    rebuilt, keys = _OLD_KEY.subn(f"UNIQUE ({', '.join(EVENT_KEYS['meter_readings'])})",
                                  create_sql)
    rebuilt, names = _CREATE.subn("CREATE TABLE meter_readings_v4 (", rebuilt)
    if (keys, names) != (1, 1):
        raise StoreError("damaged store: the table meter_readings is not as schema 3 made "
                         f"it (its definition: {' '.join(create_sql.split())[:300]})")
    return [rebuilt,
            "INSERT INTO meter_readings_v4 SELECT * FROM meter_readings ORDER BY rowid",
            "DROP TABLE meter_readings",
            "ALTER TABLE meter_readings_v4 RENAME TO meter_readings"]


MIGRATIONS = migrations_sql("sqlite")
"""The migrations of an SQLite store (see :func:`migrations_sql`)."""
