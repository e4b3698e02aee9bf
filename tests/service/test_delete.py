"""Deleting a run from the store: every row and file goes, other runs stay, an open run is
refused, and a delete cut short by a crash is finished by the next sweep."""

from __future__ import annotations

import sqlite3
from collections.abc import Callable
from pathlib import Path

import pytest

from service import Run
from service.errors import Conflict, NotFound
from service.storage.delete import MARKER, RUN_TABLES, delete_run, sweep_deleted


def _rows(data: Path, run_id: str) -> dict[str, int]:
    with sqlite3.connect(data / "simguard.db") as db:
        out = {t: db.execute(f"SELECT COUNT(*) FROM {t} WHERE run_id=?", (run_id,)).fetchone()[0]
               for t in RUN_TABLES}
        out["runs"] = db.execute("SELECT COUNT(*) FROM runs WHERE id=?", (run_id,)).fetchone()[0]
    return out


def _two_closed_runs(make_run: Callable[..., Run], data: Path) -> tuple[str, str]:
    ids = []
    for seed in (1, 2):
        run = make_run(seed=seed, on_violation="alert")
        run.step(700)
        run.restore(300)  # a restore record and quarantine rows too
        run.close()
        ids.append(run.id)
    return ids[0], ids[1]


def test_delete_removes_every_row_and_file_and_nothing_else(make_run: Callable[..., Run],
                                                            tmp_path: Path) -> None:
    data = tmp_path / "data"
    gone, kept = _two_closed_runs(make_run, data)
    before = _rows(data, kept)
    assert _rows(data, gone)["checkpoints"] and _rows(data, gone)["restores"]
    freed = delete_run(data, gone)
    assert freed > 0
    assert set(_rows(data, gone).values()) == {0}
    assert not (data / "runs" / gone).exists()
    assert _rows(data, kept) == before
    with Run.open(data, kept) as run:  # the other run is whole
        assert run.frame == 300
    with pytest.raises(NotFound, match=gone):
        delete_run(data, gone)


def test_an_open_run_is_not_deleted(make_run: Callable[..., Run], tmp_path: Path) -> None:
    run = make_run(seed=3)
    run.step(100)
    with pytest.raises(Conflict, match=run.id):
        delete_run(tmp_path / "data", run.id)
    assert _rows(tmp_path / "data", run.id)["runs"] == 1


def test_sweep_finishes_a_delete_cut_short_and_leaves_whole_runs(make_run: Callable[..., Run],
                                                                tmp_path: Path) -> None:
    data = tmp_path / "data"
    cut, whole = _two_closed_runs(make_run, data)
    # crash after the rows' transaction: the marker and the files remain, no row
    (data / "runs" / cut / MARKER).touch()
    with sqlite3.connect(data / "simguard.db") as db:
        for t in RUN_TABLES:
            db.execute(f"DELETE FROM {t} WHERE run_id=?", (cut,))
        db.execute("DELETE FROM runs WHERE id=?", (cut,))
    # crash before it: the marker alone, the run intact
    (data / "runs" / whole / MARKER).touch()
    assert sweep_deleted(data) == [cut]
    assert not (data / "runs" / cut).exists()
    with Run.open(data, whole) as run:
        assert run.frame == 300
    delete_run(data, whole)  # a second delete finishes the interrupted one
    assert not (data / "runs" / whole).exists() and sweep_deleted(data) == []
