"""A Dask scheduler's address, checked before anything is built (light: the command line's parser uses it)."""

from __future__ import annotations

import urllib.parse

from underact.derive.errors import ModelError

CONNECT_TIMEOUT = 30.0  # [s] the scheduler handshake's default bound
_SCHEMES = ("tcp", "tls")


def scheduler_address(address: str) -> str:
    """``address`` as Dask's comm layer takes it (``tcp://host:port``; ``host:port`` gets ``tcp://``): a scheme
    Dask's scheduler does not speak (http://), no host or port, a port out of range, a path, query or user is an
    input error naming the form to give."""
    text = address.strip()
    form = "give the scheduler's address as tcp://HOST:PORT (e.g. tcp://127.0.0.1:8786)"
    full = text if "://" in text else f"tcp://{text}"
    parsed = urllib.parse.urlsplit(full)
    try:
        port = parsed.port
    except ValueError:
        port = None
    if parsed.scheme not in _SCHEMES or not parsed.hostname or port is None or not 0 < port < 65536:
        raise ModelError("not a Dask scheduler address", field="--scheduler", value=address, hint=form)
    if parsed.path not in ("", "/") or parsed.query or parsed.fragment or parsed.username:
        raise ModelError(
            "not a Dask scheduler address (it has a path, query or user)", field="--scheduler", value=address, hint=form
        )
    host = f"[{parsed.hostname}]" if ":" in parsed.hostname else parsed.hostname
    return f"{parsed.scheme}://{host}:{port}"
