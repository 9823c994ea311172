"""A lab of three PCs on this machine: network namespaces for the server and the experimenter's PC,
the participant's PC in the root namespace, joined by veth pairs (needs root and ``ip``).

    participant (root ns) 10.231.K.2 --- 10.231.K.1  server (ns racelab-srv-K)
    experimenter (ns racelab-exp-K) 10.231.K.6 --- 10.231.K.5  server

A program runs on a PC by ``ip netns exec NAME``; chromium on the experimenter's PC through a
wrapper script (``chromium_on``). Each PC reaches the server only by its veth address, so a port
the server binds on its loopback is out of reach of both, as on real separate machines.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

from tests.support.browser import CHROMIUM


def _ip(*args: str, netns: str | None = None) -> None:
    command = ["ip", *(["netns", "exec", netns, "ip"] if netns else []), *args]
    subprocess.run(command, check=True, capture_output=True, text=True, timeout=30)


def unavailable() -> str | None:
    """Why no lab network can be made here, or None."""
    if os.geteuid() != 0:
        return "network namespaces need root"
    if shutil.which("ip") is None:
        return "no `ip` command (iproute2)"
    return None


@dataclass
class LabNetwork:
    """The namespaces and addresses of one lab (``with LabNetwork(k) as lab``; k in 0..255)."""

    k: int

    @property
    def server_ns(self) -> str:
        return f"racelab-srv-{self.k}"

    @property
    def experimenter_ns(self) -> str:
        return f"racelab-exp-{self.k}"

    @property
    def server_for_participant(self) -> str:
        """The server's address as the participant's PC reaches it."""
        return f"10.231.{self.k}.1"

    @property
    def server_for_experimenter(self) -> str:
        """The server's address as the experimenter's PC reaches it."""
        return f"10.231.{self.k}.5"

    def __enter__(self) -> LabNetwork:
        self.__exit__()
        k, srv, exp = self.k, self.server_ns, self.experimenter_ns
        _ip("netns", "add", srv)
        _ip("netns", "add", exp)
        _ip("link", "set", "lo", "up", netns=srv)
        _ip("link", "set", "lo", "up", netns=exp)
        # participant <-> server
        _ip("link", "add", f"rlp{k}", "type", "veth", "peer", "name", f"rlps{k}")
        _ip("link", "set", f"rlps{k}", "netns", srv)
        _ip("addr", "add", f"10.231.{k}.2/30", "dev", f"rlp{k}")
        _ip("link", "set", f"rlp{k}", "up")
        _ip("addr", "add", f"10.231.{k}.1/30", "dev", f"rlps{k}", netns=srv)
        _ip("link", "set", f"rlps{k}", "up", netns=srv)
        # experimenter <-> server
        _ip("link", "add", f"rle{k}", "type", "veth", "peer", "name", f"rles{k}")
        _ip("link", "set", f"rle{k}", "netns", exp)
        _ip("link", "set", f"rles{k}", "netns", srv)
        _ip("addr", "add", f"10.231.{k}.6/30", "dev", f"rle{k}", netns=exp)
        _ip("link", "set", f"rle{k}", "up", netns=exp)
        _ip("addr", "add", f"10.231.{k}.5/30", "dev", f"rles{k}", netns=srv)
        _ip("link", "set", f"rles{k}", "up", netns=srv)
        return self

    def __exit__(self, *_exc) -> None:
        for command in (
            ["link", "del", f"rlp{self.k}"],
            ["netns", "del", self.server_ns],
            ["netns", "del", self.experimenter_ns],
        ):
            subprocess.run(["ip", *command], capture_output=True, timeout=30)

    def on_server(self, command: list[str]) -> list[str]:
        """``command`` run on the server's PC."""
        return ["ip", "netns", "exec", self.server_ns, *command]

    def chromium_on_experimenter(self, folder: Path) -> Path:
        """An executable that runs chromium on the experimenter's PC (Playwright's executable_path)."""
        script = folder / "chromium-experimenter"
        script.write_text(f'#!/bin/sh\nexec ip netns exec {self.experimenter_ns} {CHROMIUM} "$@"\n')
        script.chmod(0o755)
        return script
