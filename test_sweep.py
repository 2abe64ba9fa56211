"""Tests of sweep.py, the run machinery: files and digests, the saved-run cache, the pool,
the lock, the stop path and the argument checks. Toy tasks only: nothing here knows the paper
(the real command's signals are tested in test_cli.py)."""

import concurrent.futures
import fcntl
import json
import multiprocessing
import os
import signal
import threading
import time
import types
from pathlib import Path

import numpy as np
import pytest

import sweep


def _toy(n, value):
    """A task function: a result of the shapes _toy_task declares."""
    return {"x": np.full(n, float(value)), "k": np.arange(n, dtype=np.int64)}


def _crash(message):
    raise ValueError(message)


def _toy_task(name="toy", n=3, value=1.0, code=None, fn=_toy):
    args = (n, value) if fn is _toy else (value,)
    return sweep.Task(name, fn, args, {"n": n, "value": value}, code or {"toy.py": "aaaa"},
                      {"x": ("float64", (n,)), "k": ("int64", (None,))})


class _Counting(concurrent.futures.ThreadPoolExecutor):
    """Any Executor works; this one records the calls it is asked to run."""

    def __init__(self):
        super().__init__(max_workers=2)
        self.calls = []

    def submit(self, fn, *args, **kwargs):
        self.calls.append(args[1])  # submit(_call, fn, args)
        return super().submit(fn, *args, **kwargs)


def _run(tasks, folder, lines=None):
    with _Counting() as ex:
        results, failures, computed = sweep.run_tasks(
            tasks, folder, ex, progress=(lines.append if lines is not None else lambda s: None))
    return results, failures, computed, ex.calls


# ---------------------------------------------------------------------------------------
# Files and digests
# ---------------------------------------------------------------------------------------
def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    path = tmp_path / "summary.json"
    path.write_text("old")

    def half_then_fail(f):
        f.write(b"new, half")
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        sweep.atomic_write(path, half_then_fail)
    assert path.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["summary.json"]


def test_atomic_write_replaces_the_file_with_what_was_written(tmp_path):
    path = tmp_path / "a.bin"
    path.write_bytes(b"old")
    sweep.atomic_write(path, lambda f: f.write(b"new"))
    assert path.read_bytes() == b"new" and len(list(tmp_path.iterdir())) == 1
    assert path.stat().st_mode & 0o777 == 0o644


def test_write_json_writes_each_folder_once(tmp_path):
    (tmp_path / "b").mkdir()
    sweep.write_json({"a": 1}, (tmp_path, tmp_path / "b", tmp_path), "s.json")
    assert json.loads((tmp_path / "s.json").read_text()) == {"a": 1}
    assert json.loads((tmp_path / "b" / "s.json").read_text()) == {"a": 1}


@pytest.mark.parametrize("a, b", [
    (1, 1.0), (np.int64(3), 3.0), (np.float32(0.5), 0.5), ((1, 2), [1, 2]),
    ({"a": (1,)}, {"a": [1.0]}), (np.bool_(True), True), (None, None), ("v0", "v0"),
])
def test_equal_values_have_one_canonical_form_and_one_digest(a, b):
    assert sweep.canonical(a) == sweep.canonical(b)
    assert sweep.digest(a) == sweep.digest(b)


@pytest.mark.parametrize("a, b", [
    (1, 2), (True, 1), ("1", 1), ({"a": 1}, {"b": 1}), ([1, 2], [2, 1]), (None, 0), (0.1, 0.1 + 1e-15),
])
def test_different_values_have_different_digests(a, b):
    assert sweep.digest(a) != sweep.digest(b)


def test_digest_is_sha256_of_the_sorted_canonical_json_cut_to_length():
    import hashlib
    full = hashlib.sha256(json.dumps({"a": 1.0, "b": [2.0]}, sort_keys=True).encode()).hexdigest()
    assert sweep.digest({"b": (2,), "a": 1}) == full[:16]
    assert sweep.digest({"b": (2,), "a": 1}, 40) == full[:40]


def test_canonical_refuses_values_that_are_not_plain_data():
    with pytest.raises(TypeError, match=r"\bspec\b"):
        sweep.canonical({"a": object()})
    with pytest.raises(TypeError, match=r"\bspec\b"):
        sweep.canonical(np.zeros(2))


def test_source_digests_name_each_file_and_follow_its_bytes(tmp_path):
    a, b = tmp_path / "a.py", tmp_path / "b.py"
    a.write_text("x = 1\n")
    b.write_text("y = 2\n")
    before = sweep.source_digests([a, b])
    assert set(before) == {"a.py", "b.py"} and len(before["a.py"]) == 16
    a.write_text("x = 2\n")
    after = sweep.source_digests([a, b])
    assert after["a.py"] != before["a.py"] and after["b.py"] == before["b.py"]


# ---------------------------------------------------------------------------------------
# The saved-run cache
# ---------------------------------------------------------------------------------------
def test_result_file_carries_the_name_and_follows_spec_and_code(tmp_path):
    task = _toy_task()
    path = sweep.result_file(tmp_path, task)
    assert path.parent == tmp_path and path.name.startswith("toy__") and path.suffix == ".npz"
    assert sweep.result_file(tmp_path, _toy_task()) == path
    assert sweep.result_file(tmp_path, _toy_task(value=2.0)) != path
    assert sweep.result_file(tmp_path, _toy_task(code={"toy.py": "bbbb"})) != path


def _saved(tmp_path, task, **arrays):
    """Save `arrays` (default: the task's own result) as the task's saved result."""
    arrays = arrays or task.fn(*task.args)
    path = sweep.result_file(tmp_path, task)
    meta = np.array(json.dumps(sweep.canonical({"name": task.name, "spec": task.spec,
                                                "code": task.code})))
    np.savez(path, **arrays, meta=meta)
    return path


def test_load_result_returns_a_saved_result_that_fits(tmp_path):
    task = _toy_task()
    path = _saved(tmp_path, task)
    arrays, reason = sweep.load_result(path, task)
    assert reason is None
    assert np.array_equal(arrays["x"], [1.0, 1.0, 1.0]) and arrays["k"].dtype == np.int64


def test_load_result_accepts_any_size_of_a_free_dimension(tmp_path):
    task = _toy_task()
    path = _saved(tmp_path, task, x=np.ones(3), k=np.arange(7, dtype=np.int64))
    assert sweep.load_result(path, task)[1] is None


@pytest.mark.parametrize("arrays, reason", [
    ({"k": np.arange(3)}, "'x' is missing"),
    ({"x": np.ones(3, dtype=np.float32), "k": np.arange(3)}, "'x' has dtype float32"),
    ({"x": np.ones(3, dtype=np.int64), "k": np.arange(3)}, "'x' has dtype int64"),
    ({"x": np.ones(4), "k": np.arange(3)}, "'x' has dtype float64 and shape (4,)"),
    ({"x": np.ones((3, 1)), "k": np.arange(3)}, "'x' has dtype float64 and shape (3, 1)"),
    ({"x": np.ones(3), "k": np.arange(3, dtype=np.int32)}, "'k' has dtype int32"),
    ({"x": np.ones(3), "k": np.int64(3)}, "'k' has dtype int64 and shape ()"),
    ({"x": np.array([1.0, np.nan, 1.0]), "k": np.arange(3)}, "'x' is not finite"),
    ({"x": np.array([1.0, np.inf, 1.0]), "k": np.arange(3)}, "'x' is not finite"),
])
def test_load_result_refuses_a_saved_result_that_does_not_fit_saying_why(tmp_path, arrays, reason):
    task = _toy_task()
    saved, why = sweep.load_result(_saved(tmp_path, task, **arrays), task)
    assert saved is None and why.startswith("array ") and reason in why, why


def test_load_result_refuses_missing_unreadable_and_other_inputs(tmp_path):
    task = _toy_task()
    path = sweep.result_file(tmp_path, task)
    assert sweep.load_result(path, task) == (None, "missing")
    path.write_bytes(b"not an npz file")
    assert sweep.load_result(path, task)[1].startswith("unreadable")
    np.savez(path, x=np.ones(3))  # no metadata
    assert sweep.load_result(path, task)[1].startswith("unreadable")
    other = _toy_task(value=2.0)
    _saved(tmp_path, other)
    sweep.result_file(tmp_path, other).replace(path)
    assert sweep.load_result(path, task) == (None, "its metadata is for other inputs")


def test_run_tasks_computes_saves_and_then_reuses_every_result(tmp_path):
    tasks = {i: _toy_task(f"t{i}", value=float(i)) for i in range(3)}
    lines = []
    first, failures, computed, calls = _run(tasks, tmp_path, lines)
    assert failures == [] and computed == 3 and len(calls) == 3
    assert lines[0] == f"3 runs: 0 already saved, 3 to compute, in {tmp_path}"
    assert sum(line.startswith("[") for line in lines) == 3
    assert {i: first[i]["x"][0] for i in tasks} == {0: 0.0, 1: 1.0, 2: 2.0}
    assert len(list(tmp_path.glob("t*__*.npz"))) == 3 and not list(tmp_path.glob("*.tmp"))
    lines = []
    again, _, computed, calls = _run(tasks, tmp_path, lines)
    assert calls == [] and computed == 0
    assert lines == [f"3 runs: 3 already saved, 0 to compute, in {tmp_path}"]
    assert all(np.array_equal(again[i]["x"], first[i]["x"]) for i in tasks)


def test_run_tasks_recomputes_only_damaged_runs_and_says_why(tmp_path):
    tasks = {i: _toy_task(f"t{i}", value=float(i)) for i in range(3)}
    _run(tasks, tmp_path)
    sweep.result_file(tmp_path, tasks[1]).write_bytes(b"damaged")
    lines = []
    _, _, computed, calls = _run(tasks, tmp_path, lines)
    assert calls == [(3, 1.0)] and computed == 1
    assert any(line.startswith("recomputing t1: unreadable") for line in lines), lines


def test_a_changed_source_file_recomputes_and_the_progress_line_names_it(tmp_path):
    tasks = {0: _toy_task(code={"a.py": "1", "b.py": "1"})}
    _run(tasks, tmp_path)
    lines = []
    _, _, computed, calls = _run({0: _toy_task(code={"a.py": "2", "b.py": "1"})}, tmp_path, lines)
    assert computed == 1 and "recomputing toy: a.py changed" in lines
    lines = []
    _run({0: _toy_task(code={"a.py": "3", "b.py": "3"})}, tmp_path, lines)
    assert "recomputing toy: a.py, b.py changed" in lines


def test_a_new_spec_is_computed_silently_and_the_old_result_kept(tmp_path):
    _run({0: _toy_task()}, tmp_path)
    lines = []
    _, _, computed, _ = _run({0: _toy_task(value=5.0)}, tmp_path, lines)
    assert computed == 1 and not any(line.startswith("recomputing") for line in lines)
    assert len(list(tmp_path.glob("toy__*.npz"))) == 2


def test_keys_that_share_one_run_compute_it_once_and_all_get_it(tmp_path):
    tasks = {"a": _toy_task(), "b": _toy_task(), "c": _toy_task("other")}
    results, _, computed, calls = _run(tasks, tmp_path)
    assert computed == 2 and len(calls) == 2
    assert results["a"] is results["b"]
    assert set(results) == {"a", "b", "c"}


def test_a_crashing_task_is_reported_and_the_others_are_saved(tmp_path):
    tasks = {"ok": _toy_task(), "bad": _toy_task("bad", value="boom", fn=_crash)}
    lines = []
    results, failures, computed, _ = _run(tasks, tmp_path, lines)
    assert set(results) == {"ok"} and computed == 1
    assert failures == [("bad", "ValueError('boom')")]
    assert any(line.startswith("FAILED bad") for line in lines)
    assert [p.name.split("__")[0] for p in tmp_path.glob("*.npz")] == ["toy"]


def test_the_default_pool_has_at_most_one_worker_per_task(tmp_path, monkeypatch):
    made = []
    real = sweep.pool

    def recording_pool(workers=None):
        made.append(real(workers))
        return made[-1]

    monkeypatch.setattr(sweep, "pool", recording_pool)
    tasks = {i: _toy_task(f"t{i}", value=float(i)) for i in range(3)}
    results, failures, computed = sweep.run_tasks(tasks, tmp_path, None, 1000, lambda s: None)
    assert computed == 3 and failures == []
    assert [p._max_workers for p in made] == [3]
    assert results[2]["x"][0] == 2.0


def test_the_pool_refuses_a_bad_worker_count():
    with pytest.raises(ValueError, match=r"\bworkers\b"):
        sweep.pool(0)
    with pytest.raises(TypeError, match=r"\bworkers\b"):
        sweep.pool(2.0)


# ---------------------------------------------------------------------------------------
# One sweep per folder
# ---------------------------------------------------------------------------------------
def test_a_held_folder_is_refused_naming_it_and_the_holder(tmp_path):
    fd = os.open(tmp_path / ".sweep.lock", os.O_RDWR | os.O_CREAT)
    try:
        os.write(fd, b"4242")
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # another open file: another holder
        with pytest.raises(RuntimeError, match=rf"process 4242\) is running in {tmp_path}"):
            with sweep.lock(tmp_path, lambda s: None):
                pass
    finally:
        os.close(fd)
    with sweep.lock(tmp_path, lambda s: None):  # released: taken
        assert (tmp_path / ".sweep.lock").read_text() == str(os.getpid())
    assert (tmp_path / ".sweep.lock").read_text() == ""


def test_a_lock_left_by_a_dead_process_is_taken_over_and_says_so(tmp_path):
    (tmp_path / ".sweep.lock").write_text("999999")
    (tmp_path / "x.npz.123.tmp").write_bytes(b"half a file")
    (tmp_path / "keep.npz").write_bytes(b"a result")
    lines = []
    with sweep.lock(tmp_path, lines.append):
        assert not list(tmp_path.glob("*.tmp"))
    assert lines == [f"taking over the lock of {tmp_path} left by process 999999, which has ended"]
    assert (tmp_path / "keep.npz").exists()
    assert (tmp_path / ".sweep.lock").read_text() == ""


def test_the_lock_nests_within_the_process_that_holds_it(tmp_path):
    lines = []
    with sweep.lock(tmp_path, lines.append):
        with sweep.lock(tmp_path, lines.append):
            (tmp_path / "y.tmp").write_bytes(b"")  # an inner lock does not clean up
        assert (tmp_path / "y.tmp").exists()
        assert (tmp_path / ".sweep.lock").read_text() == str(os.getpid())
    assert lines == []


# ---------------------------------------------------------------------------------------
# One way to stop
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("signum, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_interrupted_names_the_signal_and_has_the_shells_exit_code(signum, code):
    stop = sweep.Interrupted(signum, "3 of 4 runs are saved")
    assert stop.exit_code == code and stop.signum == signum
    assert str(stop) == f"interrupted ({signal.Signals(signum).name}): 3 of 4 runs are saved"
    assert isinstance(stop, KeyboardInterrupt)


def signal_self(signum):
    """Send `signum` to this process and give its handler a chance to run (between bytecodes)."""
    os.kill(os.getpid(), signum)
    for _ in range(1000):
        pass


@pytest.fixture
def restore_handlers():
    """The stop signals' handlers, the first stop this process recorded and the thread
    excepthook (a stop silences it) as they were."""
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    stop, hook = dict(sweep._STOP), threading.excepthook
    yield
    for s, h in saved.items():
        signal.signal(s, h)
    sweep._STOP.update(stop)
    threading.excepthook = hook


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_inside_interruptible_raises_interrupted_with_that_signal(signum, restore_handlers):
    with pytest.raises(sweep.Interrupted) as info:
        with sweep.interruptible():
            signal_self(signum)
    assert info.value.signum == signum and info.value.exit_code == 128 + signum
    assert "nothing was half-written" in str(info.value)


def test_an_error_that_a_stop_turned_into_another_exception_is_still_the_stop(restore_handlers):
    # a KeyboardInterrupt inside a C extension's import reaches Python as ImportError
    with pytest.raises(sweep.Interrupted) as info:
        with sweep.interruptible():
            try:
                signal_self(signal.SIGTERM)
            except KeyboardInterrupt:
                raise ImportError("initialization failed")
    assert info.value.exit_code == 143
    with pytest.raises(sweep.Interrupted):  # a stop that library code swallowed
        with sweep.interruptible():
            try:
                signal_self(signal.SIGINT)
            except KeyboardInterrupt:
                pass
    with pytest.raises(ImportError):  # without a stop, an error is that error
        with sweep.interruptible():
            raise ImportError("initialization failed")


def test_after_a_stop_a_background_thread_error_prints_nothing(restore_handlers, capsys):
    import threading

    with pytest.raises(sweep.Interrupted):
        with sweep.interruptible():
            signal_self(signal.SIGINT)
    worker = threading.Thread(target=lambda: 1 / 0)
    worker.start()
    worker.join()
    assert "Traceback" not in capsys.readouterr().err
    with sweep.interruptible():  # the next command prints thread errors again
        assert threading.excepthook is threading.__excepthook__


def test_interruptible_restores_the_handlers_when_nothing_stopped_it(restore_handlers):
    before = signal.getsignal(signal.SIGTERM)
    with sweep.interruptible():
        assert signal.getsignal(signal.SIGTERM) is not before
    assert signal.getsignal(signal.SIGTERM) is before


def test_interruptible_passes_an_interrupted_through_unchanged(restore_handlers):
    with pytest.raises(sweep.Interrupted, match="2 of 3 runs"):
        with sweep.interruptible():
            raise sweep.Interrupted(signal.SIGTERM, "2 of 3 runs")


def test_a_stop_during_execute_cancels_and_names_what_is_saved(restore_handlers):
    def on_result(key, result):
        raise KeyboardInterrupt(signal.SIGTERM)

    with concurrent.futures.ThreadPoolExecutor(1) as ex:
        with pytest.raises(sweep.Interrupted, match=r"SIGTERM.*1 of 2 saved; run the same") as info:
            sweep.execute({1: (_toy, (1, 1.0)), 2: (_toy, (1, 2.0))}, ex, None, on_result,
                          lambda s: None, lambda: "1 of 2 saved")
        assert ex.submit(int, "7").result() == 7  # a caller's executor is not shut down
    assert info.value.exit_code == 143


# ---------------------------------------------------------------------------------------
# Argument checks: the type, and the message names the argument
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("call, error", [
    (lambda: sweep.check_int("count", 1.0, 1), TypeError),
    (lambda: sweep.check_int("count", True, 0), TypeError),
    (lambda: sweep.check_int("count", np.bool_(True), 0), TypeError),
    (lambda: sweep.check_int("count", "3", 0), TypeError),
    (lambda: sweep.check_int("count", 0, 1), ValueError),
    (lambda: sweep.check_int("count", -1, 0), ValueError),
    (lambda: sweep.check_real("count", True), TypeError),
    (lambda: sweep.check_real("count", "1"), TypeError),
    (lambda: sweep.check_real("count", float("nan")), TypeError),
    (lambda: sweep.check_real("count", float("inf")), TypeError),
    (lambda: sweep.check_choice("count", "c", ("a", "b")), ValueError),
    (lambda: sweep.check_choice("count", 1, ("a", "b")), ValueError),
    (lambda: sweep.check_names("count", "a", ("a", "b")), TypeError),
    (lambda: sweep.check_names("count", {"a"}, ("a", "b")), TypeError),
    (lambda: sweep.check_names("count", ["c"], ("a", "b")), ValueError),
    (lambda: sweep.check_names("count", [], ("a", "b")), ValueError),
    (lambda: sweep.check_names("count", ["a", "a"], ("a", "b")), ValueError),
    (lambda: sweep.check_seeds("count", 0), ValueError),
    (lambda: sweep.check_seeds("count", 2.0), TypeError),
    (lambda: sweep.check_seeds("count", True), TypeError),
    (lambda: sweep.check_seeds("count", [0, -1]), ValueError),
    (lambda: sweep.check_seeds("count", [0, 0]), ValueError),
    (lambda: sweep.check_seeds("count", []), ValueError),
    (lambda: sweep.check_seeds("count", [0.0]), TypeError),
    (lambda: sweep.check_writable("count", None), TypeError),
    (lambda: sweep.check_writable("count", 3), TypeError),
])
def test_checks_refuse_bad_values_naming_the_argument(call, error):
    with pytest.raises(error, match=r"\bcount\b"):
        call()


def test_checks_return_the_checked_value():
    assert sweep.check_int("n", np.int64(3), 1) == 3 and type(sweep.check_int("n", np.int64(3), 1)) is int
    assert sweep.check_int("n", 1, 1) == 1
    assert sweep.check_choice("c", "a", ("a", "b")) == "a"
    assert sweep.check_names("c", ("b", "a"), ("a", "b")) == ["b", "a"]
    assert sweep.check_seeds("s", 3) == [0, 1, 2]
    assert sweep.check_seeds("s", (4, np.int64(2))) == [4, 2]
    assert sweep.check_seeds("s", range(1, 3)) == [1, 2]
    assert sweep.check_real("r", 0) is None and sweep.check_real("r", np.float32(2.5)) is None


def test_check_writable_creates_the_folder_and_refuses_one_under_a_file(tmp_path):
    assert sweep.check_writable("out", tmp_path / "a" / "b") == tmp_path / "a" / "b"
    assert (tmp_path / "a" / "b").is_dir() and not list((tmp_path / "a" / "b").iterdir())
    (tmp_path / "file").write_text("")
    with pytest.raises(ValueError, match=r"\bout\b"):
        sweep.check_writable("out", tmp_path / "file")
    with pytest.raises(ValueError, match=r"\bout\b"):
        sweep.check_writable("out", tmp_path / "file" / "sub")
    assert sweep.check_writable("out", str(tmp_path)) == Path(tmp_path)
    if Path("/proc/self").is_dir():  # a folder that exists but takes no file, even for root
        with pytest.raises(ValueError, match=r"\bout\b"):
            sweep.check_writable("out", "/proc/self")


# ---------------------------------------------------------------------------------------
# Details the mutation run showed unguarded
# ---------------------------------------------------------------------------------------
def _sleep(seconds):
    import time
    time.sleep(seconds)
    return {"x": np.zeros(1)}


def _fail_with(exception):
    raise exception


def test_atomic_write_writes_a_temporary_beside_the_file_named_after_it(tmp_path):
    seen = []
    sweep.atomic_write(tmp_path / "a.npz", lambda f: seen.extend(p.name for p in tmp_path.iterdir()))
    (tmp,) = seen
    assert tmp.startswith("a.npz.") and tmp.endswith(".tmp")


def test_write_json_writes_indented_json(tmp_path):
    sweep.write_json({"a": [1, 2]}, [tmp_path], "s.json")
    assert (tmp_path / "s.json").read_text() == json.dumps({"a": [1, 2]}, indent=1)


def test_canonical_keeps_bools_and_names_the_refused_type():
    assert sweep.canonical(True) is True and sweep.canonical(np.bool_(True)) is True
    with pytest.raises(TypeError, match=r"got object"):
        sweep.canonical(object())


def test_result_file_name_carries_a_12_character_digest_of_spec_and_code(tmp_path):
    task = _toy_task()
    assert sweep.result_file(tmp_path, task).name == \
        f"toy__{sweep.digest([task.spec, task.code], 12)}.npz"


def test_load_result_refuses_pickled_arrays_and_says_why(tmp_path):
    task = _toy_task()
    path = _saved(tmp_path, task, x=np.array([None, 1, 2], dtype=object), k=np.arange(3))
    saved, why = sweep.load_result(path, task)
    assert saved is None and why.startswith("unreadable (ValueError")
    assert sweep.load_result(sweep.result_file(tmp_path, task).with_name("x.npz"), task) == (None, "missing")


def test_load_result_leaves_the_metadata_out_and_names_what_it_expected(tmp_path):
    task = _toy_task()
    arrays, _ = sweep.load_result(_saved(tmp_path, task), task)
    assert set(arrays) == {"x", "k"}
    path = _saved(tmp_path, task, x=np.ones(2), k=np.arange(3))
    assert sweep.load_result(path, task)[1].endswith("expected float64 and (3,)")
    path = _saved(tmp_path, task, x=np.ones(3), k=np.arange(3, dtype=np.int32))
    assert sweep.load_result(path, task)[1].endswith("expected int64 and (None,)")

    path.write_bytes(path.read_bytes()[:60])  # a truncated zip
    assert sweep.load_result(path, task)[1].startswith("unreadable (BadZipFile")


def test_why_stale_skips_unreadable_old_files_and_other_specs(tmp_path):
    _run({0: _toy_task(code={"a.py": "1"})}, tmp_path)
    (tmp_path / "toy__000000000000.npz").write_bytes(b"damaged")  # sorts first
    lines = []
    _run({0: _toy_task(code={"a.py": "2"})}, tmp_path, lines)
    assert "recomputing toy: a.py changed" in lines
    lines = []
    _run({0: _toy_task(value=9.0, code={"a.py": "3"})}, tmp_path, lines)  # a new spec too
    assert not any(line.startswith("recomputing") for line in lines), lines


def test_the_progress_lines_count_the_runs_with_their_score_elapsed_and_eta(tmp_path, monkeypatch):
    import itertools
    clock = itertools.count(0.0, 10.0)
    monkeypatch.setattr(sweep.time, "perf_counter", lambda: next(clock))
    tasks = {i: _toy_task(f"t{i}", value=float(i)) for i in range(3)}
    lines = []
    with concurrent.futures.ThreadPoolExecutor(1) as ex:
        sweep.run_tasks(tasks, tmp_path, ex, progress=lines.append,
                        score=lambda arrays: f"x {arrays['x'][0]:.0f}")
    assert lines[1:] == ["[1/3] t0: x 0 elapsed 10s eta 20s", "[2/3] t1: x 1 elapsed 20s eta 10s",
                         "[3/3] t2: x 2 elapsed 30s eta 0s"]
    lines = []
    with concurrent.futures.ThreadPoolExecutor(1) as ex:
        sweep.run_tasks({9: _toy_task("t9", value=9.0)}, tmp_path, ex, progress=lines.append)
    assert lines[1] == "[1/1] t9 elapsed 10s eta 0s"


def test_a_stop_names_how_many_runs_are_saved(tmp_path, restore_handlers):
    tasks = {0: _toy_task("t0"), 1: sweep.Task("t1", _fail_with, (KeyboardInterrupt(15),),
                                               {"n": 1}, {}, {})}
    with concurrent.futures.ThreadPoolExecutor(1) as ex:
        with pytest.raises(sweep.Interrupted) as info:
            sweep.run_tasks(tasks, tmp_path, ex, progress=lambda s: None)
    assert info.value.signum == 15
    assert f"1 of 2 runs are saved in {tmp_path}; run the same command again" in str(info.value)


def test_a_crash_does_not_stop_the_runs_after_it():
    with concurrent.futures.ThreadPoolExecutor(1) as ex:  # no thread left for later forks
        results, failures = sweep.execute({1: (_crash, ("boom",)), 2: (_toy, (1, 2.0))}, ex,
                                          None, lambda k, r: None, lambda s: None, lambda: "")
    assert list(results) == [2] and [k for k, _ in failures] == [1]


def test_the_default_pool_has_a_worker_per_core_that_ignores_ctrl_c(restore_handlers):
    signal.signal(signal.SIGINT, signal.default_int_handler)   # what a worker would inherit
    ex = sweep.pool()
    try:
        assert ex._max_workers == os.cpu_count() and ex.ends_with_sweep is True
        assert ex.submit(signal.getsignal, signal.SIGINT).result() == signal.SIG_IGN
    finally:
        ex.shutdown()
    one = sweep.pool(1)
    assert one._max_workers == 1
    one.shutdown()


def _gone(pid):
    """True once no process has `pid`: dead and reaped, by whoever reaps it (asking the
    Process object is not enough: mutmut's runner reaps every child of its tests itself)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


def test_a_stop_ends_the_default_pools_running_workers(restore_handlers):
    ex = sweep.pool(2)

    processes = []

    def on_result(key, result):  # the long run is still running in its worker
        processes.extend(ex._processes.values())
        raise KeyboardInterrupt(signal.SIGTERM)

    try:
        with pytest.raises(sweep.Interrupted) as info:
            sweep.execute({"quick": (_toy, (1, 1.0)), "long": (_sleep, (60,))}, ex, None,
                          on_result, lambda s: None, lambda: "")
        assert processes and all(_gone(p.pid) for p in processes)
        assert info.value.signum == signal.SIGTERM                 # the stop keeps its signal
    finally:
        for p in processes:
            p.kill()
        ex.shutdown(wait=False, cancel_futures=True)


class _Exit(Exception):
    pass


def _fake_os(ppids, alive):
    """What `_watch_parent` reads of `os`: getppid answers from `ppids`, kill(pid, 0) finds
    the parent while `alive` says so, and _exit raises _Exit (calls are recorded)."""
    calls = []

    def kill(pid, sig):
        calls.append(("kill", pid, sig))
        if not alive.pop(0):
            raise ProcessLookupError(pid)

    def _exit(code):
        raise _Exit(code)
    return types.SimpleNamespace(getppid=lambda: ppids.pop(0), kill=kill, _exit=_exit), calls


@pytest.mark.parametrize("ppids, alive, checks", [
    ([7, 7, 1], [True, True], 3),      # re-parented (the parent died) at the third check
    ([7, 7], [True, False], 2),        # the parent is gone at the second check
])
def test_a_worker_exits_when_its_parent_is_gone(monkeypatch, ppids, alive, checks):
    fake_os, calls = _fake_os(list(ppids), list(alive))   # copies: a rerun sees the rows whole
    sleeps = []
    monkeypatch.setattr(sweep, "os", fake_os)
    monkeypatch.setattr(sweep.time, "sleep", sleeps.append)
    with pytest.raises(_Exit) as info:
        sweep._watch_parent(42, 7)
    assert info.value.args == (1,) and sleeps == [0.5] * checks
    assert calls == [("kill", 42, 0)] * 2        # is the parent there? (signal 0 sends none)


def test_worker_init_ignores_ctrl_c_lets_sigterm_kill_and_watches_the_parent(
        monkeypatch, restore_handlers):
    started = []

    class Thread:
        def __init__(self, target, args, daemon):
            self.call = (target, args, daemon)

        def start(self):
            started.append(self.call)
    monkeypatch.setattr(sweep.threading, "Thread", Thread)
    old_mask = signal.pthread_sigmask(signal.SIG_BLOCK, sweep._STOP_SIGNALS)  # as forked
    try:
        sweep._worker_init(42)
        assert not {signal.SIGINT, signal.SIGTERM} & signal.pthread_sigmask(signal.SIG_BLOCK, [])
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old_mask)
    assert signal.getsignal(signal.SIGINT) == signal.SIG_IGN
    assert signal.getsignal(signal.SIGTERM) == signal.SIG_DFL
    assert started == [(sweep._watch_parent, (42, os.getppid()), True)]


def _deaf(ready, finished):  # a worker that was forked but has not yet reached _worker_init
    signal.pthread_sigmask(signal.SIG_BLOCK, [signal.SIGTERM])
    ready.set()
    time.sleep(20)
    finished.set()


def test_ending_the_pool_also_ends_a_worker_that_blocks_sigterm():
    fork = multiprocessing.get_context("fork")
    ready, finished = fork.Event(), fork.Event()
    deaf = fork.Process(target=_deaf, args=(ready, finished))
    deaf.start()
    ready.wait(10)

    class Executor:  # the one thing _end_pool reads of a ProcessPoolExecutor, and shutdown
        _processes = {deaf.pid: deaf}

        def shutdown(self, wait, cancel_futures):
            pass

    try:
        sweep._end_pool(Executor())
        assert _gone(deaf.pid) and not finished.is_set()   # killed, not waited for
    finally:
        deaf.kill()


def test_a_stop_without_a_signal_number_is_sigint(restore_handlers):
    assert str(sweep.Interrupted(signal.SIGTERM)) == "interrupted (SIGTERM): stopped"
    with pytest.raises(sweep.Interrupted) as info:
        with sweep.interruptible():
            raise KeyboardInterrupt
    assert info.value.signum == signal.SIGINT


def test_a_second_signal_exits_at_once_with_its_code(restore_handlers):
    with pytest.raises(KeyboardInterrupt) as info:  # the first signal: raise, naming it
        sweep._first_signal(signal.SIGTERM, None)
    assert info.value.args == (signal.SIGTERM,)
    pid = os.fork()
    if pid == 0:  # the child: the first signal's handler, then a second signal
        try:
            sweep._first_signal(signal.SIGINT, None)
        except KeyboardInterrupt:
            signal.getsignal(signal.SIGTERM)(signal.SIGTERM, None)
        os._exit(0)
    _, status = os.waitpid(pid, 0)
    assert os.waitstatus_to_exitcode(status) == 143


@pytest.mark.parametrize("call, given", [
    (lambda: sweep.check_int("n", 1.5, 0), r"\(float\)"),
    (lambda: sweep.check_writable("out", 3), r"got int"),
    (lambda: sweep.check_seeds("s", 1.5), r"\(float\)"),
])
def test_the_messages_say_what_was_given(call, given):
    with pytest.raises(TypeError, match=given):
        call()


def test_seed_zero_and_a_single_seed_are_valid():
    assert sweep.check_seeds("s", 1) == [0] and sweep.check_seeds("s", [0]) == [0]


def test_check_sweep_args_returns_the_folders_and_refuses_a_bad_executor_or_progress(tmp_path):
    results, figures = tmp_path / "runs", tmp_path / "figs"
    assert sweep.check_sweep_args(None, print, results, None) == (results, results)
    assert sweep.check_sweep_args(None, print, str(results), figures) == (results, figures)
    assert results.is_dir() and figures.is_dir()                   # made before any work
    with concurrent.futures.ThreadPoolExecutor(1) as ex:
        assert sweep.check_sweep_args(ex, print, results, None) == (results, results)
    for args, name, given in [(("pool", print, results, None), "executor", "str"),
                              ((None, "print", results, None), "progress", "'print'"),
                              ((None, print, None, None), "results_dir", "NoneType"),
                              ((None, print, results, 3), "figures_dir", "int")]:
        with pytest.raises(TypeError, match=rf"\b{name}\b.*got {given}"):
            sweep.check_sweep_args(*args)
