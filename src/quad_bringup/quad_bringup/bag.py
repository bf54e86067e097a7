"""MCAP recordings of a flight, without ROS: message definitions, writer and reader.

``flight.mcap`` follows the ros2 profile of MCAP, as ``ros2 bag record -s mcap`` writes it,
so Foxglove, PlotJuggler and ``ros2 bag info|play`` open it:

* one channel per topic (fully qualified name), message encoding ``cdr``: the raw bytes
  that crossed DDS, never decoded and re-encoded; channel metadata ``offered_qos_profiles``
  (the publishers' QoS, rosbag2's YAML) and ``topic_type_hash`` when the graph gives one;
* one schema per type (``nav_msgs/msg/Odometry``), encoding ``ros2msg``: the type's .msg
  file followed by every type it depends on, each after a line of 80 ``=`` and a line
  ``MSG: pkg/Type``, depth first, dependencies in sorted order: what rosbag2's
  LocalMessageDefinitionSource builds. The .msg files are looked up under
  ``<prefix>/share/<pkg>/msg/`` for every prefix of AMENT_PREFIX_PATH and the Python
  environment's own prefix (where the ROS wheels install them).

Log time is simulated time, so a lockstep recording plays back at the flight's pace
whatever the machine's load was and two flights of one configuration record the same
times: a message of a topic stamped on the plant's clock (``SIM_TIME_TOPICS``: the lockstep
topics, the paths, the markers) is logged at its own stamp (``header.stamp``; ``clock`` of
/clock); any other message (status, /rosout, /parameter_events, /diagnostics, whose stamps
are wall time or absent) at the latest simulated time recorded before it arrived. Messages
are written in (log time, topic, arrival) order through a reorder window of
``window_ns`` simulated time; publish time equals log time.
"""
from __future__ import annotations

import heapq
import os
import re
import struct
import sys
from dataclasses import dataclass, field
from pathlib import Path

from quad_bringup import flight_table
from quad_bringup.runfolder import WholeWrites
from quad_core.contract import GUARDED, LOCKSTEP, TOPICS

PROFILE = "ros2"
SCHEMA_ENCODING = "ros2msg"
MESSAGE_ENCODING = "cdr"
SEPARATOR = "=" * 80

# Topics whose stamps are on the plant's (simulated) clock, relative to the graph's namespace
# ("clock" too: /clock without a namespace, <ns>/clock in one, see graph.node_args).
SIM_TIME_TOPICS = tuple(t.name for t in TOPICS if t.sim_time)
# What the graph publishes at every step, and the plant's status: the recorder must hold
# these before the first tick (the launcher waits for them). quad_core.contract.Topic.lockstep.
LOCKSTEP_TOPICS = LOCKSTEP
# The lockstep topics and the others the recorder takes only from the graph's own publisher
# and only when valid (ground_truth). quad_core.contract.Topic.guarded.
GUARDED_TOPICS = GUARDED

PRIMITIVES = frozenset(("bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16",
                        "uint16", "int32", "uint32", "int64", "uint64", "string", "wstring"))
# A field line's type ("geometry_msgs/Pose" in "geometry_msgs/Pose[] poses"), as rosbag2 reads it.
_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_TIME_TYPES = ("std_msgs/Header", "builtin_interfaces/Time")


def resolve(topic: str, namespace: str = "") -> str:
    """Fully qualified name of a relative topic in ``namespace`` (absolute names stay)."""
    if topic.startswith("/"):
        return topic
    ns = "/" + namespace.strip("/") if namespace.strip("/") else ""
    return f"{ns}/{topic}"


# -- message definitions ---------------------------------------------------------------
def search_prefixes() -> list:
    """Install prefixes holding ``share/<pkg>/msg``: AMENT_PREFIX_PATH, then the Python
    environment (the ROS 2 wheels install their interfaces under ``sys.prefix/share``)."""
    out = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    for p in (sys.prefix, sys.base_prefix):
        if p not in out:
            out.append(p)
    return out


def split_type(type_name: str) -> tuple:
    """``pkg/msg/Type`` or ``pkg/Type`` -> (pkg, "msg", Type); ValueError otherwise."""
    parts = type_name.split("/")
    if len(parts) == 2:
        parts = [parts[0], "msg", parts[1]]
    if len(parts) != 3 or not all(re.fullmatch(r"[A-Za-z][A-Za-z0-9_]*", p) for p in parts):
        raise ValueError(f"not a ROS 2 type name: {type_name!r}")
    return tuple(parts)


def short_type(type_name: str) -> str:
    """``pkg/msg/Type`` -> ``pkg/Type`` (the form .msg files use for fields)."""
    pkg, _, name = split_type(type_name)
    return f"{pkg}/{name}"


class Definitions:
    """Looks up and caches .msg texts and full ``ros2msg`` definitions."""

    def __init__(self, prefixes=None):
        self.prefixes = list(prefixes) if prefixes is not None else search_prefixes()
        self._text: dict = {}

    def msg_text(self, type_name: str) -> str:
        """Text of the type's .msg file (LookupError naming where it looked)."""
        key = short_type(type_name)
        if key not in self._text:
            pkg, ns, name = split_type(type_name)
            for p in self.prefixes:
                f = Path(p) / "share" / pkg / ns / f"{name}.msg"
                if f.is_file():
                    self._text[key] = f.read_text()
                    break
            else:
                raise LookupError(f"no {pkg}/{ns}/{name}.msg under share/ of "
                                  f"{', '.join(self.prefixes) or 'no prefix'}")
        return self._text[key]

    @staticmethod
    def dependencies(text: str, package: str) -> list:
        """Complex field types of a .msg text as ``pkg/Type``, sorted (rosbag2's order)."""
        deps = set()
        for m in _FIELD_TYPE.finditer(text):
            t = m.group(1)
            if t in PRIMITIVES:
                continue
            deps.add(t if "/" in t else f"{package}/{t}")
        return sorted(deps)

    def full_text(self, type_name: str) -> str:
        """The concatenated ``ros2msg`` definition of ``type_name`` (LookupError if a .msg
        of it or of a dependency is missing)."""
        seen: set = set()

        def append(t: str, depth: int) -> str:
            if depth <= 0:
                raise LookupError(f"definition of {type_name} nests too deep")
            text = self.msg_text(t)
            out = text
            for dep in self.dependencies(text, split_type(t)[0]):
                if dep not in seen:
                    seen.add(dep)
                    out += f"\n{SEPARATOR}\nMSG: {dep}\n" + append(dep, depth - 1)
            return out
        return append(type_name, 50)

    def stamp_offset(self, type_name: str, depth: int = 10):
        """Byte offset (after the 4-byte CDR encapsulation) of the first stamp of a message
        whose first field is, or starts with, a std_msgs/Header or builtin_interfaces/Time;
        ``(offset, needs_nonempty_sequence)``; None when it has none there."""
        if depth <= 0:
            return None
        pkg = split_type(type_name)[0]
        for line in self.msg_text(type_name).splitlines():
            parts = line.split("#", 1)[0].split()
            if len(parts) < 2 or "=" in parts[1] or (len(parts) > 2 and parts[2][0] == "="):
                continue                          # blank, comment or constant
            t = parts[0]
            base, bracket, dims = t.partition("[")
            unbounded = bool(bracket) and (dims == "]" or dims.startswith("<="))
            if base in PRIMITIVES:
                return None
            base = base if "/" in base else f"{pkg}/{base}"
            if base in _TIME_TYPES and not bracket:
                return (0, False)
            inner = self.stamp_offset(base, depth - 1)
            if inner is None:
                return None
            if unbounded:
                if inner[1]:
                    return None                   # a sequence in a sequence: not at a fixed place
                return (4 + inner[0], True)       # uint32 length, then the first element
            return inner
        return None


# -- QoS -------------------------------------------------------------------------------
def qos_yaml(profiles) -> str:
    """rosbag2's ``offered_qos_profiles`` YAML (metadata version 9: policies as strings)
    of a list of dicts with keys history, depth, reliability, durability, liveliness
    (strings such as "keep_last", "reliable", "transient_local", "automatic"), deadline,
    lifespan, liveliness_lease_duration (int ns) and avoid_ros_namespace_conventions."""
    def dur(ns):
        ns = int(ns)
        return f"\n    sec: {ns // 1_000_000_000}\n    nsec: {ns % 1_000_000_000}"
    out = []
    for p in profiles:
        out.append(
            f"- history: {p['history']}\n  depth: {int(p['depth'])}\n"
            f"  reliability: {p['reliability']}\n  durability: {p['durability']}\n"
            f"  deadline:{dur(p['deadline'])}\n  lifespan:{dur(p['lifespan'])}\n"
            f"  liveliness: {p['liveliness']}\n"
            f"  liveliness_lease_duration:{dur(p['liveliness_lease_duration'])}\n"
            f"  avoid_ros_namespace_conventions: "
            f"{'true' if p.get('avoid_ros_namespace_conventions') else 'false'}")
    return "\n".join(out)


# -- writing ---------------------------------------------------------------------------
def read_stamp(data: bytes, offset) -> int | None:
    """Stamp (ns) at ``offset`` (from :meth:`Definitions.stamp_offset`) of a CDR message."""
    if offset is None or len(data) < 4:
        return None
    off, needs_element = offset
    little = data[1] & 1        # encapsulation kind: CDR_LE = 1, CDR_BE = 0 (and PL_CDR*)
    fmt = "<" if little else ">"
    if needs_element and (len(data) < 8 or struct.unpack_from(fmt + "I", data, 4)[0] == 0):
        return None
    if len(data) < 4 + off + 8:
        return None
    sec, nsec = struct.unpack_from(fmt + "iI", data, 4 + off)
    return sec * 1_000_000_000 + nsec


@dataclass
class Channel:
    id: int
    topic: str
    type_name: str
    stamp_offset: object = None       # log time from the message's stamp when not None
    count: int = 0
    last_ns: int = -1
    stamps: int = 0                   # distinct stamps, each later than the one before
    qos: str = ""
    meta: dict = field(default_factory=dict)


class BagWriter:
    """Writes raw CDR messages into an MCAP file with the ros2 profile.

    ``add_topic`` registers a topic (schema from the installed .msg files), ``write`` files
    one message; both are called from one thread at a time. ``close`` writes the summary.
    """

    def __init__(self, path, namespace: str = "", window_ns: int = 1_000_000_000,
                 definitions: Definitions | None = None, compression: str = "zstd",
                 chunk_size: int = 1 << 20):
        from mcap.writer import CompressionType, Writer
        self.path = Path(path)
        self.defs = definitions or Definitions()
        self.sim_topics = {resolve(t, namespace) for t in SIM_TIME_TOPICS}
        self.window_ns = window_ns
        self._file = RecordStream(self.path)
        comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                "none": CompressionType.NONE}[compression]
        self._w = Writer(self._file, chunk_size=chunk_size, compression=comp)
        try:
            import mcap
            lib = f"quad_sim mcap/{mcap.__version__}"
        except AttributeError:
            lib = "quad_sim mcap"
        self._w.start(profile=PROFILE, library=lib)
        self.schemas: dict = {}
        self.channels: dict = {}
        self.problems: list = []
        self.latest_ns = 0          # latest simulated time seen (log time of unstamped topics)
        self.high_ns = 0            # highest log time filed
        self.flushed_ns = -1        # log time of the last message written out
        self.late = 0               # messages that came after the window had closed on them
        self._heap: list = []
        self._seq = 0
        self.closed = False
        self.failed: OSError | None = None    # the disk error that ended the recording

    def _fail(self, e: OSError) -> None:
        """The disk refused a write: stop recording and leave the file as it is, ending
        after its last complete record (RecordStream), unfinished but recoverable."""
        if self.failed is None:
            self.failed = e
        self.closed = True
        self._heap.clear()
        self._file.close()

    def add_topic(self, topic: str, type_name: str, qos: str = "", type_hash: str = "") -> str:
        """Register ``topic``; returns "" or, when its definition cannot be found, the reason
        (the topic is then recorded with an empty definition, as rosbag2 does)."""
        if self.closed:
            return ""
        try:
            return self._add_topic(topic, type_name, qos, type_hash)
        except OSError as e:
            self._fail(e)
            return ""

    def _add_topic(self, topic: str, type_name: str, qos: str, type_hash: str) -> str:
        why = ""
        if type_name not in self.schemas:
            try:
                text, encoding = self.defs.full_text(type_name), SCHEMA_ENCODING
            except (LookupError, ValueError, OSError) as e:
                text, encoding, why = "", "", f"{topic}: {e}"
                self.problems.append(why)
            self.schemas[type_name] = self._w.register_schema(type_name, encoding,
                                                              text.encode())
        meta = {"offered_qos_profiles": qos}
        if type_hash:
            meta["topic_type_hash"] = type_hash
        cid = self._w.register_channel(topic=topic, message_encoding=MESSAGE_ENCODING,
                                       schema_id=self.schemas[type_name], metadata=meta)
        off = None
        if topic in self.sim_topics:
            try:
                off = self.defs.stamp_offset(type_name)
            except (LookupError, ValueError, OSError):
                off = None
        self.channels[topic] = Channel(cid, topic, type_name, off, qos=qos, meta=meta)
        return why

    def log_time(self, ch: Channel, data: bytes) -> int:
        if ch.stamp_offset is not None:
            ns = read_stamp(data, ch.stamp_offset)
            if ns is not None and ns >= 0:
                self.latest_ns = max(self.latest_ns, ns)
                return ns
        return self.latest_ns

    def write(self, topic: str, data: bytes) -> int:
        """File one message of a registered topic; returns its log time (ns). A disk error
        ends the recording (``failed``) instead of raising."""
        if self.closed:
            return -1
        try:
            return self._write(topic, data)
        except OSError as e:
            self._fail(e)
            return -1

    def _write(self, topic: str, data: bytes) -> int:
        ch = self.channels[topic]
        t = self.log_time(ch, data)
        ch.count += 1
        if t > ch.last_ns:
            ch.stamps += 1
            ch.last_ns = t
        self._seq += 1
        if t < self.flushed_ns:
            self.late += 1
            self._add(t, ch, data)
            return t
        heapq.heappush(self._heap, (t, topic, self._seq, ch.count, bytes(data)))
        self.high_ns = max(self.high_ns, t)
        self._flush(self.high_ns - self.window_ns)
        return t

    def _add(self, t: int, ch: Channel, data: bytes, seq: int | None = None) -> None:
        self._w.add_message(channel_id=ch.id, log_time=t, publish_time=t,
                            sequence=(seq if seq is not None else ch.count) & 0xFFFFFFFF,
                            data=data)

    def _flush(self, until_ns: int) -> None:
        h = self._heap
        while h and h[0][0] <= until_ns:
            t, topic, _, seq, data = heapq.heappop(h)
            self._add(t, self.channels[topic], data, seq)
            self.flushed_ns = t

    def has(self, topic: str, ns: int) -> bool:
        ch = self.channels.get(topic)
        return ch is not None and ch.last_ns >= ns

    def flush(self) -> None:
        """Hand what is buffered to the operating system (the chunk being filled and the
        reorder window stay behind until they are complete)."""
        if not self.closed:
            try:
                self._file.flush()
            except OSError as e:
                self._fail(e)

    def counts(self) -> dict:
        return {t: c.count for t, c in self.channels.items()}

    def close(self) -> dict:
        """Write out the reorder window and the summary; returns what was recorded. After
        a disk error (``failed``, also one here) the file is left unfinished: it holds
        the chunks written before the error (``mcap_kept_until_s``, log time of the last
        one), which ``quad_bringup.recover`` makes readable."""
        if not self.closed:
            try:
                self._flush(float("inf"))
                self._w.finish()
                self._file.close()
                self.closed = True
            except OSError as e:
                self._fail(e)
        info = {"mcap": str(self.path), "mcap_bytes": self._file.size,
                "mcap_messages": sum(c.count for c in self.channels.values()),
                "mcap_topics": len(self.channels), "mcap_late_messages": self.late,
                "mcap_problems": list(self.problems), "mcap_finished": self.failed is None}
        if self.failed is not None:
            info["mcap_chunks_kept"] = self._file.chunks
            info["mcap_kept_until_s"] = (self._file.chunk_end_ns * 1e-9
                                         if self._file.chunks else None)
        return info


class RecordStream(WholeWrites):
    """The file under an MCAP writer: the writer hands over whole records (a chunk, its
    message indexes, a channel), and :class:`~quad_bringup.runfolder.WholeWrites` lands
    each whole or cuts it back, so the file always ends after a complete record. Notes the
    log time of the last chunk written."""

    CHUNK_OPCODE = 0x06

    def __init__(self, path):
        super().__init__(path)
        self.chunks = 0
        self.chunk_end_ns = -1

    def write(self, data) -> int:
        n = super().write(data)
        if len(data) >= 25 and data[0] == self.CHUNK_OPCODE:
            # Chunk record: opcode, u64 length, u64 message_start_time, u64 message_end_time.
            self.chunks += 1
            self.chunk_end_ns = struct.unpack_from("<Q", data, 17)[0]
        return n


# -- reading ---------------------------------------------------------------------------
MAGIC = b"\x89MCAP0\r\n"
# The metadata record a recording rebuilt from a cut one carries (quad_bringup.recover):
# {"stopped_at": why the original ends early}. Its last steps may lack topics written
# after the cut, so readers treat it as cut.
RECOVERED_METADATA = "quad_recovered"


class NotARecording(ValueError):
    """A file that is not an MCAP recording, not even a cut one."""


def recording_state(path) -> str | None:
    """None when ``path`` is an MCAP recording the mcap library reads as it is (summary and
    footer complete); otherwise why not, for a recording that was cut (a killed writer, a
    full disk): ``CutRecording`` reads what it holds. NotARecording for anything else: a
    folder, an empty file, a file that does not start as MCAP does; OSError when it cannot
    be read."""
    from mcap.reader import make_reader
    from quad_bringup.metrics import regular_file
    path = Path(path)
    try:
        regular_file(path, "an MCAP recording")
    except ValueError as e:
        raise NotARecording(str(e)) from None
    with open(path, "rb") as f:
        head = f.read(len(MAGIC))
        if not head:
            raise NotARecording(f"{path} is empty, not an MCAP recording")
        if not MAGIC.startswith(head):
            raise NotARecording(f"{path} is not an MCAP recording (it does not start with "
                                f"the MCAP magic)")
        if len(head) < len(MAGIC):
            return "cut inside the magic"
        f.seek(0)
        try:
            if make_reader(f).get_summary() is not None:
                return None
        except Exception:           # noqa: BLE001 (whatever a cut file makes the library raise)
            pass
        return "its summary section or footer is missing or cut"


def _why(e: BaseException) -> str:
    text = str(e).splitlines()[0] if str(e) else ""
    return f"{type(e).__name__}{': ' + text[:120] if text else ''}"


class CutRecording:
    """The complete records of an MCAP recording that may be cut anywhere: in the magic, the
    header, a chunk, the summary section, the footer. :meth:`records` yields each schema
    and channel once (a channel is written in the data and again in the summary section;
    the first, with its id, wins) and every message of a known channel, in file order, up
    to the first record that is incomplete or fails its CRC (of a chunk the file ends
    inside: the complete records it begins with); ``stopped`` then says why
    (None when the file was complete), ``profile`` and ``library`` are the header's."""

    def __init__(self, path):
        self.path = Path(path)
        self.stopped: str | None = None
        self.profile = ""
        self.library = ""

    def records(self):
        from mcap.exceptions import EndOfFile
        from mcap.records import Channel as ChannelRecord, Footer, Header, Message, Schema
        from mcap.stream_reader import CRCValidationError, StreamReader

        schemas, channels = set(), set()
        with open(self.path, "rb") as f:
            head = f.read(len(MAGIC))
            if head != MAGIC:
                if head and MAGIC.startswith(head):
                    self.stopped = "cut inside the magic"
                    return
                raise NotARecording(f"{self.path} is not an MCAP recording")
            f.seek(0)
            size = os.fstat(f.fileno()).st_size
            reader = StreamReader(f, validate_crcs=True, record_size_limit=max(1 << 16, size))
            self.stopped = "end of file before the footer"
            try:
                for rec in reader.records:
                    if isinstance(rec, Message):
                        if rec.channel_id in channels:
                            yield rec
                    elif isinstance(rec, ChannelRecord):
                        if rec.id not in channels and (rec.schema_id == 0
                                                       or rec.schema_id in schemas):
                            channels.add(rec.id)
                            yield rec
                    elif isinstance(rec, Schema):
                        if rec.id not in schemas:
                            schemas.add(rec.id)
                            yield rec
                    elif isinstance(rec, Header):
                        self.profile, self.library = rec.profile, rec.library
                    elif isinstance(rec, Footer):
                        self.stopped = None
            except (EndOfFile, struct.error):
                self.stopped = "a record the file ends inside"
                kept = 0
                for rec in self._cut_chunk(f, size):
                    if isinstance(rec, Message):
                        if rec.channel_id in channels:
                            kept += 1
                            yield rec
                    elif isinstance(rec, ChannelRecord):
                        if rec.id not in channels and (rec.schema_id == 0
                                                       or rec.schema_id in schemas):
                            channels.add(rec.id)
                            yield rec
                    elif rec.id not in schemas:
                        schemas.add(rec.id)
                        yield rec
                if kept:
                    self.stopped = (f"a chunk the file ends inside, {kept} complete messages "
                                    f"of it kept")
            except CRCValidationError:
                self.stopped = "a record that fails its CRC"
            except Exception as e:     # noqa: BLE001 (a damaged tail ends the reading)
                self.stopped = f"a damaged record ({_why(e)})"


    @staticmethod
    def _cut_chunk(f, size: int):
        """The complete schemas, channels and messages at the start of the chunk the file
        ends inside (none when it ends inside another record): a zstd or uncompressed chunk
        decompresses as far as its bytes go, and its records are length-framed."""
        import io

        from mcap.data_stream import ReadDataStream
        from mcap.records import Channel as ChannelRecord, Message, Schema

        pos = len(MAGIC)
        while True:                                  # walk the top-level records
            f.seek(pos)
            head = f.read(9)
            if len(head) < 9:
                return
            op, length = struct.unpack("<BQ", head)
            if pos + 9 + length > size:
                break
            pos += 9 + length
        if op != 0x06:                               # not a chunk
            return
        body = f.read()
        if len(body) < 32:
            return
        n = struct.unpack_from("<I", body, 28)[0]
        compression, data = body[32:32 + n], body[32 + n + 8:]
        if compression == b"zstd":
            # The decompressor the mcap library reads chunks with (None without one).
            from mcap.stream_reader import zstandard
            if zstandard is None:
                return
            try:
                data = zstandard.ZstdDecompressor().decompressobj().decompress(data)
            except zstandard.ZstdError:
                return
        elif compression != b"":
            return
        p = 0
        while p + 9 <= len(data):
            op, length = struct.unpack_from("<BQ", data, p)
            if p + 9 + length > len(data):
                return
            stream = ReadDataStream(io.BytesIO(data[p + 9:p + 9 + length]))
            try:
                if op == 0x03:
                    yield Schema.read(stream)
                elif op == 0x04:
                    yield ChannelRecord.read(stream)
                elif op == 0x05:
                    yield Message.read(stream, length)
            except Exception:      # noqa: BLE001 (a damaged record ends the chunk)
                return
            p += 9 + length


def _messages(path):
    """(topics, iterate(topics) -> (schema, channel, message), cut): the messages of a
    recording through the mcap library's indexed reader when it reads the file as it is,
    else through :class:`CutRecording` (``cut`` then says why the file ends early)."""
    from mcap.reader import make_reader
    from mcap.records import Channel as ChannelRecord, Schema

    cut = recording_state(path)
    if cut is None:
        def iterate(wanted):
            with open(path, "rb") as f:
                yield from make_reader(f).iter_messages(topics=list(wanted))
        with open(path, "rb") as f:
            reader = make_reader(f)
            topics = [c.topic for c in reader.get_summary().channels.values()]
            for m in reader.iter_metadata():
                if m.name == RECOVERED_METADATA:
                    cut = f"rebuilt from a cut recording ({m.metadata.get('stopped_at')})"
        return topics, iterate, cut
    scan = CutRecording(path)
    topics = []
    for rec in scan.records():
        if isinstance(rec, ChannelRecord):
            topics.append(rec.topic)
        elif not isinstance(rec, Schema):
            continue

    def iterate(wanted):
        wanted = set(wanted)
        schemas, channels = {}, {}
        for rec in CutRecording(path).records():
            if isinstance(rec, Schema):
                schemas[rec.id] = rec
            elif isinstance(rec, ChannelRecord):
                channels[rec.id] = rec
            elif channels[rec.channel_id].topic in wanted:
                ch = channels[rec.channel_id]
                yield schemas.get(ch.schema_id), ch, rec
    return topics, iterate, scan.stopped or cut


def read_table(path, namespace: str | None = None):
    """The flight table (quad_bringup.metrics.COLUMNS) of a recording, rows paired by stamp
    exactly as the launcher's FlightRecorder pairs them: the same table as flight.csv. A
    recording cut anywhere gives the rows of its complete records, up to the last step
    that holds every lockstep topic (``ft.cut`` says why it ends early; None otherwise).

    ``namespace``: the graph's namespace when the file holds several (default: the one of
    its only ``state`` topic). NotARecording when ``path`` is not an MCAP recording."""
    from mcap_ros2.decoder import DecoderFactory

    topics, iterate, cut = _messages(path)
    if namespace is None:
        states = sorted({t[:-len("state")] for t in topics if t.rsplit("/", 1)[-1] == "state"})
        if len(states) > 1:
            raise ValueError(f"{path} holds several graphs ({', '.join(states)}): "
                             f"pick a namespace")
        prefix = states[0] if states else "/"
    else:
        prefix = resolve("x", namespace)[:-1]
    ft = flight_table.FlightTable()
    handlers = {prefix + name: ft.handler(name) for name in flight_table.TOPICS}
    status = prefix + "status"
    factory = DecoderFactory()
    decode_status = None
    ft.bad_records = 0
    ft.cut = cut
    for schema, channel, message in iterate([*handlers, status]):
        # The recorded bytes go to the table's own decoders, as the live recorder's do.
        # A record that is not a valid message of its topic is counted and skipped: one
        # bad record never costs the rest of the recording.
        try:
            if channel.topic == status:
                if decode_status is None:
                    decode_status = factory.decoder_for(channel.message_encoding, schema)
                ft.on_status(decode_status(message.data))
            elif handlers[channel.topic](message.data) is False:
                ft.bad_records += 1
        except Exception:      # noqa: BLE001 (whatever a bad record raises)
            ft.bad_records += 1
    table = ft.table()
    if cut is not None:
        table = _up_to_last_complete_step(ft, table)
    return table, ft


def _up_to_last_complete_step(ft, table):
    """The rows of ``table`` (``ft.table()``) up to the last one whose step holds every
    lockstep topic: a cut recording's last steps lose the topics written after the cut."""
    d = ft.data
    states = d["truth"] if (ft.truth_seen or d["truth"]) else d["state"]
    start = max(ft.episode_starts) if ft.episode_starts else min(states, default=0)
    stamps = [ns for ns in sorted(states) if ns >= start and ns in d["ref"]]
    if len(stamps) != len(table):
        return table
    keys = [k for k in flight_table.LOCKSTEP_KEYS if d[k]]      # the topics it holds at all
    n = len(stamps)
    while n and not all(stamps[n - 1] in d[k] for k in keys):
        n -= 1
    return table[:n]


def summary(path) -> dict:
    """Topic -> (schema name, message count) of a recording, plus its time range."""
    from mcap.reader import make_reader
    with open(path, "rb") as f:
        s = make_reader(f).get_summary()
    st = s.statistics
    topics = {c.topic: (s.schemas[c.schema_id].name if c.schema_id in s.schemas else "",
                        st.channel_message_counts.get(cid, 0))
              for cid, c in s.channels.items()}
    return {"topics": topics, "messages": st.message_count,
            "start_ns": st.message_start_time, "end_ns": st.message_end_time}


def read_estimation(path, namespace: str = "") -> dict:
    """The estimator's state against the truth, from a recording of a flight on the estimate
    (``--estimator``): arrays by stamp of both in ``state`` and ``ground_truth``, t (s from
    the first), err (estimate - truth: position m, Euler angles rad, wrapped) and sigma (the
    standard deviations of the state's pose covariance: position, rotation about x, y, z),
    and nees (n, 3): the normalised estimation error squared of position, velocity and
    attitude, 3 dof each (:func:`nees`)."""
    import numpy as np
    from mcap_ros2.decoder import DecoderFactory
    from quad_core.rotation import quat_to_euler
    _, iterate, _ = _messages(path)
    state, truth = resolve("state", namespace), resolve("ground_truth", namespace)
    factory, decoders, got = DecoderFactory(), {}, {state: {}, truth: {}}
    for schema, channel, message in iterate([state, truth]):
        dec = decoders.get(channel.topic)
        if dec is None:
            dec = decoders[channel.topic] = factory.decoder_for(channel.message_encoding,
                                                               schema)
        m = dec(message.data)
        p, o = m.pose.pose.position, m.pose.pose.orientation
        v = m.twist.twist.linear
        ns = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
        cov = m.pose.covariance
        got[channel.topic][ns] = ((p.x, p.y, p.z, *quat_to_euler(o.w, o.x, o.y, o.z)),
                                  [cov[7 * i] for i in range(6)],
                                  ((p.x, p.y, p.z), (o.w, o.x, o.y, o.z), (v.x, v.y, v.z),
                                   tuple(cov), tuple(m.twist.covariance)))
    stamps = sorted(set(got[state]) & set(got[truth]))
    if not stamps:
        return {"t": np.zeros(0), "err": np.zeros((0, 6)), "sigma": np.zeros((0, 6)),
                "nees": np.zeros((0, 3))}
    est = np.array([got[state][ns][0] for ns in stamps])
    err = est - np.array([got[truth][ns][0] for ns in stamps])
    err[:, 3:] = (err[:, 3:] + np.pi) % (2.0 * np.pi) - np.pi
    sigma = np.sqrt(np.maximum(np.array([got[state][ns][1] for ns in stamps]), 0.0))
    return {"t": (np.array(stamps) - stamps[0]) * 1e-9, "err": err, "sigma": sigma,
            "nees": np.array([nees(got[state][ns][2], got[truth][ns][2]) for ns in stamps])}


def nees(estimate: tuple, truth: tuple) -> tuple:
    """(position, velocity, attitude) NEES of one Odometry ``estimate`` against ``truth``,
    each (position, quaternion w x y z, body velocity, pose covariance, twist covariance)
    as nav_msgs/Odometry holds them (docs/model.md frames): e^T S^-1 e with the position
    error against the pose covariance's position block, the attitude error as a rotation
    about the world axes, Log(R R_hat^T), against its rotation block, and the velocity
    error in world, R_hat v_hat - R v, against the twist covariance turned to world,
    R_hat S_v R_hat^T. Each is chi-square with 3 dof for a consistent estimator."""
    import numpy as np
    from quad_core.rotation import quat_to_matrix

    def rot(q):
        return np.array(quat_to_matrix(*q), dtype=float).reshape(3, 3)

    def log(R):
        a = float(np.arccos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)))
        w = 0.5 * np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
        return w if a < 1e-9 else w * a / np.sin(a)

    (pe, qe, ve, pose_e, twist_e), (pt, qt, vt, _, _) = estimate, truth
    Re, Rt = rot(qe), rot(qt)
    P, T = np.array(pose_e, dtype=float).reshape(6, 6), np.array(twist_e).reshape(6, 6)
    ep = np.subtract(pe, pt)
    ev = Re @ np.asarray(ve, dtype=float) - Rt @ np.asarray(vt, dtype=float)
    et = log(Rt @ Re.T)
    return (float(ep @ np.linalg.solve(P[:3, :3], ep)),
            float(ev @ np.linalg.solve(Re @ T[:3, :3] @ Re.T, ev)),
            float(et @ np.linalg.solve(P[3:, 3:], et)))
