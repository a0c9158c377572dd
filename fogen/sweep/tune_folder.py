"""Which folder `fogen tune` may write into, and which study.db it may open.

    DIR/tune.json    {"kind": "fogen tune", "study": <optuna study name>, "space": <fingerprint>}
                     written first, into a new or empty folder

A folder is tune's when it is new or empty, or holds a tune.json of the same study
(spec name) and the same fingerprint (spec, search space, robustness sweep, objective,
seed). Anything else is refused before a file is written or a database opened: a folder
that is not empty and has no tune.json (a sweep, a project, another tool's output), or one
tuned for another spec or space. A study.db there must be optuna's (only optuna's tables,
read without writing) and hold no study but this one: a foreign SQLite file or random
bytes are refused, never modified.
"""

from __future__ import annotations

import json
import sqlite3
from contextlib import closing
from pathlib import Path
from urllib.parse import quote

from fogen.core.errors import FogenError, one_line
from fogen.core.files import write_atomic

MARKER = "tune.json"
DATABASE = "study.db"
KIND = "fogen tune"
#: the tables of optuna's RDB storage (optuna.storages._rdb.models) and alembic's
OPTUNA_TABLES = frozenset({
    "studies", "version_info", "study_directions", "study_user_attributes", "study_system_attributes",
    "trials", "trial_user_attributes", "trial_system_attributes", "trial_params", "trial_values",
    "trial_intermediate_values", "trial_heartbeats", "alembic_version"})


def claim(out_dir: Path, study: str, fingerprint: str) -> None:
    """Refuse (FogenError, exit 2) a folder or study.db that is not this study's; else
    write the marker (the folder exists: fogen.core.files.make_output_dir)."""
    marker = out_dir / MARKER
    if marker.exists():
        try:
            saved = json.loads(marker.read_text(encoding="utf-8"))
            if not isinstance(saved, dict) or saved.get("kind") != KIND:
                raise ValueError("not fogen tune's")
        except (OSError, ValueError, UnicodeDecodeError) as exc:
            raise FogenError(f"{marker}: not a fogen tune marker ({one_line(exc, 80)}): choose another -o") from None
        if saved.get("study") != study or saved.get("space") != fingerprint:
            raise FogenError(f"{out_dir}: the study there was made for another spec, search space, robustness "
                             f"sweep or objective ({saved.get('study')!r}): choose another -o")
    elif any(out_dir.iterdir()):
        raise FogenError(f"{out_dir} is not empty and holds no {MARKER}: it is not a fogen tune folder, and "
                         "nothing in it is replaced (choose a new or empty -o)")
    check_database(out_dir / DATABASE, study)
    if not marker.exists():
        try:
            write_atomic(marker, json.dumps({"kind": KIND, "study": study, "space": fingerprint}, indent=2) + "\n")
        except OSError as exc:
            raise FogenError(f"cannot write {marker}: {exc.strerror or exc}") from None


def check_database(path: Path, study: str) -> None:
    """A study.db that exists must be optuna's, with no study other than `study` (read-only)."""
    if not path.exists():
        return
    if not path.is_file():
        raise FogenError(f"{path}: not a file: choose another -o")
    try:
        with closing(sqlite3.connect(f"file:{quote(str(path.resolve()))}?mode=ro", uri=True)) as db:
            tables = {row[0] for row in db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
            foreign = sorted(tables - OPTUNA_TABLES)
            if foreign or (tables and "studies" not in tables):
                raise FogenError(f"{path}: not an optuna study database (tables {', '.join(foreign[:3])}"
                                 f"{', ...' if len(foreign) > 3 else ''}): it is left as it is; choose another -o")
            names = [row[0] for row in db.execute("SELECT study_name FROM studies")] if tables else []
    except sqlite3.Error as exc:
        raise FogenError(f"{path}: not a usable SQLite database ({one_line(exc, 80)}): it is left as it is; "
                         "choose another -o") from None
    other = [name for name in names if name != study]
    if other:
        raise FogenError(f"{path}: holds the optuna study {other[0]!r}, not {study!r}: it is left as it is; "
                         "choose another -o")
