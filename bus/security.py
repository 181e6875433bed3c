"""Multi-host security on Zenoh's own mechanisms: mutual TLS on every link, and an access-control
list on the router so that only named actors may publish on the keys that move the robot.

A graph over several hosts runs its actors as Zenoh *clients* of one router (``pad router``):
every message then passes the router, where the ACL applies (peers linked directly would pass it
by). With ``enable_mtls`` the router refuses a link without a certificate signed by the graph's
CA; the ACL names the certificates' common names (CN) allowed to publish commands.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

#: keys whose messages make the robot act: the compiled script, and the robot's own commands
COMMAND_KEYS = ("pad/script/**", "pad/robot/**")


def tls_settings(ca: str, cert: str, key: str) -> dict[str, Any]:
    """Zenoh config entries (for :class:`pad.bus.BusConfig` ``extra``) for mutual TLS with the
    CA ``ca`` and this process's ``cert`` / ``key`` (PEM files), on links it listens on and
    links it opens. A clear error names a file that is missing."""
    for what, path in (("CA certificate", ca), ("certificate", cert), ("private key", key)):
        if not Path(path).is_file():
            raise ValueError(f"TLS {what} {path!r}: no such file")
    base = "transport/link/tls/"
    return {base + "root_ca_certificate": str(ca), base + "enable_mtls": True,
            base + "listen_certificate": str(cert), base + "listen_private_key": str(key),
            base + "connect_certificate": str(cert), base + "connect_private_key": str(key)}


def command_acl(trusted: tuple[str, ...] | list[str],
                keys: tuple[str, ...] = COMMAND_KEYS) -> dict[str, Any]:
    """The router's ``access_control``: everything is allowed but a ``put`` on ``keys``, which
    only certificates with a CN in ``trusted`` may make (measured on Zenoh 1.10: the allow for
    the named subject holds over the deny for everyone)."""
    trusted = [t for t in trusted if t]
    if not trusted:
        raise ValueError("command_acl: name at least one trusted certificate CN")
    return {"access_control": {
        "enabled": True,
        "default_permission": "allow",
        "rules": [
            {"id": "commands-closed", "permission": "deny", "flows": ["ingress"],
             "messages": ["put", "delete"], "key_exprs": list(keys)},
            {"id": "commands-open", "permission": "allow", "flows": ["ingress"],
             "messages": ["put", "delete"], "key_exprs": list(keys)},
        ],
        "subjects": [{"id": "anyone"}, {"id": "trusted", "cert_common_names": trusted}],
        "policies": [{"rules": ["commands-closed"], "subjects": ["anyone"]},
                     {"rules": ["commands-open"], "subjects": ["trusted"]}],
    }}
