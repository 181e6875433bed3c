"""PAD's bus: key space (``keys``) and Zenoh sessions and publishers (``session``)."""
from . import keys
from .session import (BusConfig, Publisher, Tokens, default_endpoint, open_session, raw_publisher,
                      replaced_keys)

__all__ = ["keys", "BusConfig", "Publisher", "Tokens", "default_endpoint", "open_session",
           "raw_publisher", "replaced_keys"]
