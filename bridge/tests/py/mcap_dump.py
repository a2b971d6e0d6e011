"""Dump an MCAP file with the independent Python `mcap` reader, as JSON on stdout.

Usage: mcap_dump.py FILE indexed|stream
  indexed: make_reader() (needs the summary); stream: NonSeekingReader (works on cut-short files).
Output: {"channels": {topic: {...}}, "messages": [{"topic", "log_time", "publish_time", "sequence", "data"}],
"error": why a stream read stopped early, or null}, with data in hex.
"""
import json
import sys

from mcap.reader import NonSeekingReader, make_reader


def main() -> None:
    path, mode = sys.argv[1], sys.argv[2]
    with open(path, "rb") as f:
        if mode == "indexed":
            reader = make_reader(f)
            summary = reader.get_summary()
            counts = summary.statistics.channel_message_counts
            it = reader.iter_messages(log_time_order=False)
        else:
            reader = NonSeekingReader(f)
            counts = None
            it = reader.iter_messages(log_time_order=False)
        records, error = (list(it), None) if mode == "indexed" else _until_error(it)
        channels, messages = {}, []
        for schema, channel, message in records:
            channels.setdefault(channel.topic, {
                "id": channel.id,
                "message_encoding": channel.message_encoding,
                "metadata": dict(channel.metadata),
                "schema_name": schema.name if schema else None,
                "schema_encoding": schema.encoding if schema else None,
                "schema_data": (schema.data.hex() if schema.encoding == "protobuf" else schema.data.decode()) if schema else None,
                "count": 0,
            })["count"] += 1
            messages.append({
                "topic": channel.topic,
                "log_time": message.log_time,
                "publish_time": message.publish_time,
                "sequence": message.sequence,
                "data": message.data.hex(),
            })
        if counts is not None:
            for c in channels.values():
                c["summary_count"] = counts.get(c["id"], 0)
    json.dump({"channels": channels, "messages": messages, "error": error}, sys.stdout)


def _until_error(it):
    """Messages up to the first error of a damaged file, and that error (or None)."""
    out = []
    try:
        for item in it:
            out.append(item)
    except Exception as e:  # noqa: BLE001 - a cut-short file ends in an error
        return out, repr(e)
    return out, None


if __name__ == "__main__":
    main()
