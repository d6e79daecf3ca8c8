"""Tags of challenge records: an HMAC-SHA256 keyed by the round's secret over the canonical record.

Without the secret nobody can make a valid tag; once the round is revealed anyone can check every one.
The canonical form is the record's JSON with sorted keys and no spaces, the ``tag`` field left out.
"""

from __future__ import annotations

import hashlib
import hmac
import json
from typing import Any

TAG_PREFIX = "hmac-sha256:"
_DOMAIN = b"evl-bench record v2\n"


def canonical(record: dict[str, Any]) -> bytes:
    """The bytes a tag covers: every field but ``tag``, as sorted-key compact JSON."""
    body = {k: v for k, v in record.items() if k != "tag"}
    return json.dumps(body, sort_keys=True, separators=(",", ":")).encode()


def make_tag(secret: bytes, record: dict[str, Any]) -> str:
    """The record's tag under ``secret``."""
    return TAG_PREFIX + hmac.new(secret, _DOMAIN + canonical(record), hashlib.sha256).hexdigest()


def check_tag(secret: bytes, record: dict[str, Any]) -> bool:
    """True if the record carries the tag ``secret`` gives it (constant-time comparison)."""
    tag = record.get("tag")
    return isinstance(tag, str) and hmac.compare_digest(tag, make_tag(secret, record))
