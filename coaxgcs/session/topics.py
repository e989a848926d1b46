"""The MCAP topics a flight-test session adds to the link's (``replay.schema.TOPICS``).

The topic names and JSON schemas live in :mod:`replay.schema` (``SESSION_REFERENCE``,
``OFFBOARD_CYCLE`` and the field-name tuples), next to the link's, so the writer (this
package) and the reader (:mod:`replay.mcap_log`) share one definition. Step marks and
aborts go to the shared ``/events`` topic with the extra fields of
:data:`replay.schema.STEP_EVENT_PROPERTIES` (see :func:`coaxgcs.session.run_log.mark_record`).
"""

from __future__ import annotations

from replay.schema import OFFBOARD_CYCLE, SESSION_TOPICS
from replay.schema import SESSION_REFERENCE as REFERENCE

__all__ = ["OFFBOARD_CYCLE", "REFERENCE", "SESSION_TOPICS"]
