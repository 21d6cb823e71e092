// Read flight logs with `McapStreamReader` of `@mcap/core`, the reader
// Foxglove and Lichtblick open MCAP files with (no atitude code), and print
// one JSON line per file:
//
//     node mcap_stream.mjs MCAP...
//
// The whole file is appended, then records are taken until the reader
// needs more bytes. A file the recorder did not finish ends there, at a
// record boundary (`bytes_remaining` 0): a kill inside a write of several
// pages stops it at a page boundary, which the live log keeps a record
// boundary. An exception (a record
// length that is still a placeholder, "Record content length … is too
// large") is the reader failing on the file, and is reported as `error`.
import { readFileSync } from "node:fs";
import { McapStreamReader } from "@mcap/core";

// the channels the launcher derives for viewers (atitude_runtime::derive)
const DERIVED = new Set(["/atitude/tf", "/atitude/figures", "/atitude/latency"]);
const loop = (topic) => topic !== undefined && topic.startsWith("/atitude/") && !DERIVED.has(topic);

for (const file of process.argv.slice(2)) {
  const reader = new McapStreamReader({ validateCrcs: true });
  reader.append(new Uint8Array(readFileSync(file)));
  const channels = new Map();
  let messages = 0;
  let last = 0n;
  let error = null;
  try {
    for (let r; (r = reader.nextRecord()); ) {
      if (r.type === "Channel") {
        channels.set(r.id, r.topic);
      } else if (r.type === "Message" && loop(channels.get(r.channelId))) {
        messages += 1;
        if (r.logTime > last) last = r.logTime;
      }
    }
  } catch (e) {
    error = String(e);
  }
  console.log(
    JSON.stringify({
      file,
      messages,
      last_log_time_ns: Number(last),
      done: reader.done(),
      bytes_remaining: reader.bytesRemaining(),
      error,
    }),
  );
}
