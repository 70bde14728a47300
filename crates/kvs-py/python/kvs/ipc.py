"""The kvs shared-memory services (iceoryx2) from Python.

Feed a running ``kvs-controller`` from a Python vision pipeline, and watch it::

    import kvs.ipc
    pub = kvs.ipc.VisionPublisher("kvs/m16ib")            # <prefix>/vision
    t = kvs.ipc.monotonic_time_ns()                       # capture time, on the shared clock
    pub.publish(p_ct, R_ct, capture_time_ns=t)            # target pose in the camera frame
    status = kvs.ipc.StatusReader("kvs/m16ib").latest()   # mode, errors, counters, or None
    kvs.ipc.Operator("kvs/m16ib").engage()                # a started controller waits for this

Capture times are nanoseconds on ``CLOCK_MONOTONIC`` (:func:`monotonic_time_ns`), the clock
every kvs process stamps with. Errors raise :class:`kvs.IpcError`; bad arrays ``ValueError``.
"""

from __future__ import annotations

from typing import Any, Dict, Optional, Sequence

from . import _kvs

__all__ = ["VisionPublisher", "VisionReader", "StatusReader", "Operator", "monotonic_time_ns"]


def monotonic_time_ns() -> int:
    """Now on the monotonic clock shared by all kvs processes (ns)."""
    return _kvs.monotonic_time_ns()


class VisionPublisher:
    """Publishes ``kvs::VisionMeasurement`` on ``<prefix>/vision``.

    ``source`` identifies this pipeline (the controller tracks sequence numbers per source)."""

    def __init__(self, prefix: str, source: int = 2):
        self._inner = _kvs.VisionPublisher(prefix, source)

    def publish(
        self,
        position: Any,
        rotation: Optional[Any] = None,
        capture_time_ns: Optional[int] = None,
        quality: float = 1.0,
        variance: Optional[Sequence[float]] = None,
    ) -> int:
        """One measurement: ``position`` (3,) m and ``rotation`` (3, 3) of the target in the
        camera frame (``rotation=None``: position only), captured at ``capture_time_ns``
        (default now); ``quality`` in [0, 1]; ``variance``: 6 values (m², rad²) or None for the
        controller's configured noise. Returns the sequence number."""
        return self._inner.publish(position, rotation, capture_time_ns, quality,
                                   None if variance is None else [float(v) for v in variance])


class VisionReader:
    """Reads ``<prefix>/vision`` (monitoring, tests); out-of-order messages are skipped."""

    def __init__(self, prefix: str):
        self._inner = _kvs.VisionReader(prefix)

    def receive(self) -> Optional[Dict[str, Any]]:
        """The next measurement as a dict, or ``None``."""
        return self._inner.receive()

    @property
    def gaps(self) -> int:
        return self._inner.gaps

    @property
    def reordered(self) -> int:
        return self._inner.reordered


class StatusReader:
    """Reads ``kvs::ControllerStatus`` from ``<prefix>/status``."""

    def __init__(self, prefix: str):
        self._inner = _kvs.StatusReader(prefix)

    def latest(self) -> Optional[Dict[str, Any]]:
        """The newest status (mode, errors, counters) as a dict, or ``None`` if none arrived."""
        return self._inner.latest()


class Operator:
    """The operator's commands to a running ``kvs-controller`` (``<prefix>/operator``): a started
    controller holds until :meth:`engage`; after a safe stop (a fault) only :meth:`engage`
    resumes."""

    def __init__(self, prefix: str):
        self._inner = _kvs.Operator(prefix)

    def engage(self) -> None:
        """Start (or resume) pursuing the target; clears a latched safe stop."""
        self._inner.send("engage")

    def disengage(self) -> None:
        """Stop pursuing and hold."""
        self._inner.send("disengage")

    def reset(self) -> None:
        """Forget the estimate, the references and the mode (disengaged afterwards)."""
        self._inner.send("reset")
