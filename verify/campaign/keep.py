"""Whether campaigns share one kept LocalCluster: a block, light to import (the CLI wraps every command in it).

Within :func:`keeping_local_cluster`, the campaigns that name no scheduler share one LocalCluster
(``underact.verify.campaign.run.local_client``), started once, instead of each starting its own worker processes
and their imports (about 4 s on 2 cores, more than 100 samples of most campaigns); it is closed when the
outermost block ends. Outside any block a campaign starts its own cluster and closes it: a cluster left
running would keep its scheduler's event loop waking in the caller's process. ``underact tune`` and ``design``
(the functions and the commands) run inside the block.
"""

from __future__ import annotations

import sys
from collections.abc import Iterator
from contextlib import contextmanager
from contextvars import ContextVar

_KEEPING: ContextVar[int] = ContextVar("underact_keeping_local_cluster", default=0)


@contextmanager
def keeping_local_cluster() -> Iterator[None]:
    """The block (module docstring); nested blocks keep the outermost one's cluster. Usable as a decorator."""
    token = _KEEPING.set(_KEEPING.get() + 1)
    try:
        yield
    finally:
        _KEEPING.reset(token)
        run = sys.modules.get("underact.verify.campaign.run")  # nothing was started if it was never imported
        if _KEEPING.get() == 0 and run is not None:
            run.close_local_clusters()


def keeping() -> bool:
    """Inside :func:`keeping_local_cluster`."""
    return _KEEPING.get() > 0
