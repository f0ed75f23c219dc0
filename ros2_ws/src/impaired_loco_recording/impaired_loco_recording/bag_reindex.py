"""trial_reindex: make a bag whose recorder was killed readable again, the pip world's `ros2 bag reindex`.

A recorder that dies without closing its bag (SIGKILL, power loss, out of memory) leaves an MCAP file with no
summary and no footer, and no metadata.yaml: rosbags' Reader, the `mcap` tools and trial_report cannot open it.
Its data section is intact up to the last chunk the recorder wrote (the trial recorder writes a chunk every
`flush_period`, so that is at most about a second short of the end). This reads that data section linearly,
stops at the first incomplete record, and writes a new, closed bag in place: metadata.yaml, and an MCAP file
with its summary, message counts and chunk indexes. The damaged file is kept beside it as
`<name>.mcap.unindexed` (not listed in metadata.yaml, so readers ignore it); the space the recorder reserved
against a full disk is given back first. A disk or file error (no space for the rebuilt copy, a read-only mount)
is one line and exit code 1, and the bag is left as it was.

    trial_reindex BAG_DIR        (or: python -m impaired_loco_recording.bag_reindex BAG_DIR)
"""

from __future__ import annotations

import argparse
import contextlib
import shutil
import struct
import sys
from dataclasses import dataclass, field
from pathlib import Path

from mcap.exceptions import McapError
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from rosbags.rosbag2 import Reader, ReaderError, StoragePlugin, Writer
from rosbags.typesys import get_types_from_msg
from rosbags.typesys.store import Typestore

from impaired_loco_recording.recorder import BAG_VERSION, RESERVE_NAME, TRIAL_TOPICS, describe_os_error, qos_profile

UNINDEXED_SUFFIX = ".unindexed"
MSGDEF_SEPARATOR = "=" * 80


class ReindexError(Exception):
    """The directory holds nothing this command can rebuild a bag from."""


@dataclass
class Salvage:
    """What a linear read of a damaged MCAP file recovered."""

    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    messages: list[Message] = field(default_factory=list)
    complete: bool = False  # the file ended with its footer: nothing was cut off
    stopped_at: str = ""  # why the read stopped early


def is_indexed(bag: Path) -> bool:
    """True when rosbags can open the bag as it is (metadata.yaml and readable MCAP files)."""
    try:
        with Reader(bag):
            return True
    except (ReaderError, FileNotFoundError, OSError, ValueError, KeyError):
        return False


def salvage(mcap_file: Path) -> Salvage:
    """Schemas, channels and messages of `mcap_file` up to its first incomplete or corrupt record."""
    out = Salvage()
    with mcap_file.open("rb") as stream:
        try:
            for record in StreamReader(stream, record_size_limit=None).records:
                if isinstance(record, Schema):
                    out.schemas[record.id] = record
                elif isinstance(record, Channel):
                    out.channels[record.id] = record
                elif isinstance(record, Message):
                    out.messages.append(record)
            out.complete = True
        except (McapError, struct.error, EOFError, ValueError) as err:
            # A chunk cut off mid-write, or garbage after the last complete record: what came before is good.
            out.stopped_at = f"{type(err).__name__}: {err}" if str(err) else type(err).__name__
    return out


def _register_missing(typestore: Typestore, schema: Schema) -> None:
    """Teach the typestore a type it lacks from the schema's own definition (itself plus its dependencies)."""
    if schema.name in typestore.fielddefs:
        return
    text = schema.data.decode()
    sections = text.split(MSGDEF_SEPARATOR)
    types = get_types_from_msg(sections[0], schema.name)
    for section in sections[1:]:
        header, _, body = section.strip().partition("\n")
        name = header.removeprefix("MSG: ").strip()
        if "/msg/" not in name:
            name = name.replace("/", "/msg/", 1)
        if name not in typestore.fielddefs:
            types.update(get_types_from_msg(body, name))
    typestore.register(types)


@dataclass(frozen=True)
class Rebuilt:
    counts: dict[str, int]  # messages per topic in the rebuilt bag
    complete: bool  # the damaged file was whole after all
    stopped_at: str  # why the read stopped, when it did


def reindex(bag: Path, typestore: Typestore) -> Rebuilt:
    """Rebuild `bag` (a directory with one .mcap file) in place.

    Raises:
        ReindexError: when `bag` holds no .mcap file, or one with no message to recover.
    """
    files = sorted(bag.glob("*.mcap"))
    if len(files) != 1:
        raise ReindexError(f"{bag}: expected one .mcap file, found {len(files)}")
    damaged = files[0]
    try:
        found = salvage(damaged)
    except OSError as err:
        raise ReindexError(f"cannot read {damaged}: {describe_os_error(err)}") from None
    if not found.channels:
        raise ReindexError(f"{damaged}: no channel could be read ({found.stopped_at or 'empty file'})")

    backup = damaged.with_name(damaged.name + UNINDEXED_SUFFIX)
    tmp = bag.with_name(bag.name + ".reindex-tmp")
    try:
        (bag / RESERVE_NAME).unlink(missing_ok=True)
        if tmp.exists():
            shutil.rmtree(tmp)
        _rebuild(found, typestore, tmp)
    except OSError as err:
        shutil.rmtree(tmp, ignore_errors=True)
        raise ReindexError(f"cannot write the rebuilt bag beside {bag}: {describe_os_error(err)}; the bag is "
                           "unchanged (give it space, or copy it to a writable disk, and run this again)") from None
    counts = {channel.topic: 0 for channel in found.channels.values()}
    for message in found.messages:
        if message.channel_id in found.channels:
            counts[found.channels[message.channel_id].topic] += 1

    # Swap in the rebuilt bag; the damaged file stays, under a name no reader picks up. Renames within one
    # directory: they need no space, and the metadata is written only once the rebuilt file is in place.
    try:
        damaged.rename(backup)
        (bag / "metadata.yaml").unlink(missing_ok=True)
        rebuilt = tmp / f"{tmp.name}.mcap"
        rebuilt.rename(damaged)
        metadata = (tmp / "metadata.yaml").read_text().replace(f"{tmp.name}.mcap", damaged.name)
        (bag / "metadata.yaml").write_text(metadata)
    except OSError as err:
        raise ReindexError(f"cannot put the rebuilt bag in place in {bag}: {describe_os_error(err)}; the damaged "
                           f"file is {backup if backup.exists() else damaged}, the rebuilt one in {tmp}") from None
    shutil.rmtree(tmp, ignore_errors=True)
    return Rebuilt(counts, found.complete, found.stopped_at)


def _rebuild(found: Salvage, typestore: Typestore, tmp: Path) -> None:
    """A closed bag at `tmp` with the salvaged channels and messages."""
    known_qos = {t.name: t for t in TRIAL_TOPICS}
    writer = Writer(tmp, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    connections = {}
    for cid, channel in sorted(found.channels.items()):
        schema = found.schemas[channel.schema_id]
        _register_missing(typestore, schema)
        topic = known_qos.get(channel.topic)
        connections[cid] = writer.add_connection(
            channel.topic, schema.name, typestore=typestore, serialization_format=channel.message_encoding,
            offered_qos_profiles=[qos_profile(topic)] if topic is not None else [],
        )
    try:
        for message in found.messages:
            if message.channel_id in connections:
                writer.write(connections[message.channel_id], message.log_time, message.data)
        writer.close()
    except BaseException:
        with contextlib.suppress(OSError):
            writer.abort()  # closing the file flushes its buffer, which may fail again
        raise


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="trial_reindex", description=__doc__.split("\n\n")[0])
    parser.add_argument("bag", type=Path, help="bag directory a killed trial_recorder left behind")
    parser.add_argument("--force", action="store_true", help="rebuild even a bag that opens as it is")
    args = parser.parse_args(argv)
    if not args.bag.is_dir():
        print(f"trial_reindex: {args.bag} is not a directory", file=sys.stderr)
        return 1
    if is_indexed(args.bag) and not args.force:
        print(f"trial_reindex: {args.bag} opens as it is; nothing to do (--force rebuilds it anyway)")
        return 0
    # The typestore needs the sourced workspace (the project's message definitions), as the recorder does.
    from ament_index_python import get_package_share_directory

    from impaired_loco_recording.recorder import INTERFACES_PACKAGE, build_typestore

    typestore = build_typestore(Path(get_package_share_directory(INTERFACES_PACKAGE)) / "msg")
    try:
        rebuilt = reindex(args.bag, typestore)
    except ReindexError as err:
        print(f"trial_reindex: {err}", file=sys.stderr)
        return 1
    with Reader(args.bag) as reader:
        span = reader.duration * 1e-9
    ending = "the file was complete" if rebuilt.complete else (
        f"the read stopped at the first incomplete record ({rebuilt.stopped_at}); what followed it is lost")
    summary = ", ".join(f"{t} {n}" for t, n in rebuilt.counts.items())
    print(f"trial_reindex: rebuilt {args.bag}: {sum(rebuilt.counts.values())} messages over {span:.1f} s "
          f"({summary}); {ending}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
