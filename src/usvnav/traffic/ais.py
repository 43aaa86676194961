"""Targets from raw AIS: ``!AIVDM`` / ``!AIVDO`` NMEA sentences with a time per line, decoded with pyais.

A line is a sentence with its time, in one of three forms:

* an NMEA 4.0 tag block with a UNIX time: ``\\c:1766400000*5A\\!AIVDM,1,1,,A,...``;
* a leading time and a space or comma: seconds (``12.5 !AIVDM,...``) or ISO 8601 (``2026-12-22T10:00:00Z !AIVDM,...``).

Times count from the earliest line (t_s = 0 there). Position reports of types 1, 2, 3 (class A) and 18 (class B)
give a target's rows (latitude, longitude, course and speed over ground); type 5 (static and voyage data, two
sentences) names it (the vessel's name, else its MMSI). Other types are skipped. A line that cannot be read, a
checksum that fails, a multi-sentence message missing a part, or a position report without a position is an
:class:`AISError` of one line naming the line.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from datetime import datetime
from typing import Any

POSITION_TYPES = (1, 2, 3, 18)
"""The position reports read: class A (1, 2, 3) and class B (18)."""
STATIC_TYPE = 5
NOT_AVAILABLE = {"lat": 91.0, "lon": 181.0, "course": 360.0, "speed": 102.3}
"""The values AIS sends for "not available"."""
_TAG = re.compile(r"^\\(?P<tags>[^\\]*)\\(?P<nmea>!.*)$")
_TIMED = re.compile(r"^(?P<time>[^\s,!\\]+)[\s,]+(?P<nmea>!.*)$")


class AISError(ValueError):
    """An AIS file that cannot be read: one line naming the file, the line and the problem."""


@dataclass(frozen=True)
class AISReport:
    """One position report: the target's MMSI, the time (s, absolute as given), WGS84 position, course (true deg)
    and speed (knots) over the ground."""

    mmsi: int
    t_s: float
    lat: float
    lon: float
    cog_deg: float
    sog_kn: float


def _line_time(text: str, where: str) -> tuple[float, str]:
    """(the line's time in s, its sentence)."""
    tagged = _TAG.match(text)
    if tagged:
        for tag in tagged["tags"].split("*")[0].split(","):
            if tag.startswith("c:"):
                try:
                    return float(tag[2:]), tagged["nmea"]
                except ValueError:
                    break
        raise AISError(f"{where}: the tag block has no time (c:UNIX seconds)")
    timed = _TIMED.match(text)
    if not timed:
        raise AISError(f"{where}: no time before the sentence (seconds, ISO 8601 or a tag block \\c:...\\)")
    stamp = timed["time"]
    try:
        return float(stamp), timed["nmea"]
    except ValueError:
        pass
    try:
        return datetime.fromisoformat(stamp.replace("Z", "+00:00")).timestamp(), timed["nmea"]
    except ValueError:
        raise AISError(f"{where}: the time {stamp!r} is neither seconds nor ISO 8601") from None


def _fragments(sentence: str, where: str) -> tuple[int, int, str]:
    """(fragment count, fragment number, sequential message id) of an AIVDM/AIVDO sentence."""
    fields = sentence.split(",")
    if len(fields) < 7 or fields[0][-5:] not in ("AIVDM", "AIVDO"):
        raise AISError(f"{where}: not an !AIVDM/!AIVDO sentence")
    try:
        return int(fields[1]), int(fields[2]), fields[3]
    except ValueError:
        raise AISError(f"{where}: the fragment count and number must be integers") from None


_REASONS = {
    "InvalidNMEAChecksum": "its checksum is wrong",
    "InvalidNMEAMessageException": "not a valid NMEA sentence",
    "MissingMultipartMessageException": "a part of it is missing",
    "UnknownMessageException": "an unknown message type",
    "UnknownPartNoException": "a fragment number out of order",
    "NonPrintableCharacterException": "a character that is not printable",
    "MissingPayloadException": "no payload",
    "TooManyMessagesException": "too many fragments",
}
"""pyais' exceptions as the one-line reason a user reads."""


def _decode(parts: list[str], where: str) -> Any:
    from pyais import decode
    from pyais.exceptions import AISBaseException

    try:
        return decode(*parts, error_if_checksum_invalid=True)
    except AISBaseException as error:
        reason = _REASONS.get(type(error).__name__, type(error).__name__)
        raise AISError(f"{where}: the sentence does not decode ({reason})") from None
    except (ValueError, IndexError, KeyError):
        raise AISError(f"{where}: the sentence does not decode") from None


def _report(msg: Any, t: float, where: str) -> AISReport:
    lat, lon = float(msg.lat), float(msg.lon)
    cog, sog = float(msg.course), float(msg.speed)
    if lat == NOT_AVAILABLE["lat"] or lon == NOT_AVAILABLE["lon"] or not (abs(lat) <= 90 and abs(lon) <= 180):
        raise AISError(f"{where}: the position report of MMSI {msg.mmsi} has no position")
    if sog >= NOT_AVAILABLE["speed"]:
        raise AISError(f"{where}: the position report of MMSI {msg.mmsi} has no speed over ground")
    if cog >= NOT_AVAILABLE["course"]:
        if sog > 0:
            raise AISError(f"{where}: MMSI {msg.mmsi} makes {sog:g} kn with no course over ground")
        cog = 0.0  # stopped: the course does not matter
    return AISReport(int(msg.mmsi), t, lat, lon, cog, sog)


def read_ais(text: str, source: str = "AIS file") -> tuple[list[AISReport], dict[int, str]]:
    """The position reports of an AIS NMEA text in time order (times from the earliest line) and the names its
    static messages give (MMSI -> name)."""
    reports: list[AISReport] = []
    names: dict[int, str] = {}
    pending: dict[tuple[str, int], list[str]] = {}
    times: list[float] = []
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line:
            continue
        where = f"{source} line {number}"
        t, sentence = _line_time(line, where)
        if not math.isfinite(t):
            raise AISError(f"{where}: the time is not a finite number")
        times.append(t)
        count, part, seq = _fragments(sentence, where)
        key = (seq, count)
        if count > 1:
            pending.setdefault(key, []).append(sentence)
            if part < count:
                continue
            parts = pending.pop(key)
            if len(parts) != count:
                raise AISError(f"{where}: a {count}-sentence message arrived with {len(parts)} of its parts")
        else:
            parts = [sentence]
        msg = _decode(parts, where)
        kind = int(msg.msg_type)
        if kind in POSITION_TYPES:
            reports.append(_report(msg, t, where))
        elif kind == STATIC_TYPE:
            name = str(msg.shipname or "").strip().strip("@").strip()
            names[int(msg.mmsi)] = name or str(msg.mmsi)
    if pending:
        raise AISError(f"{source}: a multi-sentence message ends before its last part")
    if not reports:
        raise AISError(f"{source} holds no position report (AIS types {', '.join(map(str, POSITION_TYPES))})")
    t0 = min(times)
    ordered = sorted(reports, key=lambda r: r.t_s)
    return [AISReport(r.mmsi, r.t_s - t0, r.lat, r.lon, r.cog_deg, r.sog_kn) for r in ordered], names
