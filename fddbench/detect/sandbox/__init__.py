"""The detector sandbox: every detector runs in a process of its own that never holds the truth.

- :mod:`.wire`: the messages (request kinds, trials as one block, replies without pickle);
- :mod:`.child`: a child's loop, which builds one detector and runs its trials;
- :mod:`.zygote`: the clean fork server the children come from;
- :mod:`.supervisor`: the supervisor's side, one :class:`Sandbox` per contender and thread.

The process that simulates a trial never imports or runs plugin code; a child never sees a
``Trial``, the truth, a sampled parameter or a seed. A plugin's crashes, hangs and errors are
outcomes of its runs (``crashed``, ``timeout``, ``error``), never exceptions of the campaign.
"""

from __future__ import annotations

from .child import watch_parent, watch_peer
from .supervisor import (
    MAX_SANDBOXES,
    Outcome,
    Sandbox,
    SandboxedDetector,
    SandboxedFactory,
    SandboxError,
    describe,
    sandbox_for,
)
from .wire import DetectorRef, Kind, TrialPayload, trial_payload
from .zygote import prestart_sandbox

__all__ = [
    "MAX_SANDBOXES",
    "DetectorRef",
    "Kind",
    "Outcome",
    "Sandbox",
    "SandboxError",
    "SandboxedDetector",
    "SandboxedFactory",
    "TrialPayload",
    "describe",
    "prestart_sandbox",
    "sandbox_for",
    "trial_payload",
    "watch_parent",
    "watch_peer",
]
