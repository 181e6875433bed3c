"""PAD's bus: key space (``keys``) and Zenoh sessions and publishers (``session``)."""
from . import keys
from .session import (BusConfig, Publisher, ReplacedKeys, default_endpoint, open_session,
                      raw_publisher, wait_for_tokens)

__all__ = ["keys", "BusConfig", "Publisher", "ReplacedKeys", "default_endpoint", "open_session",
           "raw_publisher", "wait_for_tokens"]
