"""Checks that need the machine, run by every command before its work starts.

Output paths (a file option naming a folder, an unwritable place or a missing folder; a folder
option naming a file), a dashboard port already in use, reality profiles and scenarios: each
problem is a :class:`~twinnav.errors.UserError` (or the loader's own error), one line naming the
option. Nothing here creates a file or a folder.
"""

from __future__ import annotations

import socket
from collections.abc import Iterable

from twinnav.errors import UserError
from twinnav.outputs import check_output_file, check_output_folder
from twinnav.robots.reality import load_profile
from twinnav.sim.worlds import load_scenario


def check_outputs(args, files: Iterable[str] = (), folders: Iterable[str] = ()) -> None:
    """Every named output option of ``args`` (by dest), e.g. ``files=("json", "png")``."""
    for dest in files:
        check_output_file(getattr(args, dest, None), "--" + dest.replace("_", "-"))
    for dest in folders:
        check_output_folder(getattr(args, dest, None), "--" + dest.replace("_", "-"))


def check_port_free(host: str, port: int) -> None:
    """The dashboard can listen on ``host:port`` (bind and release a socket there)."""
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except (socket.gaierror, UnicodeError) as e:
        raise UserError(f"--host {host}: not an address of this machine ({e})") from None
    family, kind, proto, _, address = infos[0]
    with socket.socket(family, kind, proto) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(address)
        except OSError as e:
            reason = e.strerror or str(e)
            raise UserError(f"--port {port}: cannot listen on {host}:{port}: {reason}") from None


def check_reality(name: str | None) -> None:
    """A reality profile loads (raises the loader's one-line RealityError)."""
    if name is not None:
        load_profile(name)


def check_scenarios(names: Iterable[str] | str | None) -> None:
    """Every scenario loads (raises the loader's one-line ScenarioError)."""
    if names is None:
        return
    for name in [names] if isinstance(names, str) else names:
        load_scenario(name)
