"""The Concord MAVLink dialect: common.xml plus the consensus messages (ids 44000–44099).

``concord.xml`` is the definition; ``concord.py`` is generated from it by
``python -m mission.dialect.generate`` and committed.
"""


def frame_payload(msg: object) -> bytes | None:
    """A message's payload as it came in its frame (MAVLink 2 may have cut its trailing
    zeros), or None for a message not decoded from a frame."""
    buf = getattr(msg, "_msgbuf", None)
    if buf is None or len(buf) <= 3:
        return None
    header = 10 if buf[0] == 0xFD else 6
    return bytes(buf[header : header + buf[1]])
