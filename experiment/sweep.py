"""Run machinery for many independent runs: a saved-run cache, a pool, a lock, clean stops.

Nothing here knows the paper. A *task* is a named pure function call whose inputs are
described, as plain JSON data, by its *spec*; its result is a dict of numpy arrays. This
module runs tasks on any `concurrent.futures.Executor`, saves each result atomically as it
arrives under a name that carries a digest of its spec, and on the next call reuses a saved
result only when its spec is equal, the code it was computed with is unchanged, and every
array has its expected dtype and shape and is finite. docs/SWEEP.md (in the repository)
describes the behaviour a user sees; tests/test_sweep.py checks each promise.

    atomic_write, SaveFailed, canonical, digest, code_digests  -- files and digests
    Task, result_file, load_result, run_tasks                  -- the saved-run cache
    pool, lock, interruptible, stopping, Interrupted           -- pool, one sweep per folder, signals
    check_int, check_fits, check_writable, ...                 -- argument checks
"""

from __future__ import annotations

import ast
import concurrent.futures
import contextlib
import dataclasses
import functools
import hashlib
import json
import logging
import multiprocessing
import numbers
import os
import re
import signal
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np


# ---------------------------------------------------------------------------------------
# Files and digests
# ---------------------------------------------------------------------------------------
TMP_SUFFIX = ".sweep-tmp"
"""Suffix of atomic_write's temporary files, named ``.<file>.<random>.sweep-tmp`` (a GIF's
``.<file>.<random>.sweep-tmp.gif``): the only files this code ever removes from a user's
folder (`lock`, after a killed sweep), and only names of exactly that form (TMP_NAME)."""
TMP_NAME = re.compile(r"\..+\.[a-z0-9_]{8}" + re.escape(TMP_SUFFIX) + r"(\.gif)?")
"""The names tempfile.mkstemp gives those files (its random part: 8 of ``a-z0-9_``)."""


class SaveFailed(RuntimeError):
    """A file could not be written (a full disk, a file-size limit, its folder removed or
    read-only, a folder where the file should be): the sweep stops at once, and every file
    written before it is kept. `path` is the file, `cause` the system's reason (an OSError
    is put in words)."""

    def __init__(self, path, cause, kept="every run and file saved before it is kept"):
        if isinstance(cause, OSError):  # its reason in words, without the path
            cause = cause.strerror or str(cause)  # "No space left on device"
        super().__init__(f"cannot write {path}: {cause}; {kept}; run the same command "
                         f"again to resume once the cause is fixed")
        self.path, self.cause = Path(path), cause


def atomic_write(path, write):
    """`write(file)` into a temporary file in the same folder, then rename: a reader (or a
    killed writer) never sees half a file. An OSError of the file system (not one raised
    by `write` itself) is raised as SaveFailed naming `path`."""
    path = Path(path)
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=TMP_SUFFIX)
    except OSError as err:
        raise SaveFailed(path, err) from None
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
        os.chmod(tmp, 0o644)  # mkstemp makes it private; results are ordinary files
        os.replace(tmp, path)
    except BaseException as err:
        with contextlib.suppress(OSError):  # the folder may be gone
            os.unlink(tmp)
        if isinstance(err, OSError) and err.errno is not None:  # the disk, not `write`'s logic
            raise SaveFailed(path, err) from None
        raise


def write_json(data, folders, name):
    """`data` as indented JSON to `name` in each of `folders`, atomically."""
    text = json.dumps(data, indent=1).encode()
    for folder in dict.fromkeys(Path(f) for f in folders):
        atomic_write(folder / name, lambda f: f.write(text))


def canonical(value):
    """Equal values in one JSON form: numbers by value (1 == 1.0 == np.int64(1)), bools and
    strings as they are, dicts and sequences element by element; anything else is refused."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if value is None or isinstance(value, str):
        return value
    if isinstance(value, numbers.Real):
        return float(value)
    if isinstance(value, dict):
        return {str(k): canonical(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [canonical(v) for v in value]
    raise TypeError(f"spec values must be numbers, strings, bools, None, lists or dicts, "
                    f"got {type(value).__name__}: {value!r}")


def digest(value, length=16):
    """Hex SHA-256 of the canonical JSON of `value`, cut to `length` characters."""
    text = json.dumps(canonical(value), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:length]


def code_digests(paths):
    """{file name: digest of its code} for each source file a task runs: a saved result is
    reused only while every one of them has the code it was made with.

    The digest is of the file's syntax tree without its docstrings (``ast.dump``), so a
    change that cannot change a result (a comment, a docstring, blank lines, line breaks)
    keeps the digest, and any change to the code changes it.
    """
    return {Path(p).name: _code_digest(Path(p).read_bytes()) for p in paths}


@functools.lru_cache(maxsize=64)  # one parse per version of a file, not one per task
def _code_digest(source):
    tree = ast.parse(source)
    for node in ast.walk(tree):  # drop every bare string statement: docstrings do nothing
        body = getattr(node, "body", None)
        if isinstance(body, list):
            node.body = [n for n in body if not (isinstance(n, ast.Expr) and isinstance(
                n.value, ast.Constant) and isinstance(n.value.value, str))] or [ast.Pass()]
    return hashlib.sha256(ast.dump(tree).encode()).hexdigest()[:16]


# ---------------------------------------------------------------------------------------
# The saved-run cache
# ---------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Task:
    """One run: `fn(*args)` returns a dict of arrays; `spec` describes all of its inputs."""

    name: str
    """Readable file-name prefix, e.g. "pendulum-length__scotil__seed003"."""
    fn: object
    """A picklable top-level function."""
    args: tuple
    """Its arguments (picklable)."""
    spec: dict
    """Everything the result depends on, as plain data; its digest names the saved file."""
    code: dict
    """code_digests of the files `fn` runs; changed code makes the saved result stale."""
    arrays: dict
    """name -> (numpy dtype str, shape) of every array the result must hold, e.g.
    {"return": ("float64", (300,))}, None for a free dimension; checked exactly when a
    saved result is loaded."""


def result_file(results_dir, task):
    """Where a task's result is saved: its name plus a digest of its spec and code, so runs
    of different inputs (or code) share a folder without overwriting each other."""
    return Path(results_dir) / f"{task.name}__{digest([task.spec, task.code], 12)}.npz"


def _meta(task):
    return canonical({"name": task.name, "spec": task.spec, "code": task.code})


def load_result(path, task):
    """A saved result and why it is not usable: (arrays, None) or (None, reason).

    The file must carry the task's spec and code digests and every array of `task.arrays`
    with exactly that dtype and shape, all finite; anything else is recomputed.
    """
    path = Path(path)
    if not path.exists():
        return None, "missing"
    try:
        with np.load(path, allow_pickle=False) as f:
            saved = json.loads(str(f["meta"]))
            arrays = {k: np.array(f[k]) for k in f.files if k != "meta"}
    except Exception as err:  # any damage: recompute, never trust
        return None, f"unreadable ({type(err).__name__}: {err})"
    if saved != _meta(task):
        return None, "its metadata is for other inputs"
    for name, (dtype, shape) in task.arrays.items():
        if name not in arrays:
            return None, f"array {name!r} is missing"
        a = arrays[name]
        fits = len(a.shape) == len(shape) and all(n is None or n == m
                                                  for n, m in zip(shape, a.shape))
        if a.dtype != np.dtype(dtype) or not fits:
            return None, (f"array {name!r} has dtype {a.dtype} and shape {a.shape}, "
                          f"expected {np.dtype(dtype)} and {tuple(shape)}")
        if a.dtype.kind in "fc" and not np.all(np.isfinite(a)):
            return None, f"array {name!r} is not finite"
    return arrays, None


def _saved_by_name(results_dir):
    """{task name: its saved result files, newest first}, from one listing of the folder."""
    found = {}
    for entry in os.scandir(results_dir):
        if entry.name.endswith(".npz") and "__" in entry.name and entry.is_file():
            found.setdefault(entry.name.rsplit("__", 1)[0], []).append(
                (entry.stat().st_mtime_ns, Path(entry.path)))
    return {name: [p for _, p in sorted(files, reverse=True)] for name, files in found.items()}


def _leaves(value, prefix=""):
    """{dotted key: value} of a nested spec dict, e.g. {"seed": 0.0, "dqn.lr": 0.001}."""
    if not isinstance(value, dict) or not value:
        return {prefix: value}
    return {k: v for key, sub in value.items()
            for k, v in _leaves(sub, f"{prefix}.{key}" if prefix else key).items()}


def _why_stale(older, task):
    """When a task's file is missing: what differs from the saved run of its name that would
    otherwise be reused, the nearest of `older` (fewest inputs that differ, then fewest
    source files, then the newest): the files whose code differs, and the inputs that
    differ too if any (e.g. "dqn_numpy.py changed; inputs changed: dqn.lr", after an
    edit of a default). None when no saved run is of that name or only inputs differ."""
    spec = _leaves(canonical(task.spec))
    nearest = None
    for age, old in enumerate(older):  # newest first
        try:
            with np.load(old, allow_pickle=False) as f:
                saved = json.loads(str(f["meta"]))
            code, inputs = saved["code"], _leaves(saved["spec"])
            changed = sorted(k for k in task.code if code.get(k) != task.code[k])
        except Exception:  # a damaged file names nothing
            continue
        differ = sorted(k for k in spec.keys() | inputs.keys() if spec.get(k) != inputs.get(k))
        if nearest is None or (len(differ), len(changed), age) < nearest[0]:
            nearest = (len(differ), len(changed), age), changed, differ
    if nearest is None or not nearest[1]:
        return None
    _, changed, differ = nearest
    return ", ".join(changed) + " changed" + (f"; inputs changed: {', '.join(differ)}"
                                              if differ else "")


def run_tasks(tasks, results_dir, executor=None, workers=None, progress=print, score=None):
    """Load each task's saved result or compute it; save every new result as it arrives.

    Parameters
    ----------
    tasks : dict key -> Task
    results_dir : path-like, a folder this process may write (see `lock`)
    executor : concurrent.futures.Executor, optional
        Any Executor (a Dask ``client.get_executor()``, ...); it is not shut down. Default:
        `pool(workers)`, capped at the number of tasks to compute.
    progress : callable(str), one line per finished task with elapsed time and ETA
    score : callable(arrays) -> str, optional, a short summary added to that line

    Returns
    -------
    results : dict key -> dict of arrays (tasks that crashed are missing)
    failures : list of (key, repr(error)), the crashed tasks (the others still run)
    computed : int, tasks computed by this call

    Raises
    ------
    Interrupted
        On Ctrl-C or SIGTERM (inside `interruptible`): pending tasks are cancelled, the
        default pool's workers ended, and every finished result is already saved.
    SaveFailed
        At the first result that cannot be saved, the same way: its path, the cause, and
        how many results are saved (they stay valid and are reused by the next call).
    """
    results, todo, first, older = {}, {}, {}, None
    for key, task in tasks.items():
        path = result_file(results_dir, task)
        if path in first:  # two keys, one run (e.g. a study cell this run does not read)
            continue
        first[path] = key
        saved, reason = load_result(path, task)
        if saved is not None:
            results[key] = saved
            continue
        if reason == "missing":
            older = _saved_by_name(results_dir) if older is None else older
            reason = _why_stale(older.get(task.name, ()), task)
        todo[key] = (task, reason)
    progress(f"{len(first)} runs: {len(first) - len(todo)} already saved, {len(todo)} to "
             f"compute, in {results_dir}")
    for task, reason in todo.values():
        if reason is not None:
            progress(f"recomputing {task.name}: {reason}")
    todo = {key: task for key, (task, _) in todo.items()}
    start = time.perf_counter()
    done = 0

    def save(key, arrays):
        nonlocal done
        task = todo[key]
        meta = np.array(json.dumps(_meta(task)))
        atomic_write(result_file(results_dir, task), lambda f: np.savez(f, **arrays, meta=meta))
        done += 1
        elapsed = time.perf_counter() - start
        note = f": {score(arrays)}" if score is not None else ""
        progress(f"[{done}/{len(todo)}] {task.name}{note} elapsed {elapsed:.0f}s "
                 f"eta {elapsed / done * (len(todo) - done):.0f}s")

    def where():
        n_saved = sum(path.is_file() for path in first)
        return f"{n_saved} of {len(first)} runs are saved in {results_dir}"

    fresh, failures = execute({k: (t.fn, t.args) for k, t in todo.items()}, executor,
                               workers, save, progress, where)
    results.update(fresh)
    for key, task in tasks.items():  # keys that share another key's file
        other = first.get(result_file(results_dir, task))
        if key not in results and other in results:
            results[key] = results[other]
    return results, failures, len(fresh)


# ---------------------------------------------------------------------------------------
# The pool: workers that ignore Ctrl-C, die with the parent and are ended on a stop
# ---------------------------------------------------------------------------------------
_STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def _watch_parent(parent_pid, first_ppid):
    """In a pool worker: exit as soon as the sweep's process is gone (however it died,
    even before this worker started watching, its pid then a zombie's)."""
    parent = multiprocessing.parent_process()  # its pipe closes when it dies
    while True:
        time.sleep(0.5)
        if os.getppid() != first_ppid or not parent.is_alive():  # re-parented, or it died
            os._exit(1)
        try:
            os.kill(parent_pid, 0)
        except ProcessLookupError:
            os._exit(1)


def _worker_init(parent_pid):
    """Pool worker set-up. The worker was forked with SIGINT and SIGTERM blocked (see
    `execute`), so no signal reaches it before these lines: Ctrl-C is ignored (the parent
    ends the workers), SIGTERM ends it at once without Python code (no traceback)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, _STOP_SIGNALS)
    threading.Thread(target=_watch_parent, args=(parent_pid, os.getppid()), daemon=True).start()


def pool(workers=None):
    """The default executor: a process pool of `workers` (default: the cores) whose workers
    die with this process and are ended when a stop interrupts `run_tasks`."""
    workers = os.cpu_count() if workers is None else check_int("workers", workers, 1)
    executor = concurrent.futures.ProcessPoolExecutor(
        max_workers=workers, initializer=_worker_init, initargs=(os.getpid(),))
    executor.ends_with_sweep = True
    return executor


def _end_pool(executor):
    """Cancel what has not started and end the workers now (not after their runs).

    ProcessPoolExecutor has no public call that ends running workers before Python 3.14
    (``terminate_workers``), so the worker processes are read from its ``_processes``.
    """
    processes = list((getattr(executor, "_processes", None) or {}).values())
    executor.shutdown(wait=False, cancel_futures=True)
    for p in processes:
        p.terminate()
    for p in processes:
        p.join(timeout=3)
        if p.is_alive():    # SIGTERM still blocked: forked but not yet in `_worker_init`
            p.kill()        # SIGKILL cannot be blocked; join reaps it, so none outlives this
            p.join()


def _call(fn, args):
    return fn(*args)


def execute(calls, executor, workers, on_result, progress, where):
    """Run `calls` (key -> (fn, args)) on `executor` (default: `pool(workers)` capped at the
    number of calls) and hand each success to `on_result(key, result)` in this process as
    it finishes; a crash is reported and the others go on. Returns (results, failures).
    On a stop, raises Interrupted whose message includes `where()`; when `on_result`
    raises SaveFailed, the same way (pending calls cancelled), with `where()` in it."""
    results, failures = {}, []
    if not calls:
        return results, failures
    own = executor is None
    if own:
        executor = pool(min(workers or os.cpu_count(), len(calls)))
    futures = {}
    try:
        # Workers are forked during submit: block the stop signals meanwhile, so a worker
        # never starts with this process's handlers (it would print a traceback).
        old_mask = signal.pthread_sigmask(signal.SIG_BLOCK, _STOP_SIGNALS)
        try:
            for key, (fn, args) in calls.items():
                futures[executor.submit(_call, fn, args)] = key
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, old_mask)
        for fut in concurrent.futures.as_completed(futures):
            key = futures[fut]
            try:
                result = fut.result()
            except Exception as err:  # one crash must not lose the others
                failures.append((key, repr(err)))
                progress(f"FAILED {key}: {err!r}")
                continue
            results[key] = result
            on_result(key, result)
    except (KeyboardInterrupt, SaveFailed) as err:
        for fut in futures:
            fut.cancel()
        if getattr(executor, "ends_with_sweep", False):
            _end_pool(executor)
        if isinstance(err, SaveFailed):
            raise SaveFailed(err.path, err.cause, f"{where()} and kept") from None
        raise Interrupted(_signum(err), f"{where()}; run the same command again to "
                          f"resume") from None
    finally:
        if own:
            executor.shutdown(wait=True)
    return results, failures


# ---------------------------------------------------------------------------------------
# One sweep per folder, and one way to stop
# ---------------------------------------------------------------------------------------
_HELD = set()
"""Lock files this process holds: `lock` nests within one process."""


@contextlib.contextmanager
def lock(folder, progress=print):
    """Hold `folder` (a results or a figures dir) for this process: an flock on its
    ``.sweep.lock``, released when the process dies. A second sweep on it is refused with
    RuntimeError naming the folder and the holder's PID; a lock file that cannot be
    written raises SaveFailed. Nested calls in the process that holds it pass through."""
    import fcntl

    path = (Path(folder) / ".sweep.lock").resolve()
    if path in _HELD:  # this process holds it already (a study inside a locked command)
        yield
        return
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as err:
        raise SaveFailed(path, err) from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 64, 0).decode(errors="replace").strip() or "unknown"
            raise RuntimeError(f"another sweep (process {holder}) is running in {folder}; "
                               f"wait for it to finish or use another folder") from None
        left = os.pread(fd, 64, 0).decode(errors="replace").strip()
        if left:
            progress(f"taking over the lock of {folder} left by process {left}, "
                     f"which has ended")
        try:
            os.ftruncate(fd, 0)
            os.pwrite(fd, str(os.getpid()).encode(), 0)
        except OSError as err:
            raise SaveFailed(path, err) from None
        for entry in os.scandir(folder):  # left by a killed sweep; not a folder or a link
            if TMP_NAME.fullmatch(entry.name) and entry.is_file(follow_symlinks=False):
                os.unlink(entry.path)
        _HELD.add(path)
        try:
            yield
        finally:
            _HELD.discard(path)
            with contextlib.suppress(OSError):  # the folder may be gone (the error is raised)
                os.ftruncate(fd, 0)  # only a killed process leaves its pid behind
    finally:
        os.close(fd)


class Interrupted(KeyboardInterrupt):
    """Ctrl-C or SIGTERM stopped the command; `signum` says which, the message what is kept."""

    def __init__(self, signum, message="stopped"):
        super().__init__(f"interrupted ({signal.Signals(signum).name}): {message}")
        self.signum = int(signum)

    @property
    def exit_code(self):
        """The shell's convention: 128 + the signal number (130 for SIGINT, 143 for SIGTERM)."""
        return 128 + self.signum


def _signum(err):
    """The signal behind a stop: the one `_first_signal` recorded, else SIGINT."""
    if isinstance(err, Interrupted):
        return err.signum
    if _STOP["signum"] is not None:
        return _STOP["signum"]
    return err.args[0] if err.args and isinstance(err.args[0], int) else signal.SIGINT


_STOP = {"signum": None}
"""The first stop signal this process received (None before): set by `_first_signal`."""


def _first_signal(signum, frame):
    """SIGINT/SIGTERM handler: raise KeyboardInterrupt(signum) once; any further signal
    exits at once with 128 + signum, without running Python code that could print.

    From then on the process is ending, so neither an error in a background thread or an
    exit handler nor a library's log line is printed: CPython's process pool, whose workers
    a group signal has killed, may find a future that this process has just cancelled and
    raise InvalidStateError in its manager thread, or, at exit, write to its wake-up pipe
    after closing it; a Dask cluster closing logs its workers' ends."""
    def exit_now(second, _frame):
        os._exit(128 + second)

    for s in _STOP_SIGNALS:
        signal.signal(s, exit_now)
    _STOP["signum"] = signum
    threading.excepthook = sys.unraisablehook = _quiet_thread
    logging.disable(logging.CRITICAL)
    raise KeyboardInterrupt(signum)


def stopping():
    """True once a stop signal has reached this command (inside `interruptible`): any error
    raised from then on may be the stop's doing, and is reported as the stop."""
    return _STOP["signum"] is not None


def _quiet_thread(args):
    """threading.excepthook and sys.unraisablehook once the process is stopping: print
    nothing."""


@contextlib.contextmanager
def interruptible():
    """The whole command's one stop path: inside, SIGINT and SIGTERM raise `Interrupted`
    (from any phase: checks, runs, summary, figures), a second signal exits at once.

    Once a stop signal has come, any exception that ends the block is that stop (a
    KeyboardInterrupt raised inside a C extension's import reaches Python as "ImportError:
    initialization failed"), and so is a normal end (a library may catch the error and
    warn, as matplotlib does for its 3D toolkit). The caller prints the message and exits with
    `exit_code`. Used in the main thread of a command; the handlers stay installed after a
    stop, since the process is ending.
    """
    if threading.excepthook is _quiet_thread:  # a new command (tests run several in one
        threading.excepthook = threading.__excepthook__  # process): errors and logs again
        sys.unraisablehook = sys.__unraisablehook__
        logging.disable(logging.NOTSET)
    _STOP["signum"] = None
    previous = {s: signal.signal(s, _first_signal) for s in _STOP_SIGNALS}
    stopped = False
    try:
        yield
        if _STOP["signum"] is not None:  # a library swallowed the stop (e.g. as a warning)
            raise KeyboardInterrupt(_STOP["signum"])
    except BaseException as err:
        if not isinstance(err, KeyboardInterrupt) and _STOP["signum"] is None:
            raise
        stopped = True
        if isinstance(err, Interrupted):
            raise
        raise Interrupted(_signum(err), "nothing was half-written; run the same command "
                          "again to resume") from None
    finally:
        if not stopped:
            for s, handler in previous.items():
                signal.signal(s, handler)


def check_int(name, value, minimum):
    """`value` as an int >= `minimum` (bools refused), else TypeError/ValueError naming it."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be an int >= {minimum}, got {value!r} "
                        f"({type(value).__name__})")
    if value < minimum:
        raise ValueError(f"{name} must be an int >= {minimum}, got {value!r}")
    return int(value)


def memory_bytes():
    """This machine's physical memory in bytes, or None where the system does not say."""
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (AttributeError, ValueError, OSError):
        return None


def check_fits(names, needed, what=None):
    """Refuse, before any work, what needs more than this machine's memory: ValueError
    naming `names` (the arguments that set the size) and every term of the estimate.
    `needed`: {what a term is for: its bytes}, or bytes for the one term `what`."""
    def gib(n):  # three digits, or whole GiB: 0.25, 36.6, 3,660
        return f"{n / 2**30:,.3g}" if n < 1000 * 2**30 else f"{n / 2**30:,.0f}"

    terms = needed if isinstance(needed, dict) else {what: needed}
    total, have = sum(terms.values()), memory_bytes()
    if have is not None and total > have:
        parts = f" ({' + '.join(gib(n) for n in terms.values())} GiB)" if len(terms) > 1 else ""
        raise ValueError(f"{names}: {' and '.join(terms)} would need about {gib(total)} GiB "
                         f"of memory{parts}, more than this machine's {gib(have)} GiB; lower "
                         f"{names}")


def check_sweep_args(executor, progress, results_dir, figures_dir):
    """Check a sweep's executor (an Executor or None) and progress (a callable), and make
    sure its folders can be written: returns (results_dir, figures_dir or results_dir)."""
    if executor is not None and not isinstance(executor, concurrent.futures.Executor):
        raise TypeError(f"executor must be a concurrent.futures.Executor or None, got "
                        f"{executor!r} ({type(executor).__name__})")
    if not callable(progress):
        raise TypeError(f"progress must be a callable taking one str (e.g. print), "
                        f"got {progress!r}")
    results_dir = check_writable("results_dir", results_dir)
    if figures_dir is None:
        return results_dir, results_dir
    return results_dir, check_writable("figures_dir", figures_dir)


def check_writable(name, folder):
    """Create `folder` if needed and check that a file can be written in it (before any
    work starts); ValueError naming `name` otherwise."""
    if not isinstance(folder, (str, os.PathLike)):
        raise TypeError(f"{name} must be a path (str or pathlib.Path), got "
                        f"{folder!r} ({type(folder).__name__})")
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        tempfile.NamedTemporaryFile(dir=folder).close()
    except OSError as err:
        raise ValueError(f"{name} {folder} cannot be written: {err}") from None
    return folder


def check_real(name, value):
    """A finite real number (bools refused), else TypeError naming it."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not np.isfinite(value):
        raise TypeError(f"{name} must be a finite real number, got {value!r}")


def check_choice(name, value, allowed):
    """`value` if it is one of the strings `allowed`, else ValueError naming it."""
    if not isinstance(value, str) or value not in allowed:
        raise ValueError(f"{name} must be one of {list(allowed)}, got {value!r}")
    return value


def check_names(name, values, allowed):
    """A non-empty list of distinct names from `allowed` (a lone string is refused)."""
    if isinstance(values, (str, bytes)) or not isinstance(values, (list, tuple)):
        raise TypeError(f"{name} must be a list of names from {list(allowed)}, got {values!r}")
    for v in values:
        check_choice(name, v, allowed)
    if not values or len(set(values)) != len(values):
        raise ValueError(f"{name} must be non-empty and without repeats, got {list(values)}")
    return list(values)


def check_seeds(name, seeds):
    """An int n (seeds 0..n-1) or a list/tuple of distinct ints >= 0, as a list."""
    if isinstance(seeds, numbers.Integral) and not isinstance(seeds, bool):
        return list(range(check_int(name, seeds, 1)))
    if not isinstance(seeds, (list, tuple, range)):
        raise TypeError(f"{name} must be an int >= 1 or a list of distinct ints >= 0, got "
                        f"{seeds!r} ({type(seeds).__name__})")
    seeds = [check_int(name, s, 0) for s in seeds]
    if not seeds or len(set(seeds)) != len(seeds):
        raise ValueError(f"{name} must be non-empty and without repeats (a repeated seed "
                         f"would be counted twice), got {seeds}")
    return seeds
