"""Keep uvicorn's access log readable: the pages poll, the log should not repeat it.

The operator view and the experimenter console poll ``/api/control/health`` once a second
per open tab, which drowned everything else in the access log (a line a second per tab
for a two-hour study). Successful polls are dropped; a poll that fails (4xx/5xx) is
still logged, as is every other request.
"""

from __future__ import annotations

import copy
import logging
import re
from typing import Any

#: Paths the pages poll on a timer (GET only).
POLLED_PATHS = frozenset({"/api/control/health"})


#: Participant link paths: the token in them is the credential (the database keeps only
#: its hash), so the access log must not keep it either.
_TOKEN_PATH = re.compile(r"^(/(?:api/)?tlx/)[^/?#]+")
REDACTED = "<redacted>"


def redact_path(full_path: str) -> str:
    """``/tlx/<token>?x`` -> ``/tlx/<redacted>?x``; any other path unchanged."""
    return _TOKEN_PATH.sub(lambda m: m.group(1) + REDACTED, full_path)


class TokenRedactingFilter(logging.Filter):
    """Replace participant link tokens in access-log records (``/tlx/<token>``)."""

    def filter(self, record: logging.LogRecord) -> bool:
        args = record.args
        if isinstance(args, tuple) and len(args) == 5 and isinstance(args[2], str):
            redacted = redact_path(args[2])
            if redacted != args[2]:
                record.args = (args[0], args[1], redacted, args[3], args[4])
        return True


class PollingRequestFilter(logging.Filter):
    """Drop access-log records of successful GETs of :data:`POLLED_PATHS`."""

    def filter(self, record: logging.LogRecord) -> bool:
        args = record.args
        # uvicorn's access record: (client_addr, method, full_path, http_version, status).
        if not isinstance(args, tuple) or len(args) != 5:
            return True
        _, method, full_path, _, status = args
        path = str(full_path).split("?", 1)[0]
        try:
            ok = int(str(status)) < 400
        except (TypeError, ValueError):
            return True
        return not (method == "GET" and path in POLLED_PATHS and ok)


def uvicorn_log_config() -> dict[str, Any]:
    """uvicorn's own logging config with the polling filter on its access handler."""
    from uvicorn.config import LOGGING_CONFIG

    config = copy.deepcopy(LOGGING_CONFIG)
    filters = config.setdefault("filters", {})
    filters["skip_polling"] = {"()": PollingRequestFilter}
    filters["redact_tokens"] = {"()": TokenRedactingFilter}
    config["handlers"]["access"].setdefault("filters", []).extend(["skip_polling", "redact_tokens"])
    return config
