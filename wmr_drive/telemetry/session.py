"""One Zenoh session per process: built from a mapping of config paths or a JSON5 file, closed safely.

Mapping keys are Zenoh config paths (``"listen/endpoints"``, ``"scouting/multicast/enabled"``),
each value inserted with ``Config.insert_json5``. A JSON5 file replaces the mapping when given.
A relative ``transport/auth/usrpwd/dictionary_file`` in a file is resolved against the file's
folder, so a daemon started from any working directory (systemd) finds its user list.
"""

from __future__ import annotations

import argparse
import json
import logging
import threading
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import zenoh

log = logging.getLogger(__name__)

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
# The daemon's own defaults under the user's telemetry.zenoh (which wins, key by key). The control
# thread makes the telemetry puts itself (congestion control DROP). Toward a link whose queue is
# full (a stalled subscriber) zenoh waits for room before it drops: wait_before_drop per message,
# 1000 µs by default, and up to max_wait_before_drop_fragments, 50 ms by default, for a message
# too large for one batch, which it may route through this peer for others (a client's camera
# frames) while a put of ours waits behind it on the same link. Measured with a frozen subscriber
# and 64 KiB blobs routed through the daemon's peer: puts of up to 14-28 ms with zenoh's values,
# at most 3 ms with these (tests/system/test_telemetry_frozen_subscriber.py). A queue still full
# after them (two 64 KiB batches waiting) is a stalled link, not a burst.
DAEMON_DEFAULTS: dict[str, Any] = {
    "transport/link/tx/queue/congestion_control/drop/wait_before_drop": 100,  # µs
    "transport/link/tx/queue/congestion_control/drop/max_wait_before_drop_fragments": 1000,  # µs
}
_DICTIONARY_KEY = "transport/auth/usrpwd/dictionary_file"


class ZenohConfigError(Exception):
    """A Zenoh config mapping or file is invalid; the message names the key or file."""


def _insert(config: zenoh.Config, key: str, value: Any, source: str) -> None:
    try:
        config.insert_json5(key, json.dumps(value))
    except Exception as exc:  # zenoh raises ZError (or ValueError for bad JSON): name the key
        raise ZenohConfigError(f"{source}: zenoh key {key!r}: {exc}") from None


def load_config(
    zenoh_mapping: Mapping[str, Any] | None = None,
    config_file: str | Path | None = None,
    overrides: Mapping[str, Any] | None = None,
    defaults: Mapping[str, Any] | None = None,
) -> zenoh.Config:
    """A zenoh.Config from a JSON5 file (if given) or the mapping, then `overrides` on top.

    `defaults` go under the mapping (inserted first: a key of the mapping, or a section holding
    it, replaces them); with a file, each applies only where the file left zenoh's own default."""
    if config_file is not None:
        path = Path(config_file)
        try:
            config = zenoh.Config.from_file(str(path))
        except Exception as exc:
            raise ZenohConfigError(f"{path}: not a valid Zenoh JSON5 config: {exc}") from None
        _resolve_dictionary_file(config, path)
        if defaults:
            stock = zenoh.Config()
            for key, value in defaults.items():
                if _get(config, key) == _get(stock, key):
                    _insert(config, key, value, "default")
    else:
        config = zenoh.Config()
        for key, value in {**(defaults or {}), **(zenoh_mapping or {})}.items():
            _insert(config, key, value, "telemetry.zenoh")
    for key, value in (overrides or {}).items():
        _insert(config, key, value, "override")
    return config


def _get(config: zenoh.Config, key: str) -> Any:
    try:
        raw = config.get_json(key)
    except Exception:  # a key this zenoh does not know
        return None
    return json.loads(raw) if isinstance(raw, str) else raw


def _resolve_dictionary_file(config: zenoh.Config, path: Path) -> None:
    try:
        raw = config.get_json(_DICTIONARY_KEY)
    except Exception:  # key absent in this build or file: nothing to resolve
        return
    value = json.loads(raw) if isinstance(raw, str) else raw
    if isinstance(value, str) and value and not Path(value).is_absolute():
        _insert(config, _DICTIONARY_KEY, str((path.parent / value).resolve()), str(path))


def client_mapping(
    endpoint: str = DEFAULT_ENDPOINT,
    user: str | None = None,
    password: str | None = None,
) -> dict[str, Any]:
    """Config paths for a client that connects to exactly `endpoint`, no scouting, no listener."""
    mapping: dict[str, Any] = {
        "mode": "client",
        "connect/endpoints": [endpoint],
        "scouting/multicast/enabled": False,
        "listen/endpoints": [],
    }
    if user is not None:
        mapping["transport/auth/usrpwd/user"] = user
        mapping["transport/auth/usrpwd/password"] = password or ""
    return mapping


def open_session(
    zenoh_mapping: Mapping[str, Any] | None,
    config_file: str | None,
    overrides: Mapping[str, Any] | None = None,
    defaults: Mapping[str, Any] | None = None,
) -> zenoh.Session:
    """Open the process's session; raises ZenohConfigError for bad config, zenoh.ZError if unreachable."""
    return zenoh.open(load_config(zenoh_mapping, config_file, overrides, defaults))


def open_client(
    endpoint: str | None = None,
    config_file: str | None = None,
) -> zenoh.Session:
    """A client session for the CLI tools: `config_file` (credentials) with `endpoint` on top.

    Without a file the client connects to `endpoint` (default tcp/127.0.0.1:7447); with a file its
    own `connect/endpoints` stand unless `endpoint` is given. Multicast scouting is always off.
    """
    if config_file is None:
        return open_session(client_mapping(endpoint or DEFAULT_ENDPOINT), None)
    overrides: dict[str, Any] = {"scouting/multicast/enabled": False}
    if endpoint is not None:
        overrides["connect/endpoints"] = [endpoint]
    return open_session(None, config_file, overrides)


def close_session(session: zenoh.Session | None, timeout_s: float = 3.0) -> bool:
    """Close without raising; returns True when the close finished in time.

    close() can raise ZError, or hang with a stalled peer: it runs in a daemon thread that is
    abandoned after `timeout_s` so that process exit is never held up.
    """
    if session is None:
        return True
    outcome: list[bool] = []

    def _close() -> None:
        try:
            session.close()  # type: ignore[no-untyped-call]  # zenoh ships no annotation for it
            outcome.append(True)
        except Exception as exc:  # ZError on timeout with a stalled peer: log and carry on
            log.warning("zenoh session close failed: %s", exc)
            outcome.append(False)

    worker = threading.Thread(target=_close, name="zenoh-close", daemon=True)
    worker.start()
    worker.join(timeout_s)
    if worker.is_alive():
        log.warning("zenoh session close did not finish within %.1f s", timeout_s)
        return False
    return bool(outcome and outcome[0])


# --- shared by the CLI tools (monitor, send, record) ---------------------------------------


def add_connection_arguments(parser: argparse.ArgumentParser) -> None:
    """--connect and --zenoh-config, the same for every client tool."""
    parser.add_argument(
        "--connect", metavar="ENDPOINT", default=None,
        help=f"Zenoh endpoint of the daemon (default {DEFAULT_ENDPOINT}, or the --zenoh-config file's)",
    )
    parser.add_argument(
        "--zenoh-config", metavar="FILE", default=None,
        help="a Zenoh JSON5 client config, e.g. with credentials (config/zenoh-viewer.json5)",
    )


def open_cli_session(args: argparse.Namespace) -> zenoh.Session:
    """The client session the CLI flags ask for; raises ZenohConfigError or zenoh.ZError."""
    return open_client(getattr(args, "connect", None), getattr(args, "zenoh_config", None))


def robot_prefix(robot: str, prefix: str | None = None) -> str:
    """Key prefix of a robot: `prefix` when given, else wmr/<robot>."""
    return prefix.rstrip("/") if prefix else f"wmr/{robot}"
