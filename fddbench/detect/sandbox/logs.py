"""Where the sandbox children's stdout and stderr go: a campaign's log files, or this
process's stderr, each bounded."""

from __future__ import annotations

import os
import sys
import threading
from pathlib import Path
from typing import Any

#: Where the children's stdout and stderr go: a folder (a campaign's ``logs/``, one file per
#: detector, each cut at :data:`MAX_LOG_BYTES`), or None: this process's stderr, cut likewise.
LOG_DIR: Path | None = None
#: Most bytes of a plugin's output kept per log file (or per child on stderr).
MAX_LOG_BYTES = 1 << 20


def log_name(ref: Any) -> str:
    """The log file name of a detector reference: readable, and distinct per tuning/overrides."""
    import hashlib
    import re

    key = repr((ref.detector, ref.tuning, tuple(ref.overrides)))
    stem = re.sub(r"[^A-Za-z0-9_.=-]+", "_", Path(str(ref.detector).split(":")[-1]).name)[:40]
    return f"{stem}-{hashlib.sha256(key.encode()).hexdigest()[:8]}.log"


def within(chunk: bytes, room: int) -> bytes:
    """What of ``chunk`` fits in ``room`` bytes of a log, with a note where it was cut."""
    if room <= 0:
        return b""
    if len(chunk) <= room:
        return chunk
    return chunk[:room] + f"\n[fddbench: output cut at {MAX_LOG_BYTES} bytes]\n".encode()


def collect_output(fd: int, ref: Any) -> None:
    """Read a child's output pipe in a daemon thread into its log (bounded); never the terminal's
    stdout, so ``--format json`` and tables stay clean."""

    def pump() -> None:
        kept = 0
        with os.fdopen(fd, "rb", buffering=0) as pipe:
            while chunk := pipe.read(65536):  # drained also when full: a plugin never blocks
                # Looked up per chunk: a child kept across campaigns writes to the current one's.
                target = None if LOG_DIR is None else LOG_DIR / log_name(ref)
                try:
                    if target is None:
                        piece = within(chunk, MAX_LOG_BYTES - kept)
                        kept += len(piece)
                        sys.stderr.buffer.write(piece)
                        sys.stderr.flush()
                    else:
                        import fcntl

                        target.parent.mkdir(parents=True, exist_ok=True)
                        with target.open("ab") as fh:
                            # Several children of one contender (a pair's runs side by side,
                            # --jobs) write one log: its size is read and grown under a lock.
                            fcntl.flock(fh, fcntl.LOCK_EX)
                            fh.write(within(chunk, MAX_LOG_BYTES - fh.seek(0, os.SEEK_END)))
                except (OSError, ValueError, AttributeError):
                    pass

    threading.Thread(target=pump, name="fddbench-child-output", daemon=True).start()
