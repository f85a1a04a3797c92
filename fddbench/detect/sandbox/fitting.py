"""Fitting a detector that learns, in its sandbox: the training trials in, the fitted state out.

The supervisor sends each training trial (:attr:`~.wire.Kind.TRAIN`), then asks for the fit
(:attr:`~.wire.Kind.FIT`); the child calls the plugin's ``fit`` confined as its runs are and
replies with the fitted instance pickled, as base64 in the reply's JSON header. This process
never unpickles it: the bytes go into :attr:`~.wire.DetectorRef.fitted`, from which every child
of that reference builds the fitted instance.
"""

from __future__ import annotations

import base64
import math
import time

from . import wire
from .supervisor import Sandbox, SandboxError, _describe_exit, _past_limit


def fit_in_sandbox(
    box: Sandbox, payloads: list[wire.TrialPayload], time_limit_s: float = 0.0
) -> tuple[bytes, float]:
    """Send the training trials, ask the child to fit, and return its fitted instance pickled.

    The bytes are opaque here (never unpickled outside a sandbox); with them in
    :attr:`~.wire.DetectorRef.fitted`, a child builds the fitted instance. ``time_limit_s``
    (0: none) bounds the whole fit.

    Returns
    -------
    (bytes, float)
        The pickled fitted instance, and the seconds the child spent in ``fit``.

    Raises
    ------
    SandboxError
        One line naming the detector when its fit fails, crashes or runs past the limit.
    """
    if box._pending:
        raise RuntimeError("trials sent to this detector are still waiting to be collected")
    box.start()
    begin = time.perf_counter()
    name = box.ref.detector
    try:
        for p in payloads:
            box._conn.send(wire.Kind.TRAIN.byte, *p.parts)
            got = box._receive(None)
            if got is None or got[0].get("status") != "ok":
                break
        else:
            box._conn.send(wire.Kind.FIT.byte)
            remaining = None if time_limit_s <= 0 else max(0.0, time_limit_s - (time.perf_counter() - begin))
            got = box._receive(remaining)
    except TimeoutError:
        box._stop()
        raise SandboxError(name, "fit", _past_limit(time_limit_s)) from None
    except (OSError, ValueError):
        got = None
    if got is None:
        code = box._stop(grace_s=1.0)
        raise SandboxError(name, "fit", f"detector process {_describe_exit(code)} during fit")
    header = got[0]
    if header.get("status") != "ok" or "state" not in header:
        raise SandboxError(name, "fit", wire.short(str(header.get("message", "unknown error"))))
    try:
        state = base64.b64decode(str(header["state"]), validate=True)
    except ValueError:
        raise SandboxError(name, "fit", "the fitted state is not base64") from None
    return state, float(header.get("seconds", math.nan))
