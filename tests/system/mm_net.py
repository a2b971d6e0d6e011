"""Network namespaces for the multi-machine test: a router namespace joined to each node namespace
by a veth pair (a star, like machines on a switch around the router's host). Addresses are private
10.x addresses that exist only inside these namespaces. Everything is deleted by ``delete()``."""

from __future__ import annotations

import secrets
import shutil
import subprocess
from dataclasses import dataclass, field


def ip(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    return subprocess.run(["ip", *args], check=check, capture_output=True, text=True)


@dataclass
class Host:
    name: str  # role
    ns: str  # namespace
    addr: str  # its address on the link to the router
    router_addr: str  # the router's address on that link
    veth: str  # its end of the veth pair (in ns)
    router_veth: str  # the router's end (in the router namespace)


@dataclass
class Star:
    """``Star(["controller", "planner", "recorder"])``: namespaces ``ff<suffix>-router`` and
    ``ff<suffix>-<role>``; host i on 10.213.<i>.2/24, the router on 10.213.<i>.1/24."""

    roles: list[str]
    suffix: str = field(default_factory=lambda: secrets.token_hex(3))
    router_ns: str = ""
    hosts: dict[str, Host] = field(default_factory=dict)
    created: list[str] = field(default_factory=list)

    @staticmethod
    def available() -> str | None:
        """Why namespaces cannot be used here, or None."""
        import os

        if shutil.which("ip") is None:
            return "the `ip` command (iproute2) is not installed"
        if os.geteuid() != 0:
            return "network namespaces need root (ip netns add)"
        return None

    def create(self) -> "Star":
        self.router_ns = f"ff{self.suffix}-router"
        self._add_ns(self.router_ns)
        for i, role in enumerate(self.roles, start=1):
            ns = f"ff{self.suffix}-{role}"
            self._add_ns(ns)
            h = Host(role, ns, f"10.213.{i}.2", f"10.213.{i}.1", f"fn{i}{self.suffix}", f"fr{i}{self.suffix}")
            # Created in this namespace, moved at once: the names carry the random suffix.
            ip("link", "add", h.router_veth, "netns", self.router_ns, "type", "veth", "peer", "name", h.veth, "netns", ns)
            ip("-n", self.router_ns, "addr", "add", f"{h.router_addr}/24", "dev", h.router_veth)
            ip("-n", ns, "addr", "add", f"{h.addr}/24", "dev", h.veth)
            ip("-n", self.router_ns, "link", "set", h.router_veth, "up")
            ip("-n", ns, "link", "set", h.veth, "up")
            self.hosts[role] = h
        return self

    def _add_ns(self, ns: str) -> None:
        ip("netns", "add", ns)
        self.created.append(ns)
        ip("-n", ns, "link", "set", "lo", "up")

    def exec(self, ns: str, *cmd) -> list[str]:
        return ["ip", "netns", "exec", ns, *map(str, cmd)]

    def link(self, role: str, up: bool) -> None:
        """Cut (or restore) ``role``'s link: its veth end in the router namespace down (or up)."""
        h = self.hosts[role]
        ip("-n", self.router_ns, "link", "set", h.router_veth, "up" if up else "down")

    def pids(self) -> list[int]:
        out = []
        for ns in self.created:
            r = ip("netns", "pids", ns, check=False)
            out += [int(p) for p in r.stdout.split()]
        return out

    def delete(self) -> list[str]:
        """Deletes every namespace created (their veths go with them); returns errors."""
        errors = []
        for ns in reversed(self.created):
            r = ip("netns", "del", ns, check=False)
            if r.returncode != 0:
                errors.append(f"{ns}: {r.stderr.strip()}")
        self.created.clear()
        return errors


def star_of(roles: list[str]):
    """A pytest fixture's body: the ``Star`` of ``roles``, created, yielded and always deleted;
    the test is skipped where namespaces cannot be made (``Star.available``)."""
    import pytest

    why = Star.available()
    if why:
        pytest.skip(f"multi-machine test skipped: {why}")
    s = Star(roles)
    try:
        s.create()
        yield s
    finally:
        errors = s.delete()
        assert not errors, errors
