"""``rig store upgrade --db PATH``: migrate a store to the current schema, keeping a backup;
``rig sync --from A --to B [--run N]``: copy runs from one store into another."""

from __future__ import annotations

from rig.commands import DB_HELP, RUN_ID, add_command
from rig.store.migrate import upgrade_store


def register(subparsers) -> None:
    parser = add_command(subparsers, "store",
                         description="A store of an older schema is refused until it is "
                         "upgraded; the upgrade keeps a backup copy and changes no reading.")
    action = parser.add_subparsers(dest="action", required=True, metavar="ACTION")
    upgrade = action.add_parser("upgrade", help="migrate a store to the current schema "
                                "(a backup of the file is kept as PATH.v<N>.bak)")
    upgrade.add_argument("--db", required=True, metavar="DB", help=DB_HELP)
    upgrade.set_defaults(func=run_upgrade)
    init = action.add_parser("init", help="create an empty store (the tables, in an empty "
                             "PostgreSQL database: as the role that is to own them)")
    init.add_argument("--db", required=True, metavar="DB", help=DB_HELP)
    init.set_defaults(func=run_init)

    sync = add_command(subparsers, "sync",
                       description="Copy runs (finished or not) from one store into another, "
                       "e.g. from a rig PC's SQLite file into the lab's PostgreSQL server. "
                       "Runs are matched by their UUID, so a second sync copies nothing and "
                       "a run resumed on the rig since adds only its new rows; a run new to "
                       "the target gets the target's next run number.")
    sync.add_argument("--from", dest="source", required=True, metavar="DB",
                      help="the store to copy from (read only)")
    sync.add_argument("--to", dest="target", required=True, metavar="DB",
                      help="the store to copy into (created if it does not exist)")
    sync.add_argument("--run", type=RUN_ID, metavar="RUN", help="only this run of --from")
    sync.set_defaults(func=run_sync)


def run_init(args) -> int:
    from rig.store.schema import SCHEMA_VERSION
    from rig.store.store import Store

    with Store(args.db) as store:
        runs = len(store.runs())
    print(f"{args.db}: a store of schema version {SCHEMA_VERSION}, {runs} run(s)")
    return 0


def run_upgrade(args) -> int:
    done = upgrade_store(args.db)
    if done.from_version == done.to_version:
        print(f"{done.path}: already at schema version {done.to_version}; nothing to do")
    elif done.backup is None:
        print(f"{done.path}: upgraded from schema version {done.from_version} to "
              f"{done.to_version} in one transaction")
    else:
        print(f"{done.path}: upgraded from schema version {done.from_version} to "
              f"{done.to_version}; the file as it was: {done.backup}")
    return 0


def run_sync(args) -> int:
    from rig.store.sync import sync_runs

    for done in sync_runs(args.source, args.target, args.run):
        rows = ", ".join(f"{count} {table}" for table, count in done.copied.items()
                         if table != "runs")
        what = "new run" if done.new else "run"
        print(f"run {done.source_run} ({done.uid}) -> {what} {done.target_run}: "
              + (f"copied {rows}" if rows else
                 "record updated" if done.copied else "nothing new"))
    return 0
