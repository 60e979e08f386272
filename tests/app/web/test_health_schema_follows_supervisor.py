"""The API's ``Health`` model and the supervisor's ``RigHealth`` describe one value: the
route sends the supervisor's dict plus the telemetry hub's two counters. A field added
to one and not the other fails here, not as a 500 (pydantic refusing an unknown key) or
a field the API silently drops."""

from __future__ import annotations

from typing import get_type_hints

from gelloforce.app.web.schemas.control import Health
from gelloforce.app.web.supervisor import RigHealth

#: What the route adds (app/web/routes/api/control.py ``health_of``).
ROUTE_FIELDS = {"telemetry_clients": int, "telemetry_received": int}


def test_health_is_the_supervisors_value_plus_the_route_counters() -> None:
    supervisor = get_type_hints(RigHealth)
    api = {name: field.annotation for name, field in Health.model_fields.items()}
    assert api == {**supervisor, **ROUTE_FIELDS}
