"""Read flight logs the way viewers do, with the `mcap` package only (no
atitude code), and print one JSON object per file, in order:

    mcap_cut.py stream CUT_MCAP...      the stream reader, record by record
    mcap_cut.py indexed MCAP...         the indexed reader (summary, index)

`stream`: `StreamReader` from the first byte. A file the recorder did not
finish has no footer, so the reader ends in `EndOfFile`, at a record
boundary: the recorder hands the file whole records only, and a kill
inside a `write` of several pages stops it at a page boundary, which the
live log keeps a record boundary (atitude_runtime::log::PAGE; this reader
stops with a `struct.error` in a record's first fields). Any other exception (a record length that is still a
placeholder, a damaged record) is the reader failing on the file, and is
reported as `error`. Counted: the messages of the loop's channels, their
newest log time, and where the last record the reader yielded ends (it
does not yield the padding records it skips).

`indexed`: `make_reader(f).iter_messages()`, which uses the summary and
the chunk index: every message of the loop's channels (the viewers'
derived ones, `/atitude/tf`, `/atitude/figures`, `/atitude/latency`, counted apart), and the summary's
message count.
"""

import json
import sys

from mcap.exceptions import EndOfFile
from mcap.reader import make_reader
from mcap.records import Channel, Message
from mcap.stream_reader import StreamReader


class Counting:
    """A file whose position after each whole record the reader took is
    known: the reader reads a record's bytes before it yields it."""

    def __init__(self, f):
        self.f = f

    def read(self, n=-1):
        return self.f.read(n)

    def tell(self):
        return self.f.tell()


# the channels the launcher derives for viewers (atitude_runtime::derive)
DERIVED = {"/atitude/tf", "/atitude/figures", "/atitude/latency"}


def loop_channel(topic):
    return topic.startswith("/atitude/") and topic not in DERIVED


def stream(path):
    channels, out = {}, {"file": path, "messages": 0, "last_log_time_ns": 0}
    with open(path, "rb") as f:
        size = f.seek(0, 2)
        f.seek(0)
        reader = StreamReader(f, skip_magic=False, emit_chunks=False)
        whole = 8
        try:
            for r in reader.records:
                if isinstance(r, Channel):
                    channels[r.id] = r.topic
                elif isinstance(r, Message) and loop_channel(channels.get(r.channel_id, "")):
                    out["messages"] += 1
                    out["last_log_time_ns"] = max(out["last_log_time_ns"], r.log_time)
                whole = f.tell()
            out["end"] = "footer"
        except EndOfFile:
            out["end"] = "end of file"
        except Exception as e:  # the reader fails on this file
            out["end"] = "error"
            out["error"] = f"{type(e).__name__}: {e}"
        out["size"] = size
        out["whole_bytes"] = whole
    return out


def indexed(path):
    out = {"file": path, "messages": 0, "derived": 0, "last_log_time_ns": 0}
    with open(path, "rb") as f:
        try:
            reader = make_reader(f)
            summary = reader.get_summary()
            out["summary_messages"] = summary.statistics.message_count if summary else None
            out["chunks"] = len(summary.chunk_indexes) if summary else 0
            for _, channel, message in reader.iter_messages():
                if loop_channel(channel.topic):
                    out["messages"] += 1
                    out["last_log_time_ns"] = max(out["last_log_time_ns"], message.log_time)
                else:
                    out["derived"] += 1
        except Exception as e:
            out["error"] = f"{type(e).__name__}: {e}"
    return out


if __name__ == "__main__":
    how = {"stream": stream, "indexed": indexed}[sys.argv[1]]
    for p in sys.argv[2:]:
        print(json.dumps(how(p)))
