"""The crash-safe MCAP recorder: a writer thread (:mod:`.writer`), MAVLink-to-topic conversion
(:mod:`.topics`), compact JSON floats per topic (:mod:`.compact`, :mod:`.precision`), and
reading, summarizing and repairing logs (:mod:`.repair`).

Topic names and schemas live in :mod:`replay.schema`, shared with the log loader.
"""

from coaxgcs.recorder.repair import LogSummary, RepairReport, read_messages, repair, summarize
from coaxgcs.recorder.writer import Recorder, RecorderStats

__all__ = [
    "LogSummary",
    "Recorder",
    "RecorderStats",
    "RepairReport",
    "read_messages",
    "repair",
    "summarize",
]
