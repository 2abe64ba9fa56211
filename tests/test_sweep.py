"""Tests of experiment/sweep.py, the run machinery: files and digests, the saved-run cache, the
pool, the lock, the stop path and the argument checks. Toy tasks only: nothing here knows the
paper (the real command's signals are tested in test_reproduce.py)."""

import concurrent.futures
import contextlib
import fcntl
import hashlib
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from experiment import sweep


def _toy(n, value, seconds=0.0):
    """A task function: a result of the shapes _toy_task declares, after `seconds`."""
    time.sleep(seconds)
    return {"x": np.full(n, float(value)), "k": np.arange(n, dtype=np.int64)}


def _fail_with(exception):
    raise exception


def _toy_task(name="toy", n=3, value=1.0, code=None, fn=_toy, args=None):
    return sweep.Task(name, fn, args or (n, value), {"n": n, "value": value},
                      code or {"toy.py": "aaaa"}, {"x": ("float64", (n,)), "k": ("int64", (None,))})


def _run(tasks, folder, score=None):
    """run_tasks on one thread (any Executor works): results, failures, computed, lines."""
    lines = []
    with concurrent.futures.ThreadPoolExecutor(1) as ex:
        return (*sweep.run_tasks(tasks, folder, ex, progress=lines.append, score=score), lines)


def _computed(lines):
    """The names on the "[i/n] name ..." lines: the tasks computed, in any order."""
    return sorted(line.split()[1].rstrip(":") for line in lines if line.startswith("["))


@pytest.fixture
def restore_handlers():
    """The stop signals' handlers and the thread excepthook (a stop silences it) as they were."""
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    hook = threading.excepthook
    yield
    for s, h in saved.items():
        signal.signal(s, h)
    threading.excepthook = hook


# --- Files and digests -----------------------------------------------------------------
def test_atomic_write_replaces_the_file_whole_or_leaves_it_as_it_was(tmp_path):
    path, seen = tmp_path / "a.npz", []
    path.write_bytes(b"old")
    with pytest.raises(OSError, match="disk full"):  # half written, then a full disk
        sweep.atomic_write(path, lambda f: (f.write(b"half"), _fail_with(OSError("disk full"))))
    assert path.read_bytes() == b"old" and [p.name for p in tmp_path.iterdir()] == ["a.npz"]
    sweep.atomic_write(path, lambda f: (seen.extend(p.name for p in tmp_path.iterdir()),
                                        f.write(b"new")))
    (tmp,) = set(seen) - {"a.npz"}  # the new bytes go to a temporary beside it, then renamed
    assert tmp.startswith(".a.npz.") and tmp.endswith(sweep.TMP_SUFFIX)
    assert path.read_bytes() == b"new" and [p.name for p in tmp_path.iterdir()] == ["a.npz"]
    assert path.stat().st_mode & 0o777 == 0o644


def test_write_json_writes_indented_json_to_each_folder(tmp_path):
    (tmp_path / "b").mkdir()
    sweep.write_json({"a": [1, 2]}, (tmp_path, tmp_path / "b", tmp_path), "s.json")
    text = json.dumps({"a": [1, 2]}, indent=1)
    assert {(folder / "s.json").read_text() for folder in (tmp_path, tmp_path / "b")} == {text}


EQUAL = [(1, 1.0), (np.int64(3), 3.0), (np.float32(0.5), 0.5), ((1, 2), [1, 2]), (None, None),
         ({"a": (1,), "b": 2}, {"b": 2.0, "a": [1.0]}), (np.bool_(True), True), ("v0", "v0")]
OTHER = [(1, 2), (True, 1), ("1", 1), ({"a": 1}, {"b": 1}), ([1, 2], [2, 1]), (None, 0),
         (0.1, 0.1 + 1e-15)]


@pytest.mark.parametrize("a, b, equal", [(*p, True) for p in EQUAL] + [(*p, False) for p in OTHER])
def test_equal_values_and_only_they_have_one_canonical_form_and_one_digest(a, b, equal):
    assert (sweep.digest(a) == sweep.digest(b)) is equal
    assert sweep.canonical(a) == sweep.canonical(b) or not equal


def test_digest_is_the_sha256_of_canonical_json_and_canonical_refuses_what_is_not_plain_data():
    full = hashlib.sha256(json.dumps({"a": 1.0, "b": [2.0]}, sort_keys=True).encode()).hexdigest()
    assert sweep.digest({"b": (2,), "a": 1}) == full[:16]
    assert sweep.digest({"b": (2,), "a": 1}, 40) == full[:40]
    assert sweep.canonical(True) is True and sweep.canonical(np.bool_(True)) is True
    with pytest.raises(TypeError, match=r"\bspec\b.*got object"):
        sweep.canonical({"a": object()})
    with pytest.raises(TypeError, match=r"\bspec\b.*got ndarray"):
        sweep.canonical(np.zeros(2))


MODULE = ('"""A module."""\nRATE = 2\n\n\ndef f(x):\n'
          '    """Scale x."""\n    np.multiply(x, RATE, out=x)\n    return x * RATE + len("abc")\n')


def _code_digests(tmp_path, source):
    """code_digests of `source` as model.py beside an other.py, in a folder of their own."""
    (folder := tmp_path / str(len(list(tmp_path.iterdir())))).mkdir()
    (folder / "model.py").write_text(source)
    (folder / "other.py").write_text(MODULE)
    return sweep.code_digests([folder / "model.py", str(folder / "other.py")])


@pytest.mark.parametrize("old, new, same", [
    ("RATE = 2\n", "RATE = 2  # per step\n# a comment line\n", True),           # comments
    ('"""A module."""', '"""A module.\n\nWhat it does, at length."""', True),   # docstrings
    ('"""Scale x."""', '"""Scale x by the rate."""', True),
    ('    """Scale x."""\n', "", True),                                        # one removed
    ("\n\n\ndef", "\ndef", True),                                               # blank lines
    ("x * RATE", "(x *\n            RATE)", True),                             # line breaks
    ("RATE = 2", "RATE = 3", False), ('"abc"', '"abd"', False), ("x * RATE", "x + RATE", False),
    ("out=x)", "out=x[::2])", False),             # a bare call statement: it runs, it counts
    ("    np.multiply(x, RATE, out=x)\n", "", False),
])
def test_the_code_digest_changes_with_the_code_only(tmp_path, old, new, same):
    before, after = (_code_digests(tmp_path, code) for code in (MODULE, MODULE.replace(old, new)))
    assert new != old and old in MODULE and set(before) == set(after) == {"model.py", "other.py"}
    assert (after["model.py"] == before["model.py"]) is same and len(before["model.py"]) == 16
    assert after["other.py"] == before["other.py"]


# --- The saved-run cache ---------------------------------------------------------------
def _saved(folder, task, **arrays):
    """The task's result as run_tasks saved it, then its arrays replaced by `arrays`
    (whatever else the file holds, its metadata, is kept)."""
    _run({0: task}, folder)
    path = sweep.result_file(folder, task)
    if arrays:
        with np.load(path) as f:
            kept = {k: f[k] for k in f.files if k not in task.arrays}
        np.savez(path, **kept, **arrays)
    return path


def test_a_saved_result_is_found_by_its_spec_and_code_and_a_code_change_finds_none(tmp_path):
    source = tmp_path / "model.py"
    source.write_text(MODULE)
    task = lambda value=1.0: _toy_task(value=value, code=sweep.code_digests([source]))  # noqa: E731
    path = sweep.result_file(tmp_path, task())
    assert path == tmp_path / f"toy__{sweep.digest([task().spec, task().code], 12)}.npz"
    assert sweep.result_file(tmp_path, task(2.0)) != path
    _run({0: task()}, tmp_path)
    source.write_text("# a comment\n" + MODULE)                          # no code change
    arrays, reason = sweep.load_result(sweep.result_file(tmp_path, task()), task())
    assert reason is None and set(arrays) == {"x", "k"}  # the arrays, not the metadata
    assert np.array_equal(arrays["x"], [1.0, 1.0, 1.0]) and arrays["k"].dtype == np.int64
    path = _saved(tmp_path, task(), x=np.ones(3), k=np.arange(7, dtype=np.int64))  # free dimension
    assert sweep.load_result(path, task())[1] is None
    source.write_text(MODULE.replace("RATE = 2", "RATE = 2.5"))          # one token
    assert sweep.result_file(tmp_path, task()) != path
    assert sweep.load_result(sweep.result_file(tmp_path, task()), task()) == (None, "missing")


X, K = np.ones(3), np.arange(3)
DTYPE, EXPECT_X, EXPECT_K = ("array '{}' has dtype ", "expected float64 and (3,)",
                              "expected int64 and (None,)")


@pytest.mark.parametrize("damage, reason", [
    (lambda path, task: path.write_bytes(b"not an npz file"), "unreadable ("),
    (lambda path, task: np.savez(path, x=X, k=K), "unreadable (KeyError"),        # no metadata
    (lambda path, task: path.write_bytes(_saved(path.parent, task).read_bytes()[:60]),
     "unreadable (BadZipFile"),                                                   # truncated
    (dict(x=np.array([None, 1, 2], dtype=object), k=K), "unreadable (ValueError"),  # pickled
    (lambda path, task: _saved(path.parent, _toy_task(value=2.0)).replace(path),
     "its metadata is for other inputs"),
    (dict(k=K), "array 'x' is missing"),
    (dict(x=X.astype(np.float32), k=K), DTYPE.format("x") + f"float32 and shape (3,), {EXPECT_X}"),
    (dict(x=K, k=K), DTYPE.format("x") + f"int64 and shape (3,), {EXPECT_X}"),
    (dict(x=np.ones(4), k=K), DTYPE.format("x") + f"float64 and shape (4,), {EXPECT_X}"),
    (dict(x=np.ones((3, 1)), k=K), DTYPE.format("x") + f"float64 and shape (3, 1), {EXPECT_X}"),
    (dict(x=X, k=K.astype(np.int32)), DTYPE.format("k") + f"int32 and shape (3,), {EXPECT_K}"),
    (dict(x=X, k=np.int64(3)), DTYPE.format("k") + f"int64 and shape (), {EXPECT_K}"),
    (dict(x=np.array([1.0, np.nan, 1.0]), k=K), "array 'x' is not finite"),
    (dict(x=np.array([1.0, np.inf, 1.0]), k=K), "array 'x' is not finite"),
])
def test_load_result_refuses_each_kind_of_damage_saying_why(tmp_path, damage, reason):
    task = _toy_task()
    path = sweep.result_file(tmp_path, task)
    damage(path, task) if callable(damage) else _saved(tmp_path, task, **damage)
    saved, why = sweep.load_result(path, task)
    assert saved is None and why.startswith(reason), why


def test_run_tasks_saves_each_run_once_as_it_arrives_then_reuses_all_but_a_damaged_one(tmp_path):
    tasks = {i: _toy_task(f"t{i}", value=float(i)) for i in range(3)}
    tasks["also t0"] = _toy_task("t0", value=0.0)  # two keys, one run
    lines, on_disk = [], []

    def progress(line):  # how many results are saved when a line is printed
        lines.append(line)
        on_disk.append(len(list(tmp_path.glob("t*__*.npz"))))

    with concurrent.futures.ThreadPoolExecutor(1) as ex:
        first, failures, computed = sweep.run_tasks(tasks, tmp_path, ex, progress=progress)
    assert failures == [] and computed == 3 and _computed(lines) == ["t0", "t1", "t2"]
    assert lines[0] == f"3 runs: 0 already saved, 3 to compute, in {tmp_path}"
    assert on_disk == [0, 1, 2, 3] and not list(tmp_path.glob(f".*{sweep.TMP_SUFFIX}"))
    assert {i: first[i]["x"][0] for i in range(3)} == {0: 0.0, 1: 1.0, 2: 2.0}
    assert first["also t0"] is first[0]
    again, _, computed, lines = _run(tasks, tmp_path)
    assert computed == 0 and lines == [f"3 runs: 3 already saved, 0 to compute, in {tmp_path}"]
    assert all(np.array_equal(again[i]["x"], first[i]["x"]) for i in tasks)
    sweep.result_file(tmp_path, tasks[1]).write_bytes(b"damaged")
    again, _, computed, lines = _run(tasks, tmp_path)
    assert computed == 1 and _computed(lines) == ["t1"] and again[1]["x"][0] == 1.0
    assert lines[1].startswith("recomputing t1: unreadable"), lines


def test_the_recomputing_line_names_the_files_changed_since_the_latest_run_of_a_spec(tmp_path):
    def run(value, a, b):
        time.sleep(0.01)  # results saved by separate commands: later ones are newer files
        code = {"a.py": a, "b.py": b}
        return _run({0: _toy_task(value=value, code=code),
                     1: _toy_task("other", value=value, code=code)}, tmp_path)[3]

    assert not any(line.startswith("recomputing") for line in run(1.0, "A", "A"))
    lines = run(1.0, "B", "B")
    assert lines[0].startswith("2 runs: 0 already saved, 2 to compute")  # the header first
    assert lines[1:3] == [f"recomputing {name}: a.py, b.py changed" for name in ("toy", "other")]
    lines = run(9.0, "B", "B")  # new inputs, the same code: computed silently
    assert not any(line.startswith("recomputing") for line in lines), lines
    lines = run(5.0, "C", "C")  # both (an edited default): the files, and the inputs too
    assert lines[1] == "recomputing toy: a.py, b.py changed; inputs changed: value", lines
    assert len(list(tmp_path.glob("toy__*.npz"))) == 4  # the old results kept
    time.sleep(0.01)
    (tmp_path / "toy__000000000000.npz").write_bytes(b"damaged")  # the newest file: skipped
    lines = run(1.0, "A", "B")  # b.py is back to A's code, a.py differs from B's
    assert lines[1:3] == ["recomputing toy: a.py changed", "recomputing other: a.py changed"]


def test_the_recomputing_line_names_what_differs_from_the_run_that_would_be_reused(tmp_path):
    def run(a, b, value=1.0, n=3):
        time.sleep(0.01)  # later results are newer files
        lines = _run({0: _toy_task(n=n, value=value, code={"a.py": a, "b.py": b})}, tmp_path)[3]
        return [line.split(": ", 1)[1] for line in lines if line.startswith("recomputing")]

    assert run("A", "A") == []
    assert run("A2", "A") == ["a.py changed"]   # an edit of a.py
    assert run("A", "A") == []                  # and its revert: A's run is reused
    assert run("A", "B") == ["b.py changed"]    # the nearest run is A's, not the newest
    assert run("A2", "B") == ["a.py changed"]   # (A, B) and (A2, A) are newer than (A2, ...)
    assert run("A3", "B3", value=2.0) == ["a.py, b.py changed; inputs changed: value"]
    assert run("A3", "B3", value=2.0, n=4) == []  # only the inputs differ: new inputs
    assert run("A3", "B4", value=2.0, n=5) == ["b.py changed; inputs changed: n"]


def test_a_crashing_task_is_reported_and_the_runs_after_it_are_saved(tmp_path):
    tasks = {"bad": _toy_task("bad", fn=_fail_with, args=(ValueError("boom"),)), "ok": _toy_task()}
    results, failures, computed, lines = _run(tasks, tmp_path)  # one thread: "ok" runs after
    assert set(results) == {"ok"} and computed == 1 and "FAILED bad: ValueError('boom')" in lines
    assert failures == [("bad", "ValueError('boom')")]
    assert [p.name.split("__")[0] for p in tmp_path.glob("*.npz")] == ["toy"]


def test_the_progress_lines_give_the_score_the_elapsed_time_and_the_eta(tmp_path):
    tasks = {0: _toy_task("t0", value=0.0, args=(3, 0.0, 1.0)),  # 1 s, then two instant runs
             1: _toy_task("t1", value=1.0), 2: _toy_task("t2", value=2.0)}
    lines = _run(tasks, tmp_path, score=lambda arrays: f"x {arrays['x'][0]:.0f}")[3]
    assert lines[1] == "[1/3] t0: x 0 elapsed 1s eta 2s"     # 1 s per run so far, 2 runs left
    assert re.fullmatch(r"\[2/3\] t1: x 1 elapsed 1s eta [01]s", lines[2]), lines
    assert lines[3] == "[3/3] t2: x 2 elapsed 1s eta 0s"
    assert _run({9: _toy_task("t9", value=9.0)}, tmp_path)[3][1] == "[1/1] t9 elapsed 0s eta 0s"


def _span(seconds):
    start = time.time()
    time.sleep(seconds)
    return start, time.time()


def _most_at_once(ex, runs, seconds):
    spans = list(ex.map(_span, [seconds] * runs))
    return max(sum(s <= start < e for s, e in spans) for start, _ in spans)


@pytest.mark.slow
def test_the_default_pool_has_a_worker_per_core_that_ignores_ctrl_c(restore_handlers):
    signal.signal(signal.SIGINT, signal.default_int_handler)  # what a worker would inherit
    with sweep.pool() as ex:
        assert _most_at_once(ex, os.cpu_count() + 1, 1.0) == os.cpu_count()
    with sweep.pool(1) as ex:
        assert _most_at_once(ex, 2, 0.3) == 1
        worker = ex.submit(os.getpid).result()
        assert ex.submit(os.kill, worker, signal.SIGINT).exception(timeout=10) is None  # ignored
        assert ex.submit(os.getpid).result(timeout=10) == worker
        assert ex.submit(signal.getsignal, signal.SIGTERM).result() == signal.SIG_DFL
        assert not {signal.SIGINT, signal.SIGTERM} & ex.submit(
            signal.pthread_sigmask, signal.SIG_BLOCK, []).result()  # neither is blocked


def test_the_default_pool_has_a_worker_per_task_at_most_and_a_valid_count(tmp_path, monkeypatch):
    asked, real = [], sweep.pool
    monkeypatch.setattr(sweep, "pool", lambda workers=None: asked.append(workers) or real(workers))
    tasks = {i: _toy_task(f"t{i}", value=float(i)) for i in range(3)}
    results, failures, computed = sweep.run_tasks(tasks, tmp_path, None, 1000, lambda s: None)
    assert computed == 3 and failures == [] and asked == [3] and results[2]["x"][0] == 2.0
    for bad, error in [(0, ValueError), (2.0, TypeError)]:
        with pytest.raises(error, match=rf"\bworkers\b.*\b{bad}\b"):
            real(bad)


# --- One sweep per folder --------------------------------------------------------------
def test_a_held_folder_is_refused_naming_the_holder_and_taken_over_once_it_died(tmp_path):
    fd = os.open(tmp_path / ".sweep.lock", os.O_RDWR | os.O_CREAT)
    try:
        os.write(fd, b"4242")
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # another open file: another holder
        with pytest.raises(RuntimeError, match=rf"process 4242\) is running in {tmp_path}"):
            with sweep.lock(tmp_path, lambda s: None):
                pass
    finally:
        os.close(fd)  # the holder dies: the OS releases its lock, its pid stays in the file
    (tmp_path / f".x.npz.k3_9ab0z{sweep.TMP_SUFFIX}").write_bytes(b"half a file")
    users = {"keep.npz": b"a result", "my-notes.tmp": b"mine", "x.npz.123.tmp": b"mine too"}
    for name, data in users.items():
        (tmp_path / name).write_bytes(data)
    lines = []
    with sweep.lock(tmp_path, lines.append):  # removes what a killed sweep left, nothing else
        assert sorted(p.name for p in tmp_path.iterdir()) == sorted([".sweep.lock", *users])
        assert all((tmp_path / name).read_bytes() == data for name, data in users.items())
        with sweep.lock(tmp_path, lines.append):  # it nests in the process that holds it
            (tmp_path / f".y{sweep.TMP_SUFFIX}").write_bytes(b"")  # and does not clean up
        assert (tmp_path / f".y{sweep.TMP_SUFFIX}").exists()
        assert (tmp_path / ".sweep.lock").read_text() == str(os.getpid())
    assert lines == [f"taking over the lock of {tmp_path} left by process 4242, which has ended"]
    assert (tmp_path / ".sweep.lock").read_text() == ""


def test_the_lock_removes_only_names_of_the_exact_form_of_the_sweeps_temporary_files(tmp_path):
    import tempfile

    made = [tempfile.mkstemp(dir=tmp_path, prefix=".run.npz.", suffix=sweep.TMP_SUFFIX),
            tempfile.mkstemp(dir=tmp_path, prefix=".a.gif.", suffix=sweep.TMP_SUFFIX + ".gif")]
    for fd, _ in made:
        os.close(fd)
    users = [".draft.sweep-tmp.txt", ".notes.sweep-tmp", f".x.npz.abc123{sweep.TMP_SUFFIX}",
             f".x.npz.abcd1234{sweep.TMP_SUFFIX}.txt", f"x.npz.abcd1234{sweep.TMP_SUFFIX}"]
    for name in users:
        (tmp_path / name).write_text("mine")
    folders = [f".old.npz.abc123{sweep.TMP_SUFFIX}", f".old.npz.abcd1234{sweep.TMP_SUFFIX}"]
    for name in folders:  # folders named like a temporary file, one of them with the exact form
        (tmp_path / name).mkdir()
        (tmp_path / name / "inside").write_text("mine")
    (tmp_path / f".link.npz.abcd1234{sweep.TMP_SUFFIX}").symlink_to(tmp_path / users[0])
    with sweep.lock(tmp_path, lambda line: None):
        left = sorted(p.name for p in tmp_path.iterdir())
    assert not any((tmp_path / Path(path).name).exists() for _, path in made)
    assert left == sorted([".sweep.lock", *users, *folders, f".link.npz.abcd1234{sweep.TMP_SUFFIX}"])
    assert all((tmp_path / name).read_text() == "mine" for name in users)
    assert all((tmp_path / name / "inside").read_text() == "mine" for name in folders)


# --- A file that cannot be written stops the sweep at once -----------------------------
@pytest.mark.parametrize("block, cause", [
    (lambda path: path.mkdir(), "Is a directory"),                  # a folder in its place
    (lambda path: path.parent.rmdir(), "No such file or directory"),  # its folder removed
])
def test_a_file_that_cannot_be_written_raises_save_failed_naming_it_and_the_cause(
        tmp_path, block, cause):
    path = tmp_path / "sub" / "a.npz"
    path.parent.mkdir()
    block(path)
    with pytest.raises(sweep.SaveFailed, match=rf"{re.escape(str(path))}: {cause}; every run and "):
        sweep.atomic_write(path, lambda f: f.write(b"new"))
    assert not list(tmp_path.rglob(f"*{sweep.TMP_SUFFIX}"))
    if cause == "Is a directory":  # the lock file too
        path.rename(tmp_path / "sub" / ".sweep.lock")
        with pytest.raises(sweep.SaveFailed, match=r"\.sweep\.lock: Is a directory"):
            with sweep.lock(tmp_path / "sub"):
                pass


def test_the_first_run_that_cannot_be_saved_stops_the_sweep_and_the_saved_runs_are_reused(
        tmp_path):
    tasks = {i: _toy_task(f"t{i}", value=float(i)) for i in range(3)}
    blocked = sweep.result_file(tmp_path, tasks[1])
    blocked.mkdir()  # a folder where t1's file goes
    with pytest.raises(sweep.SaveFailed) as info:
        _run(tasks, tmp_path)
    assert str(info.value).startswith(f"cannot write {blocked}: Is a directory; 1 of 3 runs "
                                      f"are saved in {tmp_path} and kept; run the same command")
    assert not sweep.result_file(tmp_path, tasks[2]).exists()  # not computed after the failure
    blocked.rmdir()
    _, _, computed, lines = _run(tasks, tmp_path)
    assert computed == 2 and lines[0] == f"3 runs: 1 already saved, 2 to compute, in {tmp_path}"


def test_check_fits_refuses_more_than_the_machines_memory_naming_the_arguments():
    have = sweep.memory_bytes()
    assert have is None or have > 2**20
    sweep.check_fits("--seeds", 2**20, "the runs")
    with pytest.raises(ValueError, match=r"^--seeds: the runs would need about 9,663,676,416 GiB"):
        sweep.check_fits("--seeds", 9 * 2**60, "the runs")
    with pytest.raises(ValueError, match=r"^--seeds: the runs and the bootstrap would need about "
                       r"15,000,000,000 GiB of memory \(10,000,000,000 \+ 5,000,000,000 GiB\)"):
        sweep.check_fits("--seeds", {"the runs": 10**10 * 2**30, "the bootstrap": 5 * 10**9 * 2**30})


# --- One way to stop -------------------------------------------------------------------
@pytest.mark.parametrize("signum, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_interrupted_names_the_signal_and_has_the_shells_exit_code(signum, code):
    stop = sweep.Interrupted(signum, "3 of 4 runs are saved")
    assert stop.exit_code == code and stop.signum == signum and isinstance(stop, KeyboardInterrupt)
    assert str(stop) == f"interrupted ({signal.Signals(signum).name}): 3 of 4 runs are saved"
    assert str(sweep.Interrupted(signum)).endswith("): stopped")


def _caught_by_a_library(signum, error=None):
    """Library code catches the stop: raises `error` instead (as an import does) or nothing."""
    try:
        signal.raise_signal(signum)  # its handler runs right after this call
    except KeyboardInterrupt:
        if error is not None:
            raise error


@pytest.mark.parametrize("stop, signum", [
    (lambda: signal.raise_signal(signal.SIGINT), signal.SIGINT),
    (lambda: signal.raise_signal(signal.SIGTERM), signal.SIGTERM),
    (lambda: _caught_by_a_library(signal.SIGTERM, ImportError("init failed")), signal.SIGTERM),
    (lambda: _caught_by_a_library(signal.SIGINT), signal.SIGINT),
])
def test_a_signal_in_interruptible_raises_interrupted_and_silences_threads(stop, signum, capsys,
                                                                          restore_handlers):
    with pytest.raises(sweep.Interrupted) as info:
        with sweep.interruptible():
            stop()
    assert info.value.signum == signum and info.value.exit_code == 128 + signum
    assert "nothing was half-written" in str(info.value)
    worker = threading.Thread(target=lambda: 1 / 0)  # the process is ending: no traceback
    worker.start()
    worker.join()
    assert "Traceback" not in capsys.readouterr().err
    with sweep.interruptible():  # the next command prints thread errors again
        assert threading.excepthook is threading.__excepthook__


def test_without_a_signal_interruptible_restores_the_handlers_and_passes_errors(restore_handlers):
    before = signal.getsignal(signal.SIGTERM)
    with sweep.interruptible():
        assert signal.getsignal(signal.SIGTERM) is not before
    assert signal.getsignal(signal.SIGTERM) is before
    with pytest.raises(ImportError):  # without a stop, an error is that error
        with sweep.interruptible():
            raise ImportError("initialization failed")
    with pytest.raises(sweep.Interrupted, match=r"^interrupted \(SIGTERM\): 2 of 3 runs$"):
        with sweep.interruptible():  # an Interrupted passes unchanged
            raise sweep.Interrupted(signal.SIGTERM, "2 of 3 runs")
    with pytest.raises(sweep.Interrupted) as info:
        with sweep.interruptible():  # a KeyboardInterrupt without a signal number: Ctrl-C
            raise KeyboardInterrupt
    assert info.value.signum == signal.SIGINT and info.value.exit_code == 130


def test_a_stop_cancels_the_waiting_runs_and_counts_the_saved_ones(tmp_path, restore_handlers):
    ran = tmp_path / "t2 ran"
    tasks = {0: _toy_task("t0"), 1: _toy_task("t1", args=(3, 1.0, 0.5)),
             2: _toy_task("t2", fn=Path.touch, args=(ran,))}
    with concurrent.futures.ThreadPoolExecutor(1) as ex:
        with pytest.raises(sweep.Interrupted) as info:
            with sweep.interruptible():  # a stop once t0 is saved, while t1 runs and t2 waits
                sweep.run_tasks(tasks, tmp_path, ex, progress=lambda line: line.startswith(
                    "[1/3]") and _fail_with(KeyboardInterrupt(signal.SIGTERM)))
        assert ex.submit(int, "7").result() == 7  # a caller's executor is not shut down
    assert info.value.signum == signal.SIGTERM and info.value.exit_code == 143 and not ran.exists()
    assert f"1 of 3 runs are saved in {tmp_path}; run the same command again" in str(info.value)


CHILD = '''import os, signal, sys, time
from pathlib import Path
from experiment import sweep
def hold(folder, kind):  # a long run that first leaves its pid; a "deaf" one ignores SIGTERM
    if kind == "deaf":
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
    Path(folder, f"{kind}.{os.getpid()}").touch()
    time.sleep(60)
    Path(folder, f"finished.{os.getpid()}").touch()  # never, if the pool is ended at once
def size(folder, n, seconds=0.0):  # n numbers after `seconds` of work; a long run leaves its pid
    import numpy as np
    Path(folder, f"{'long' if seconds > 10 else 'ran'}.{os.getpid()}").touch()
    end = time.time() + seconds
    while time.time() < end:
        pass
    if seconds > 10:
        Path(folder, f"finished.{os.getpid()}").touch()  # never, if the pool is ended at once
    return {"x": np.ones(n)}
if __name__ == "__main__":
    mode, folder = sys.argv[1], Path(sys.argv[2])
    if mode == "orphan":  # a busy pool worker when this process is killed
        sweep.pool(1).submit(hold, folder, "busy")
        time.sleep(60)
    try:
        with sweep.interruptible():
            if mode == "sweep":  # two workers busy, one run pending
                sweep.run_tasks({k: sweep.Task(k, hold, (folder, k), {}, {}, {})
                                 for k in ("plain", "deaf", "pending")}, folder, workers=2)
            if mode == "full":  # a small result saved, a large one too large, a long one
                sweep.run_tasks({k: sweep.Task(k, size, (folder, *a), {}, {}, {}) for k, a
                                 in (("small", (10,)), ("large", (10**5,)), ("long", (1, 120.0)))}, folder,
                                workers=1)
            if mode == "dask":  # runs on a cluster whose workers are threads of this process
                from distributed import Client, LocalCluster
                with LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address=":0") as cluster, Client(cluster) as client:
                    sweep.run_tasks({k: sweep.Task(k, size, (folder, 10, 2.0), {}, {}, {})
                                     for k in "abcdefgh"}, folder, client.get_executor())
            if mode == "dask-processes":  # docs/SWEEP.md's set-up of a cluster of processes
                import logging
                from distributed import Client, LocalCluster
                ctrl_c = signal.signal(signal.SIGINT, signal.SIG_IGN)  # its processes ignore it
                cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       silence_logs=logging.CRITICAL, dashboard_address=":0")
                signal.signal(signal.SIGINT, ctrl_c)
                with cluster, Client(cluster) as client:  # runs of other inputs: Dask keys
                    sweep.run_tasks({k: sweep.Task(k, size, (folder, n, 2.0), {}, {}, {})
                                     for n, k in enumerate("abcdefgh", 10)}, folder,
                                    client.get_executor())
            (folder / "ready").touch()
            time.sleep(60)
    except sweep.SaveFailed as failed:
        print(failed, file=sys.stderr)
        sys.exit(1)
    except sweep.Interrupted as stop:
        print(stop, file=sys.stderr)
        if mode == "twice":  # still ending when a second signal comes
            (folder / "stopped").touch()
            time.sleep(60)
        sys.exit(stop.exit_code)
'''
LINUX = pytest.mark.skipif(sys.platform != "linux", reason="reads processes from Linux's /proc")


@contextlib.contextmanager
def _child(folder, mode, file_size=None):
    """CHILD, a small sweep, in its own session, all of which is killed at the end;
    `file_size`: the largest file it may write (RLIMIT_FSIZE, a full disk for one file)."""
    import resource

    (folder / "child.py").write_text(CHILD)
    limit = (lambda: resource.setrlimit(resource.RLIMIT_FSIZE, (file_size,) * 2)) if file_size \
        else None
    proc = subprocess.Popen([sys.executable, str(folder / "child.py"), mode, str(folder)],
                            env=dict(os.environ, PYTHONPATH=str(Path(__file__).parents[1])),
                            start_new_session=True, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, preexec_fn=limit)
    try:
        yield proc
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()


def _alive(pid):
    """Whether process `pid` runs, asked of the OS (a zombie, dead and not reaped, does not)."""
    try:
        os.kill(pid, 0)
        return Path(f"/proc/{pid}/stat").read_bytes().rsplit(b")", 1)[1].split()[0] != b"Z"
    except (ProcessLookupError, FileNotFoundError):
        return False


def _wait_for(condition, seconds):
    deadline = time.monotonic() + seconds
    while not condition() and time.monotonic() < deadline:
        time.sleep(0.02)
    return condition()


def _pids(folder, kind="*"):
    return [int(p.suffix[1:]) for p in folder.glob(f"{kind}.[0-9]*")]


@LINUX
@pytest.mark.slow
def test_a_pool_worker_exits_within_seconds_after_its_parent_is_killed(tmp_path):
    with _child(tmp_path, "orphan") as proc:
        assert _wait_for(lambda: _pids(tmp_path, "busy"), 20), "the worker did not start"
        proc.kill()  # SIGKILL: no handler runs in the parent
        proc.wait(timeout=5)
        (worker,) = _pids(tmp_path, "busy")
        assert _wait_for(lambda: not _alive(worker), 5), "a worker outlived its killed parent"


@LINUX
@pytest.mark.slow
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_stop_ends_the_running_workers_even_one_deaf_to_sigterm(tmp_path, signum):
    with _child(tmp_path, "sweep") as proc:
        assert _wait_for(lambda: len(_pids(tmp_path)) == 2, 20), "the workers did not start"
        (plain,), (deaf,) = _pids(tmp_path, "plain"), _pids(tmp_path, "deaf")
        proc.send_signal(signum)  # to the parent only: it must end its workers itself
        _, err = proc.communicate(timeout=50)  # before the workers' runs of 60 s end
        assert _wait_for(lambda: not (_alive(plain) or _alive(deaf)), 5)  # deaf: SIGKILL
    assert not _pids(tmp_path, "finished"), "a worker was not ended before its run finished"
    assert proc.returncode == 128 + signum and "Traceback" not in err, err
    assert err == (f"interrupted ({signal.Signals(signum).name}): 0 of 3 runs are saved in "
                   f"{tmp_path}; run the same command again to resume\n")
    assert not _pids(tmp_path, "pending")  # cancelled before it started


@LINUX
@pytest.mark.slow
def test_a_full_disk_stops_the_sweep_at_once_ends_the_pool_and_keeps_the_saved_run(tmp_path):
    with _child(tmp_path, "full", file_size=100_000) as proc:  # the large result: 800 kB
        _, err = proc.communicate(timeout=110)  # a hang guard: the long run takes 120 s
        assert all(_wait_for(lambda: not _alive(pid), 5) for pid in _pids(tmp_path, "long"))
    assert not _pids(tmp_path, "finished"), "the pool was not ended before the long run finished"
    large = sweep.result_file(tmp_path, sweep.Task("large", None, (), {}, {}, {}))
    assert proc.returncode == 1 and err.count("\n") == 1 and "Traceback" not in err, err
    assert err.startswith(f"cannot write {large}: File too large; 1 of 3 runs are saved in "
                          f"{tmp_path} and kept"), err
    small = sweep.Task("small", None, (), {}, {}, {"x": ("float64", (10,))})
    assert sweep.load_result(sweep.result_file(tmp_path, small), small)[1] is None


@LINUX
@pytest.mark.slow
def test_a_stop_of_a_sweep_on_a_dask_cluster_in_the_process_prints_only_its_line(tmp_path):
    pytest.importorskip("distributed", reason="Dask's distributed runs the cluster")
    with _child(tmp_path, "dask") as proc:
        assert _wait_for(lambda: _pids(tmp_path, "ran"), 60), "the cluster did not start"
        time.sleep(1.0)
        os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C, while runs are running and waiting
        _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130 and err.count("\n") == 1, err
    assert re.fullmatch(r"interrupted \(SIGINT\): \d of 8 runs are saved in .*\n", err), err


@LINUX
@pytest.mark.slow
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGINT, signal.SIGTERM])
def test_a_stop_of_a_sweep_on_a_cluster_of_worker_processes_set_up_as_documented_prints_one_line(
        tmp_path, signum):
    pytest.importorskip("distributed", reason="Dask's distributed runs the cluster")
    with _child(tmp_path, "dask-processes") as proc:
        assert _wait_for(lambda: list(tmp_path.glob("*.npz")), 120), "no run was saved"
        os.killpg(proc.pid, signum)  # Ctrl-C after the first run: the whole group
        _, err = proc.communicate(timeout=60)
        workers = _pids(tmp_path, "ran")
        assert _wait_for(lambda: not any(map(_alive, workers)), 10), "a worker outlived the sweep"
    assert proc.returncode == 128 + signum and err.count("\n") == 1, err
    assert re.fullmatch(rf"interrupted \({signal.Signals(signum).name}\): \d of 8 runs are saved "
                        rf"in .*\n", err), err


@LINUX
@pytest.mark.slow
def test_a_second_signal_exits_at_once_with_its_code(tmp_path):
    with _child(tmp_path, "twice") as proc:
        assert _wait_for(lambda: (tmp_path / "ready").exists(), 20)
        proc.send_signal(signal.SIGINT)
        assert _wait_for(lambda: (tmp_path / "stopped").exists(), 10)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=30)  # at once: not after the child's 60 s sleep
    assert proc.returncode == 143 and err.startswith("interrupted (SIGINT)"), err
    assert err.count("\n") == 1  # the first stop's line only


# --- Argument checks: the type, and the message names the argument and the value given --
AB, INT, REAL, CHOICE, NAMES, SEEDS, WRITABLE = ("a", "b"), sweep.check_int, sweep.check_real, \
    sweep.check_choice, sweep.check_names, sweep.check_seeds, sweep.check_writable


@pytest.mark.parametrize("check, args, error, given", [
    (INT, (1.0, 1), TypeError, "1.0 (float)"), (INT, (True, 0), TypeError, "True"),
    (INT, (np.bool_(True), 0), TypeError, repr(np.bool_(True))), (INT, ("3", 0), TypeError, "'3'"),
    (INT, (0, 1), ValueError, "0"), (INT, (-1, 0), ValueError, "-1"),
    (REAL, (True,), TypeError, "True"), (REAL, ("1",), TypeError, "'1'"),
    (REAL, (np.nan,), TypeError, "nan"), (REAL, (np.inf,), TypeError, "inf"),
    (CHOICE, ("c", AB), ValueError, "'c'"), (CHOICE, (1, AB), ValueError, "1"),
    (NAMES, ("a", AB), TypeError, "'a'"), (NAMES, ({"a"}, AB), TypeError, "{'a'}"),
    (NAMES, (["c"], AB), ValueError, "'c'"), (NAMES, ([], AB), ValueError, "[]"),
    (NAMES, (["a", "a"], AB), ValueError, "['a', 'a']"), (SEEDS, (0,), ValueError, "0"),
    (SEEDS, (2.0,), TypeError, "2.0 (float)"), (SEEDS, (True,), TypeError, "True"),
    (SEEDS, ([0, -1],), ValueError, "-1"), (SEEDS, ([0, 0],), ValueError, "[0, 0]"),
    (SEEDS, ([],), ValueError, "[]"), (SEEDS, ([0.0],), TypeError, "0.0"),
    (WRITABLE, (None,), TypeError, "None"), (WRITABLE, (3,), TypeError, "3"),
])
def test_checks_refuse_bad_values_naming_the_argument_and_the_value(check, args, error, given):
    with pytest.raises(error, match=rf"\bcount\b.*{re.escape(given)}"):
        check("count", *args)


def test_checks_return_the_checked_value():
    assert INT("n", np.int64(3), 1) == 3 and type(INT("n", np.int64(3), 1)) is int
    assert INT("n", 1, 1) == 1 and CHOICE("c", "a", AB) == "a"
    assert NAMES("c", ("b", "a"), AB) == ["b", "a"]
    assert SEEDS("s", 3) == [0, 1, 2] and SEEDS("s", 1) == [0] and SEEDS("s", [0]) == [0]
    assert SEEDS("s", (4, np.int64(2))) == [4, 2] and SEEDS("s", range(1, 3)) == [1, 2]
    assert REAL("r", 0) is None and REAL("r", np.float32(2.5)) is None


def test_check_writable_creates_the_folder_and_refuses_one_under_a_file(tmp_path):
    assert sweep.check_writable("out", tmp_path / "a" / "b") == tmp_path / "a" / "b"
    assert (tmp_path / "a" / "b").is_dir() and not list((tmp_path / "a" / "b").iterdir())
    (tmp_path / "file").write_text("")
    for bad in (tmp_path / "file", tmp_path / "file" / "sub"):
        with pytest.raises(ValueError, match=rf"\bout\b.*{re.escape(str(bad))}"):
            sweep.check_writable("out", bad)
    assert sweep.check_writable("out", str(tmp_path)) == Path(tmp_path)
    if Path("/proc/self").is_dir():  # a folder that exists but takes no file, even for root
        with pytest.raises(ValueError, match=r"\bout\b"):
            sweep.check_writable("out", "/proc/self")


def test_check_sweep_args_returns_the_folders_and_refuses_a_bad_executor_or_progress(tmp_path):
    results, figures = tmp_path / "runs", tmp_path / "figs"
    assert sweep.check_sweep_args(None, print, results, None) == (results, results)
    assert sweep.check_sweep_args(None, print, str(results), figures) == (results, figures)
    assert results.is_dir() and figures.is_dir()                   # made before any work
    with concurrent.futures.ThreadPoolExecutor(1) as ex:
        assert sweep.check_sweep_args(ex, print, results, None) == (results, results)
    for args, name, given in [(("pool", print, results, None), "executor", "'pool'"),
                              ((None, "print", results, None), "progress", "'print'"),
                              ((None, print, None, None), "results_dir", "None"),
                              ((None, print, results, 3), "figures_dir", "3")]:
        with pytest.raises(TypeError, match=rf"\b{name}\b.*got {given}"):
            sweep.check_sweep_args(*args)
