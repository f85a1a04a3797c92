"""Row digests: each ``runs.csv`` row carries an HMAC of its cells, keyed per campaign.

The key is made when a campaign starts and kept outside its results folder, in fddbench's state
directory (``$XDG_STATE_HOME/fddbench/row-keys``, else ``~/.local/state/fddbench/row-keys``),
named by the ``row_key_id`` the manifest records, in a folder only its owner may enter. When
fddbench runs as root the detector children have uids of their own and cannot read it; the key
file also belongs to another user, readable by its owner only, so that a child that keeps uid 0
without capabilities (where it cannot have its own uid) cannot read it either. A row edited
after it was written (by hand, or by a process that could write the file) no longer matches its
digest: ``--resume``, ``compare`` and
``load_results`` refuse the folder, naming the row. Without the key (another machine) a folder
cannot be verified and is read as it is.
"""

from __future__ import annotations

import hashlib
import hmac
import os
import secrets
from pathlib import Path

#: The column that holds a row's digest (the last of ``runs.csv``).
DIGEST_COLUMN = "row_digest"
_KEY_OWNER = 65534  # "nobody": a uid no campaign process runs as


def state_dir() -> Path:
    """fddbench's state directory (row keys live here, never in a results folder)."""
    base = os.environ.get("XDG_STATE_HOME") or os.path.join(os.path.expanduser("~"), ".local", "state")
    return Path(base) / "fddbench"


def _key_path(key_id: str) -> Path:
    if not key_id or any(c not in "0123456789abcdef" for c in key_id):
        raise ValueError(f"not a row key id: {key_id!r}")
    return state_dir() / "row-keys" / f"{key_id}.key"


def new_key() -> tuple[str, bytes]:
    """A new campaign key and its id; the key is stored for later verification.

    Returns
    -------
    (str, bytes)
        The id (recorded in the manifest) and the 32-byte key.
    """
    key, key_id = secrets.token_bytes(32), secrets.token_hex(16)
    path = _key_path(key_id)
    path.parent.mkdir(parents=True, exist_ok=True)
    try:  # the keys' folder is its owner's only: a child with a uid of its own cannot list it
        os.chmod(path.parent, 0o700)
    except OSError:
        pass
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o400)
    with os.fdopen(fd, "wb") as fh:
        fh.write(key)
    if os.geteuid() == 0:  # out of reach of uid 0 without CAP_DAC_OVERRIDE (the children)
        try:
            os.chown(path, _KEY_OWNER, _KEY_OWNER)
        except OSError:
            pass
    return key_id, key


def load_key(key_id: str | None) -> bytes | None:
    """The key of ``key_id``, or None when it is not on this machine (or unreadable)."""
    if not key_id:
        return None
    try:
        return _key_path(key_id).read_bytes()
    except (OSError, ValueError):
        return None


def row_digest(key: bytes, cells: list[str]) -> str:
    """The digest of one row: HMAC-SHA256 of its cells (every column but the digest), 32 hex."""
    data = "\x1f".join(cells).encode("utf-8", errors="surrogateescape")
    return hmac.new(key, data, hashlib.sha256).hexdigest()[:32]


def check_row(key: bytes, cells: list[str]) -> bool:
    """Whether a row's last cell is the digest of the others."""
    return len(cells) > 1 and hmac.compare_digest(cells[-1], row_digest(key, cells[:-1]))
