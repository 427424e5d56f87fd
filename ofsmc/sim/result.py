"""Simulation results and their file format.

A result file is a NumPy ``.npz`` archive (uncompressed) holding one array per logged signal
plus ``__ofsmc__``, a JSON document with ``format`` = ``"ofsmc-result"``, ``version`` and the
run's metadata. Files are written atomically: to a temporary file beside the target, then
renamed over it, so a crash never leaves half a file under the final name.

Signals (shape ``(n,)`` or ``(n, nv)`` or ``(n, p)``, n samples at ``t``):
``t, q, v, q_d, qd_d, qdd_d, q_meas, tau_cmd, tau, tau_applied`` always; ``q_hat, v_hat``
with an observer; ``S, theta_hat`` for the sliding-mode controllers; ``V`` where the
Lyapunov function is defined.
"""

from __future__ import annotations

import io
import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ofsmc._files import atomic_write
from ofsmc._json import json_plain
from ofsmc._validation import FloatArray
from ofsmc.errors import ResultFileError

__all__ = ["FORMAT", "FORMAT_VERSION", "Result", "load_result"]

FORMAT = "ofsmc-result"
FORMAT_VERSION = 1
#: ``error`` and ``stopped`` end runs on a real robot (:mod:`ofsmc.franka`): the robot or its
#: connection failed, or ofsmc's own safety check stopped the motion
STATUSES = ("ok", "diverged", "interrupted", "error", "stopped")
#: signals with one column per joint
JOINT_SIGNALS = ("q", "v", "q_d", "qd_d", "qdd_d", "q_meas", "tau_cmd", "tau", "tau_applied",
                 "q_hat", "v_hat", "S")


@dataclass
class Result:
    """A closed-loop run: logged signals, metadata and status.

    Attributes:
        signals: name → array, first axis time.
        meta: JSON-serializable metadata (robot, controller, gains, noise, seed, versions...).
        status: ``ok``, ``diverged`` or ``interrupted``; on a real robot also ``error`` (the
            robot or its connection stopped the run) and ``stopped`` (ofsmc's safety check did).
        t_end: time of the last logged sample [s].
    """

    signals: dict[str, FloatArray]
    meta: dict[str, Any] = field(default_factory=dict)
    status: str = "ok"
    t_end: float = 0.0
    message: str = ""

    def __getattr__(self, name: str) -> FloatArray:
        signals = self.__dict__.get("signals", {})
        if name in signals:
            return signals[name]
        raise AttributeError(name)

    @property
    def t(self) -> FloatArray:
        return self.signals["t"]

    @property
    def nv(self) -> int:
        return int(self.signals["q"].shape[1])

    def metrics(self, transient: float | None = None) -> dict[str, Any]:
        """The run's metrics (see :func:`~ofsmc.sim.compute_metrics`)."""
        from ofsmc.sim.metrics import compute_metrics

        return compute_metrics(self, transient=transient)

    # -------------------------------------------------------------------------------- files

    def save(self, path: str | Path) -> Path:
        """Write the result atomically to ``path`` (``.npz``); return the path."""
        path = Path(path)
        if path.suffix != ".npz":
            path = path.with_name(path.name + ".npz")
        header = json_plain({"format": FORMAT, "version": FORMAT_VERSION,
                             "status": self.status, "t_end": self.t_end,
                             "message": self.message, "meta": self.meta})
        arrays = {k: np.ascontiguousarray(v) for k, v in self.signals.items()}
        arrays["__ofsmc__"] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
        return atomic_write(path, lambda fh: np.savez(fh, **arrays))


def load_result(path: str | Path) -> Result:
    """Read a result file written by :meth:`Result.save`.

    Raises:
        ResultFileError: missing, truncated or not an ofsmc result (the message says which).
    """
    path = Path(path)
    if not path.is_file():
        raise ResultFileError(f"result file not found: {path}")
    try:
        with open(path, "rb") as fh:
            raw = fh.read()
        archive = np.load(io.BytesIO(raw), allow_pickle=False)
        if not isinstance(archive, np.lib.npyio.NpzFile):
            raise ResultFileError(
                f"{path}: a single NumPy array (.npy data), not an ofsmc result; expected an "
                ".npz archive written by ofsmc (Result.save)")
        names = archive.files
    except (zipfile.BadZipFile, ValueError, OSError, EOFError) as err:
        raise ResultFileError(
            f"{path}: not an ofsmc result file (expected an .npz archive written by ofsmc; "
            f"it may be truncated): {err}"
        ) from err
    if "__ofsmc__" not in names:
        raise ResultFileError(f"{path}: an .npz archive but not an ofsmc result (no header)")
    try:
        header = json.loads(bytes(archive["__ofsmc__"]).decode())
        signals = {k: archive[k] for k in names if k != "__ofsmc__"}
    except (zipfile.BadZipFile, ValueError, OSError, EOFError, json.JSONDecodeError) as err:
        raise ResultFileError(f"{path}: ofsmc result file is damaged or truncated: {err}") from err
    if not isinstance(header, dict):
        raise ResultFileError(f"{path}: the ofsmc header is a JSON {type(header).__name__}; "
                              "expected a JSON object")
    if header.get("format") != FORMAT:
        raise ResultFileError(f"{path}: header format {header.get('format')!r}, expected {FORMAT}")
    version = header.get("version")
    if isinstance(version, bool) or not isinstance(version, int):
        raise ResultFileError(f"{path}: header version {version!r}; expected a whole number "
                              f"(this ofsmc writes {FORMAT_VERSION})")
    if version > FORMAT_VERSION:
        raise ResultFileError(
            f"{path}: result format version {version} is newer than this ofsmc "
            f"reads ({FORMAT_VERSION}); upgrade ofsmc"
        )
    meta, status = header.get("meta", {}), header.get("status", "ok")
    if not isinstance(meta, dict):
        raise ResultFileError(f"{path}: header meta is a {type(meta).__name__}; expected an object")
    if status not in STATUSES:
        raise ResultFileError(f"{path}: status {status!r}; expected one of {', '.join(STATUSES)}")
    try:
        t_end = float(header.get("t_end", 0.0))
    except (TypeError, ValueError):
        raise ResultFileError(f"{path}: header t_end {header.get('t_end')!r} is not a time "
                              "[s]") from None
    _check_signals(path, signals)
    return Result(signals=signals, meta=meta, status=status, t_end=t_end,
                  message=str(header.get("message", "")))


def _check_signals(path: Path, signals: dict[str, np.ndarray]) -> None:
    """Every signal has one row per sample of ``t``; joint signals are ``(n, nv)``."""
    for key in ("t", "q", "tau"):
        if key not in signals:
            raise ResultFileError(f"{path}: result file lacks the signal {key!r}")
    t = signals["t"]
    if t.ndim != 1 or t.dtype.kind not in "fi":
        raise ResultFileError(f"{path}: signal 't' has shape {t.shape} and dtype {t.dtype}; "
                              "expected a 1-D array of times [s]")
    n = t.size
    nv = None
    for key, arr in signals.items():
        if arr.dtype.kind not in "fiub":
            raise ResultFileError(f"{path}: signal {key!r} has dtype {arr.dtype}; expected "
                                  "numbers")
        if arr.shape[:1] != (n,):
            raise ResultFileError(f"{path}: signal {key!r} has shape {arr.shape}; expected "
                                  f"{n} rows, one per sample of t")
        if key in JOINT_SIGNALS:
            if arr.ndim != 2:
                raise ResultFileError(f"{path}: signal {key!r} has shape {arr.shape}; expected "
                                      "(samples, joints)")
            if nv is None:
                nv = arr.shape[1]
            elif arr.shape[1] != nv:
                raise ResultFileError(f"{path}: signal {key!r} has {arr.shape[1]} joints, "
                                      f"others {nv}")
