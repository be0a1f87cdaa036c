"""Read ROS 1 bags and ROS 2 bags (sqlite3 or MCAP storage) with rosbags: what is in a bag,
and its messages topic by topic, in bag order, timed by their header stamps.

A bag is a ROS 1 ``.bag`` file, a ROS 2 bag folder (``metadata.yaml`` beside ``.db3`` or
``.mcap`` files) or a single ``.mcap`` / ``.db3`` file.

* :func:`bag_info` -- per topic: type, count, mean rate, first / last header stamp, frame
  and the roles the type can fill; :meth:`BagInfo.format` is ``linegraph bag-info``'s text.
* :func:`read_messages` / :func:`read_topic` -- the deserialized messages of some topics.
* :func:`read_samples` -- the same as typed samples of :mod:`linegraph.sources.bags.messages`, by role.

Bag order is the order of the record (receive) times, as rosbags merges them. The time of
a message is its header stamp (``stamp="receive"`` takes the record time instead, for a
driver that leaves stamps unset); on each topic those times must be non-zero and must not go
back. Every problem is a one-line :class:`~linegraph.sources.bags.errors.BagError` that starts with
the bag's path.
"""

from __future__ import annotations

import warnings

from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Iterator, Mapping, Optional

import numpy as np

from linegraph.sources.bags._rosbags import any_reader
from linegraph.sources.bags.errors import BagError
from linegraph.sources.bags.images import DTYPE_NAMES, SonarImageGeometry
from linegraph.sources.bags.messages import (COMPRESSED_IMAGE, IMAGE, ROLE_TYPES, SONAR_IMAGE_TYPES, Converter, Sample,
                                     SonarImageConverter, ros_type, stamp_seconds)
from linegraph.errors import ConfigError, DataError
from linegraph.limits import MAX_CLOCK_SKEW

#: ``stamp`` values: the header stamp, or the bag's record time.
STAMP_SOURCES = ("header", "receive")

#: file name ending -> storage kind, as rosbags decides it; and the first bytes of each kind,
#: to name a misnamed file.
_KINDS = {".bag": "ROS 1", ".mcap": "ROS 2 MCAP", ".db3": "ROS 2 sqlite3"}
_MAGIC = {b"#ROSBAG": "ROS 1", b"\x89MCAP": "ROS 2 MCAP", b"SQLite format 3": "ROS 2 sqlite3"}
_NAMES = {"ROS 1": "a ROS 1 bag (name it *.bag)", "ROS 2 MCAP": "an MCAP file (name it *.mcap)",
          "ROS 2 sqlite3": "an SQLite file (name it *.db3)"}


def storage_kind(path: Path) -> str:
    """``"ROS 1"``, ``"ROS 2 sqlite3"`` or ``"ROS 2 MCAP"`` for a path rosbags can open, else a :class:`BagError`.

    The kind comes from the name (rosbags opens by name); a file whose first bytes are those
    of another kind, or of none with an unknown name, is refused here with what it looks like.
    """
    if not path.exists():
        raise BagError(f"{path}: no such file or folder")
    if path.is_dir():
        if not (path / "metadata.yaml").is_file():
            raise BagError(f"{path}: a folder without metadata.yaml, so not a ROS 2 bag")
        suffixes = {p.suffix for p in path.iterdir()}
        return "ROS 2 MCAP" if ".mcap" in suffixes else "ROS 2 sqlite3"
    try:
        with open(path, "rb") as f:
            head = f.read(16)
    except OSError as err:
        raise BagError(f"{path}: cannot read: {err.strerror or err}") from None
    kind = _KINDS.get(path.suffix)
    seen = next((k for magic, k in _MAGIC.items() if head.startswith(magic)), None)
    if kind is not None and seen in (None, kind):
        return kind
    looks = f"; it looks like {_NAMES[seen]}" if seen else ""
    raise BagError(f"{path}: not a ROS bag by its name{looks} "
                   "(linegraph reads a ROS 1 .bag, a ROS 2 bag folder, or a .mcap / .db3 file)")


def _unreadable(path: Path, err: Exception) -> BagError:
    detail = " ".join(str(err).split()) or type(err).__name__
    return BagError(f"{path}: cannot read the bag (truncated or corrupt?): {detail[:300]}")


@contextmanager
def open_bag(path) -> Iterator:
    """An open rosbags ``AnyReader`` of the bag at ``path``; a file rosbags cannot open is a :class:`BagError`.

    rosbags reports a damaged file in many ways (its own reader errors, ``struct.error``,
    ``MemoryError`` from a garbled length field, lz4 / sqlite errors), so every exception from
    opening is caught here and named as an unreadable bag.
    """
    path = Path(path)
    storage_kind(path)
    try:
        reader = any_reader(path)
        reader.open()
    except Exception as err:  # noqa: BLE001 -- see the docstring: all of them mean "unreadable"
        raise _unreadable(path, err) from None
    try:
        yield reader
    finally:
        reader.close()


def _raw(reader, path: Path, connections) -> Iterator[tuple]:
    """``(connection, record time ns, raw bytes)`` in bag order; a read failure is a :class:`BagError`."""
    it = reader.messages(connections=connections)
    while True:
        try:
            item = next(it)
        except StopIteration:
            return
        except Exception as err:  # noqa: BLE001 -- a damaged chunk fails as variously as a damaged index
            raise _unreadable(path, err) from None
        yield item


def _deserialize(reader, path: Path, conn, raw: bytes, index: int):
    try:
        return reader.deserialize(raw, conn.msgtype)
    except Exception as err:  # noqa: BLE001 -- bytes that do not decode as their type: a damaged message
        raise BagError(f"{path}: {conn.topic} message {index} ({conn.msgtype}) does not decode: "
                       f"{' '.join(str(err).split())[:200]}") from None


def _topic_types(reader) -> dict[str, str]:
    """Topic -> message type (several types on one topic are joined with ``|``)."""
    types: dict[str, set] = {}
    for c in reader.connections:
        types.setdefault(c.topic, set()).add(ros_type(c.msgtype))
    return {t: "|".join(sorted(v)) for t, v in sorted(types.items())}


def _listing(types: Mapping[str, str]) -> str:
    return ", ".join(f"{t} ({m})" for t, m in types.items()) if types else "no topics"


def _check_request(path: Path, types: Mapping[str, str], topics: Iterable[str], roles: Mapping[str, str]) -> None:
    """Every topic in the bag, and every role's topic of a type that role takes."""
    for topic in topics:
        if topic not in types:
            raise BagError(f"{path}: no topic {topic!r}; the bag has {_listing(types)}")
    for role, topic in roles.items():
        if role not in ROLE_TYPES:
            raise BagError(f"{path}: unknown role {role!r} for topic {topic}; roles are {', '.join(ROLE_TYPES)}")
        if types[topic] not in ROLE_TYPES[role]:
            raise BagError(f"{path}: topic {topic} is {types[topic]}, which linegraph does not read as {role}; "
                           f"{role} takes {', '.join(ROLE_TYPES[role])}")


def _check_counts(path: Path, connections, seen: Mapping[str, int]) -> None:
    """Every message the bag's index lists was read: a damaged MCAP chunk can end a topic
    early without an error from rosbags."""
    listed: dict[str, int] = {}
    for c in connections:
        listed[c.topic] = listed.get(c.topic, 0) + max(int(c.msgcount), 0)
    for topic, n in listed.items():
        if seen.get(topic, 0) < n:
            raise BagError(f"{path}: {topic}: the bag lists {n} messages but only {seen.get(topic, 0)} "
                           "could be read (truncated or corrupt?)")


def _message_time(path: Path, topic: str, k: int, msg, record_ns: int, stamp: str) -> float:
    """The header stamp of message ``k`` (or its record time), s; a zero or missing stamp is a :class:`BagError`."""
    if stamp == "receive":
        return record_ns // 1_000_000_000 + (record_ns % 1_000_000_000) / 1e9
    header = getattr(msg, "header", None)
    if header is None:
        raise BagError(f"{path}: {topic} messages have no header, so no stamp to time them by")
    t = stamp_seconds(header.stamp)
    if t == 0:
        raise BagError(f"{path}: {topic} message {k} has a zero header stamp (its driver left header.stamp unset)")
    return t


class _ClockCheck:
    """Refuses a topic whose header clock disagrees with the others'. Each topic's first header
    stamp is compared with the bag's record time of that message; the offsets (driver latency,
    or a recorder on another clock) must agree across topics within ``limits.MAX_CLOCK_SKEW``,
    else one sensor's stamps are on another clock and would be fused at the wrong times."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.reference: Optional[tuple[str, float]] = None

    def check(self, topic: str, t: float, record: float) -> None:
        offset = t - record
        if self.reference is None:
            self.reference = (topic, offset)
            return
        ref, ref_offset = self.reference
        if abs(offset - ref_offset) > MAX_CLOCK_SKEW:
            raise BagError(f"{self.path}: {topic}'s header stamps are {offset - ref_offset:+.1f} s off those of {ref} "
                           f"(each against the bag's record times; more than limits.MAX_CLOCK_SKEW = "
                           f"{MAX_CLOCK_SKEW:g} s): a sensor on another clock; fix its clock, or time every message "
                           "by its record time (stamp = \"receive\")")


def _messages(path, topics: Iterable[str], roles: Optional[Mapping[str, str]],
              stamp: str) -> Iterator[tuple[str, str, int, float, object]]:
    """``(topic, msgtype, index on its topic, time s, message)`` in bag order, checked (see :func:`read_messages`)."""
    path, roles = Path(path), dict(roles or {})
    wanted = list(dict.fromkeys([*topics, *roles.values()]))
    if stamp not in STAMP_SOURCES:
        raise BagError(f"{path}: unknown stamp source {stamp!r}; use one of {', '.join(STAMP_SOURCES)}")
    with open_bag(path) as reader:
        types = _topic_types(reader)
        _check_request(path, types, wanted, roles)
        conns = [c for c in reader.connections if c.topic in wanted]
        last: dict[str, float] = {}
        seen = dict.fromkeys(wanted, 0)
        clocks = _ClockCheck(path)
        for conn, record_ns, raw in _raw(reader, path, conns):
            topic, k = conn.topic, seen[conn.topic]
            seen[topic] = k + 1
            msg = _deserialize(reader, path, conn, raw, k)
            t = _message_time(path, topic, k, msg, record_ns, stamp)
            if stamp == "header" and k == 0:
                clocks.check(topic, t, record_ns * 1e-9)
            if topic in last and t < last[topic]:
                raise BagError(f"{path}: {topic} stamps go back: message {k} at {t:.9f} s comes after "
                               f"message {k - 1} at {last[topic]:.9f} s")
            last[topic] = t
            yield topic, ros_type(conn.msgtype), k, t, msg
        _check_counts(path, conns, seen)


def read_messages(path, topics: Iterable[str], *, roles: Optional[Mapping[str, str]] = None,
                  stamp: str = "header") -> Iterator[tuple[str, float, object]]:
    """``(topic, t, message)`` for the messages of ``topics`` (and of ``roles``' topics) in bag order.

    Args:
        path: the bag (see the module docstring).
        topics: topic names; each must be in the bag, else a :class:`BagError` listing the
            topics it has, with their types.
        roles: role -> topic (roles of :data:`~linegraph.sources.bags.messages.ROLE_TYPES`); each
            topic's type must be one the role takes, else a :class:`BagError` naming both.
        stamp: ``"header"`` (the header stamp; zero is an error) or ``"receive"`` (record time).

    Yields:
        The topic, the time ``t`` (s; non-decreasing on each topic, else a :class:`BagError`
        naming the topic, the message index and both stamps) and the deserialized message.
    """
    for topic, _, _, t, msg in _messages(path, topics, roles, stamp):
        yield topic, t, msg


def read_topic(path, topic: str, *, role: Optional[str] = None, stamp: str = "header") -> Iterator[tuple[float, object]]:
    """``(t, message)`` of one topic in bag order; ``role`` checks its type (see :func:`read_messages`)."""
    for _, t, msg in read_messages(path, [topic], roles={role: topic} if role else None, stamp=stamp):
        yield t, msg


def read_samples(path, roles: Mapping[str, str], *, joint: Optional[str] = None,
                 origin: Optional[tuple[float, float]] = None, stamp: str = "header",
                 image: Optional[SonarImageGeometry] = None) -> Iterator[tuple[str, Sample]]:
    """``(role, sample)`` for the topics of ``roles`` (role -> topic), in bag order.

    Each message becomes the typed sample of its role and type
    (:class:`~linegraph.sources.bags.messages.Converter`); one topic may serve two roles (an
    ``Odometry`` as velocity and as ground truth). ``joint`` picks the pan joint, ``origin``
    (lat, lon deg) the local plane of ``NavSatFix`` truth (default: its first fix), ``image``
    the geometry of a sonar image topic (the vehicle config's ``[sonar.image]``). A message
    that does not convert is a :class:`BagError` naming topic, index and time.
    """
    by_topic: dict[str, list[str]] = {}
    for role, topic in roles.items():
        by_topic.setdefault(topic, []).append(role)
    converters: dict[str, Converter] = {}
    for topic, msgtype, k, t, msg in _messages(path, by_topic, roles, stamp):
        for role in by_topic[topic]:
            if role not in converters:
                try:
                    converters[role] = Converter(role, msgtype, joint=joint, origin=origin, image=image)
                except ConfigError as err:  # an Image sonar without the geometry it does not carry
                    raise ConfigError(f"{Path(path)}: {topic}: {err}") from None
            try:
                sample = converters[role](t, msg)
            except DataError as err:
                raise BagError(f"{Path(path)}: {topic} message {k} at {t:.9f} s: {err}") from None
            if sample is not None:
                yield role, sample
    for role, conv in converters.items():
        if conv.no_fix:
            warnings.warn(f"{Path(path)}: {roles[role]}: {conv.no_fix} NavSatFix messages without a fix "
                          "(status NO_FIX or a NaN coordinate) dropped from the truth", stacklevel=2)


@dataclass(frozen=True)
class TopicSummary:
    """One topic of a bag.

    Attributes:
        name, msgtype: the topic and its message type (several types joined by ``|``).
        count: messages.
        first, last: header stamps of the first and last message in bag order, s, or None
            when the type has no header (or a message does not decode).
        first_record, last_record: the bag's record times of those messages, s.
        frame_id: the first message's ``header.frame_id`` ("" when none).
        image: for a sonar image topic, what its first message holds (beams, field of view
            and which way it runs, bins, range span, sample type); "" for other topics.
    """

    name: str
    msgtype: str
    count: int
    first: Optional[float]
    last: Optional[float]
    first_record: float
    last_record: float
    frame_id: str = ""
    image: str = ""

    @property
    def rate_hz(self) -> Optional[float]:
        """Mean rate ``(count - 1) / (last - first)`` over header stamps (record times when none), or None."""
        stamped = bool(self.first and self.last)  # neither None nor an unset 0
        a, b = (self.first, self.last) if stamped else (self.first_record, self.last_record)
        return (self.count - 1) / (b - a) if self.count > 1 and b > a else None

    @property
    def roles(self) -> tuple[str, ...]:
        """The roles whose message types include this topic's."""
        return tuple(r for r, types in ROLE_TYPES.items() if self.msgtype in types)


@dataclass(frozen=True)
class BagInfo:
    """What :func:`bag_info` found: the bag's path, storage kind, topics (by name) and record-time span, s."""

    path: str
    storage: str
    topics: tuple[TopicSummary, ...]
    start: Optional[float]
    end: Optional[float]

    @property
    def duration(self) -> float:
        return 0.0 if self.start is None else self.end - self.start

    @property
    def message_count(self) -> int:
        return sum(t.count for t in self.topics)

    def topic(self, name: str) -> TopicSummary:
        """The summary of topic ``name``; a :class:`BagError` listing the topics when there is none."""
        for t in self.topics:
            if t.name == name:
                return t
        raise BagError(f"{self.path}: no topic {name!r}; the bag has {_listing({t.name: t.msgtype for t in self.topics})}")

    def format(self) -> str:
        """The text of ``linegraph bag-info``: a header line, then one row per topic."""
        span = ("no messages" if self.start is None else
                f"{self.duration:.3f} s, record times {self.start:.3f} .. {self.end:.3f} s")
        lines = [f"{self.path} ({self.storage}): {len(self.topics)} topics, {self.message_count} messages, {span}"]
        rows = [("topic", "type", "count", "rate Hz", "first stamp s", "last stamp s", "frame", "can be")]
        for t in self.topics:
            rate = t.rate_hz
            rows.append((t.name, t.msgtype, str(t.count), "-" if rate is None else f"{rate:.2f}",
                         _stamp_text(t.first), _stamp_text(t.last), t.frame_id or "-", ", ".join(t.roles) or "-"))
        widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
        right = {2, 3, 4, 5}
        for r in rows:
            lines.append("  " + "  ".join(c.rjust(w) if i in right else c.ljust(w)
                                          for i, (c, w) in enumerate(zip(r, widths, strict=True))).rstrip())
        for t in self.topics:
            if t.image:
                rate = "" if t.rate_hz is None else f"; {t.rate_hz:.2f} Hz"
                lines.append(f"  sonar image {t.name}: {t.image}{rate}")
        return "\n".join(lines)


def _stamp_text(t: Optional[float]) -> str:
    if t is None:
        return "-"
    return "0 (unset)" if t == 0 else f"{t:.3f}"


def _header_of(reader, path: Path, conn, raw: bytes, index: int) -> tuple[Optional[float], str]:
    """(stamp s, frame_id) of a raw message, or (None, "") when it has no header."""
    header = getattr(_deserialize(reader, path, conn, raw, index), "header", None)
    if header is None:
        return None, ""
    return stamp_seconds(header.stamp), str(header.frame_id)


def _sample_type(msgtype: str, msg) -> str:
    if msgtype == IMAGE:
        return str(msg.encoding) + (" big-endian" if msg.is_bigendian else "")
    if msgtype == COMPRESSED_IMAGE:
        return f"CompressedImage format {str(msg.format)!r}"
    names = {code: name for name, code in DTYPE_NAMES.items()}
    order = " big-endian" if msg.image.is_bigendian else ""
    return names.get(int(msg.image.dtype), f"dtype {int(msg.image.dtype)}") + order


def image_summary(msgtype: str, msg, geometry: Optional[SonarImageGeometry] = None) -> str:
    """One line on a sonar image message: beams, field of view and which way the columns run,
    bins and their range span, sample type; or why it cannot be read as one."""
    kind = _sample_type(msgtype, msg)
    try:
        intensity, ranges, bearings = SonarImageConverter(msgtype, geometry).arrays(msg)
    except ConfigError:
        return (f"{int(msg.width)} columns x {int(msg.height)} rows, {kind}; its field of view and ranges come "
                "from the vehicle config (sonar.image.fov_deg, sonar.image.range_max)") if msgtype == IMAGE else \
            f"{kind}; its field of view and ranges come from the vehicle config (sonar.image.fov_deg, sonar.image.range_max)"
    except DataError as err:
        return f"{kind}, not readable as a sonar image: {err}"
    bins, beams = intensity.shape
    d = np.diff(ranges)
    spacing = f", every {d[0]:.4g} m" if d.size and np.allclose(d, d[0], rtol=1e-4) else (", unequally spaced" if d.size else "")
    span = f"{bins} bins {ranges[0]:.3f} .. {ranges[-1]:.3f} m{spacing}"
    if beams == 1:
        return f"1 beam (a scanning sonar's ping) at bearing {np.rad2deg(bearings[0]):.1f} deg; {span}; {kind}"
    way = "port to starboard" if bearings[-1] < bearings[0] else "starboard to port"
    fov = np.rad2deg(abs(bearings[-1] - bearings[0]))
    return (f"{beams} beams over {fov:.1f} deg ({np.rad2deg(bearings[0]):+.1f} .. {np.rad2deg(bearings[-1]):+.1f} deg, "
            f"{way}); {span}; {kind}")


def bag_info(path, image: Optional[SonarImageGeometry] = None) -> BagInfo:
    """Summarise the bag at ``path``: every topic's type, count, mean rate, first / last header
    stamp and frame, and the span of record times; for a sonar image topic what its first
    message holds (:func:`image_summary`, ``image`` the vehicle config's ``[sonar.image]``).
    Reads every message's bytes once (so a damaged bag is found here) and decodes only each
    topic's first and last message."""
    path = Path(path)
    kind = storage_kind(path)
    with open_bag(path) as reader:
        types = _topic_types(reader)
        ends: dict[str, list] = {}  # topic -> [count, first (conn, ns, raw), last (conn, ns, raw)]
        for conn, ns, raw in _raw(reader, path, reader.connections):
            e = ends.setdefault(conn.topic, [0, (conn, ns, raw), None])
            e[0] += 1
            e[2] = (conn, ns, raw)
        _check_counts(path, reader.connections, {t: e[0] for t, e in ends.items()})
        summaries = []
        for name, mt in types.items():
            if name not in ends:
                summaries.append(TopicSummary(name, mt, 0, None, None, float("nan"), float("nan")))
                continue
            n, (c0, ns0, raw0), (c1, ns1, raw1) = ends[name]
            first, frame = _header_of(reader, path, c0, raw0, 0)
            last, _ = _header_of(reader, path, c1, raw1, n - 1)
            text = image_summary(mt, _deserialize(reader, path, c0, raw0, 0), image) if mt in SONAR_IMAGE_TYPES else ""
            summaries.append(TopicSummary(name, mt, n, first, last, ns0 / 1e9, ns1 / 1e9, frame, text))
    records = [s.first_record for s in summaries if s.count] + [s.last_record for s in summaries if s.count]
    return BagInfo(str(path), kind, tuple(summaries), min(records) if records else None,
                   max(records) if records else None)
