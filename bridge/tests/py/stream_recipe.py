"""The recipe of bridge/README.md for reading a recording cut short by a crash with the Python
`mcap` package: StreamReader in try/except. Prints {"messages": n, "error": ...} as JSON.

Usage: stream_recipe.py FILE
"""
import json
import sys

from mcap.records import Channel, Message
from mcap.stream_reader import StreamReader


def read_cut_recording(path):
    """(channels by id, messages) up to the last complete record, and why reading stopped."""
    channels, messages, error = {}, [], None
    with open(path, "rb") as f:
        try:
            for record in StreamReader(f).records:
                if isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Message):
                    messages.append(record)
        except Exception as e:  # noqa: BLE001 - the cut tail: McapError, EOFError, struct.error, ...
            error = repr(e)
    return channels, messages, error


if __name__ == "__main__":
    channels, messages, error = read_cut_recording(sys.argv[1])
    json.dump({
        "messages": len(messages),
        "topics": sorted({channels[m.channel_id].topic for m in messages}),
        "data": [m.data.hex() for m in messages],
        "error": error,
    }, sys.stdout)
