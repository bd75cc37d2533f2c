"""Repair a record cut short (SIGKILL, power loss, a full disk): copy every whole record it holds into a new
MCAP file with a proper summary and footer, which any MCAP reader opens (``mcap``'s stock ``make_reader``
raises ``RecordLengthLimitExceeded`` on the original: it looks for a footer that was never written).

``bat-deploy report --recover RUN`` runs :func:`recover_record`; the copy sits beside the original as
``<name>.recovered.mcap`` and the original is left untouched.
"""

from __future__ import annotations

from pathlib import Path

from mcap.exceptions import McapError
from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from bat_deploy.core.errors import ConfigError


def recovered_path(path: Path) -> Path:
    """``run.mcap`` -> ``run.recovered.mcap`` (same folder)."""
    return path.with_name(path.stem + ".recovered.mcap")


def recover_record(src: str | Path, dst: str | Path | None = None) -> tuple[Path, int]:
    """Copy the schemas, channels, metadata and messages of ``src`` up to the first damaged record into
    ``dst`` (default :func:`recovered_path`; an existing file is refused). Returns (dst, messages copied)."""
    src = Path(src)
    out = Path(dst) if dst is not None else recovered_path(src)
    if out.exists():
        raise ConfigError(out, "", "already exists; expected a new file for the recovered record")
    messages = 0
    schema_ids: dict[int, int] = {}
    channel_ids: dict[int, int] = {}
    with open(src, "rb") as f, open(out, "xb") as g:
        w = Writer(g, compression=CompressionType.ZSTD)
        w.start(profile="", library="bat-deploy recover")
        try:
            for rec in StreamReader(f).records:
                if isinstance(rec, Schema):
                    schema_ids[rec.id] = w.register_schema(rec.name, rec.encoding, rec.data)
                elif isinstance(rec, Channel):
                    channel_ids[rec.id] = w.register_channel(rec.topic, rec.message_encoding,
                                                             schema_ids.get(rec.schema_id, 0), rec.metadata)
                elif isinstance(rec, Metadata):
                    w.add_metadata(rec.name, rec.metadata)
                elif isinstance(rec, Message) and rec.channel_id in channel_ids:
                    w.add_message(channel_ids[rec.channel_id], log_time=rec.log_time, data=rec.data,
                                  publish_time=rec.publish_time, sequence=rec.sequence)
                    messages += 1
        except McapError as e:  # the damaged tail
            if "invalid magic" in str(e) and not messages:
                out.unlink(missing_ok=True)
                raise ConfigError(src, "", f"not an MCAP file: {e}") from None
        except (ValueError, EOFError):  # a chunk cut mid-write (zstd stream of a partial record)
            pass
        w.finish()
    return out, messages


__all__ = ["recover_record", "recovered_path"]
