"""Whether the daemon may listen where its settings say: beyond loopback, anyone who reaches
the port could create runs and restore or delete them, so that needs a token (api_token) or
an explicit `insecure`. Called once at start-up, before anything is created or bound."""

from __future__ import annotations

import ipaddress

from service.errors import InvalidValue
from service.settings import Settings

LOOPBACK_NAMES = ("localhost", "localhost.localdomain", "ip6-localhost")


def is_loopback(host: str) -> bool:
    name = host.strip().strip("[]").lower()
    if name in LOOPBACK_NAMES:
        return True
    try:
        return ipaddress.ip_address(name).is_loopback
    except ValueError:  # a host name other than localhost: it may resolve to anything
        return False


def check_exposure(settings: Settings) -> None:
    """Refuse to listen beyond loopback with neither a token nor `insecure` set."""
    if is_loopback(settings.host) or settings.token is not None or settings.insecure:
        return
    raise InvalidValue("host", settings.host,
                       "listening beyond loopback needs a token: set SIMGUARD_API_TOKEN (then "
                       "every mutation needs 'Authorization: Bearer <token>'), or "
                       "SIMGUARD_INSECURE=1 / --insecure to serve anyone who reaches the port "
                       "without one")
