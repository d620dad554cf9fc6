"""xatlas's UV charts, computed in a child process that can be killed.

xatlas runs its own thread pool for every call, and its teardown can hang: the call's
destructor joins a worker that never wakes (seen once in about 1,500 calls on a 2-core
machine, during a whole extraction). The Python binding holds the GIL while it waits, so a
hang in-process freezes every thread of the extractor, with no error and no way out. In a
child process a hung call is a timeout: the child is killed and the call tried again in a
new one.

The child is ``python -m extractor.output.uv_charts``, fed arrays on its stdin and
answering on its stdout (a JSON line of dtype and shape, then the raw bytes: no pickle, and
numpy's own .npy reader wants a seekable file); a plain subprocess rather than
multiprocessing, whose spawn re-imports the caller's main module (a script that calls the
extractor without a ``__main__`` guard would run again in the child).
"""

from __future__ import annotations

import atexit
import json
import os
import signal
import subprocess
import sys
import threading
from typing import IO

import numpy as np

TIMEOUT_S = 120.0  # one part's charts take well under a second; a hang never ends
ATTEMPTS = 3

_lock = threading.Lock()  # one child for the process, started on first use
_child: subprocess.Popen[bytes] | None = None


class ChartError(RuntimeError):
    """xatlas hung or failed on a mesh in every attempt."""


_DTYPES = {"<f4", "<u4", "<i4", "<i8", "<u8"}  # what the two sides send
_MAX_BYTES = 1 << 30


def send_array(fp: IO[bytes], a: np.ndarray) -> None:
    a = np.ascontiguousarray(a)
    fp.write((json.dumps({"dtype": a.dtype.str, "shape": list(a.shape)}) + "\n").encode())
    fp.write(a.tobytes())


def recv_array(fp: IO[bytes]) -> np.ndarray:
    """One array from ``fp`` (EOFError at its end; ValueError for anything malformed)."""
    line = fp.readline(4096)
    if not line:
        raise EOFError("the other side closed the pipe")
    try:
        head = json.loads(line)
        dtype, shape = np.dtype(str(head["dtype"])), [int(n) for n in head["shape"]]
    except (KeyError, TypeError, ValueError) as e:
        raise ValueError(f"not an array header: {line[:80]!r}") from e
    if dtype.str not in _DTYPES or any(n < 0 for n in shape) or len(shape) > 3:
        raise ValueError(f"unexpected array {head}")
    n = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
    if n > _MAX_BYTES:
        raise ValueError(f"array of {n} bytes")
    data = fp.read(n)
    if len(data) < n:
        raise EOFError("the pipe closed inside an array")
    return np.frombuffer(data, dtype).reshape(shape).copy()


def charts_here(vertices: np.ndarray, faces: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """xatlas.parametrize in this process: (vertex map, faces, uv)."""
    import xatlas

    vmap, new_faces, uv = xatlas.parametrize(np.ascontiguousarray(vertices, np.float32),
                                             np.ascontiguousarray(faces, np.uint32))
    return np.asarray(vmap), np.asarray(new_faces), np.asarray(uv)


# the child's command line (a test swaps in one that never answers)
CHILD = [sys.executable, "-m", "extractor.output.uv_charts"]


def _start() -> subprocess.Popen[bytes]:
    global _child
    if _child is None or _child.poll() is not None:
        # this copy of the package first: the child imports the same code as the parent
        root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(
            [root, *filter(None, [os.environ.get("PYTHONPATH")])]))
        _child = subprocess.Popen(CHILD, stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=env)
    return _child


def _stop() -> None:
    global _child
    if _child is not None:
        if _child.poll() is None:
            _child.kill()
        _child.wait()
        for pipe in (_child.stdin, _child.stdout):
            if pipe is not None:
                pipe.close()
        _child = None


atexit.register(_stop)


def parametrize(vertices: np.ndarray, faces: np.ndarray, timeout_s: float = TIMEOUT_S,
                attempts: int = ATTEMPTS) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """xatlas.parametrize(vertices, faces) -> (vertex map, faces, uv), in the child
    process; a call that takes longer than ``timeout_s`` kills the child and is tried again
    in a new one, up to ``attempts`` times in all (then ChartError)."""
    v = np.ascontiguousarray(vertices, np.float32)
    f = np.ascontiguousarray(faces, np.uint32)
    why = "no attempt"
    for _ in range(max(1, attempts)):
        with _lock:
            child = _start()
            assert child.stdin is not None and child.stdout is not None
            watchdog = threading.Timer(timeout_s, child.kill)
            watchdog.start()
            try:
                send_array(child.stdin, v)
                send_array(child.stdin, f)
                child.stdin.flush()
                out = tuple(recv_array(child.stdout) for _ in range(3))
                return out[0], out[1], out[2]
            except (OSError, ValueError, EOFError) as e:  # killed, or the child failed
                why = f"{type(e).__name__}: {e}" if watchdog.is_alive() else \
                    f"no answer in {timeout_s:.0f} s"
                _stop()
            finally:
                watchdog.cancel()
    raise ChartError(f"xatlas gave no charts for a mesh of {len(f)} faces in {attempts} "
                     f"attempts ({why})")


def _serve(stdin: IO[bytes], stdout: IO[bytes]) -> None:
    """The child: (vertices, faces) in, (vertex map, faces, uv) out, until stdin closes."""
    while True:
        try:
            v = recv_array(stdin)
        except (EOFError, ValueError):
            return  # the parent closed the pipe (or went away)
        f = recv_array(stdin)
        for a in charts_here(v, f):
            send_array(stdout, a)
        stdout.flush()


if __name__ == "__main__":
    # Ctrl-C in the terminal reaches the child too: it is the parent's to stop (it closes
    # the pipe, or kills it), without a second traceback from here
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # the answers go on a copy of stdout; anything printed (by xatlas or a library it
    # loads) goes to stderr instead of into the arrays
    answers = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)
    _serve(sys.stdin.buffer, answers)
