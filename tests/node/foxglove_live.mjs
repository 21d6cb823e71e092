// A client of `atitude run --live` built only on what Foxglove and
// Lichtblick use (no atitude code): `FoxgloveClient` of
// `@foxglove/ws-protocol` 0.8.0 over the `ws` package, which offers the
// subprotocol `foxglove.websocket.v1` alone, and the ROS 2 message
// definitions and CDR reader `@foxglove/rosmsg` and
// `@foxglove/rosmsg2-serialization`.
//
//     node foxglove_live.mjs ws://HOST:PORT MIN_ESTIMATES
//
// First a handshake offering a protocol the server does not speak, whose
// refusal (status and text) is reported. Then the client: it subscribes to
// every advertised channel, decodes every message with the schema the
// channel advertised, and keeps the time messages. Once it has decoded
// MIN_ESTIMATES estimates, a message of every channel the loop fills at
// every step, and 10 time messages, it closes, and reports the close code
// the server answered with. At most 60 s. One JSON object on stdout.
import wsProtocol from "@foxglove/ws-protocol";
import { parse } from "@foxglove/rosmsg";
import { MessageReader } from "@foxglove/rosmsg2-serialization";
import WebSocket from "ws";

const { FoxgloveClient } = wsProtocol;

const [url, minArg] = process.argv.slice(2);
const min = Number(minArg ?? 100);
const out = {
  refused: null,
  subprotocol: null,
  capabilities: [],
  advertised: [],
  decoded: {},
  undecodable: [],
  truth_t_ns: [],
  times_ns: [],
  close_code: null,
  timed_out: false,
};
const bigints = (_, v) => (typeof v === "bigint" ? v.toString() : v);

// a refused handshake: what the server says
await new Promise((resolve) => {
  const ws = new WebSocket(url, ["mqtt"]);
  ws.on("unexpected-response", (_req, res) => {
    let body = "";
    res.on("data", (d) => (body += d));
    res.on("end", () => {
      out.refused = { status: res.statusCode, text: body };
      resolve();
    });
  });
  ws.on("open", () => {
    out.refused = { status: 101, text: "accepted" };
    ws.close();
    resolve();
  });
  ws.on("error", () => resolve());
});

const ws = new WebSocket(url, [FoxgloveClient.SUPPORTED_SUBPROTOCOL]);
const client = new FoxgloveClient({ ws });
const readers = new Map(); // subscription id → [topic, reader]
// the channels of streams published at every base step
const EVERY_STEP = ["/atitude/truth", "/atitude/gyro", "/atitude/estimate", "/atitude/tf"];
let closing = false;

const done = new Promise((resolve) => {
  const deadline = setTimeout(() => {
    out.timed_out = true;
    closing = true;
    client.close();
  }, 60_000);
  ws.on("close", (code) => {
    clearTimeout(deadline);
    out.close_code = code;
    resolve();
  });
});
ws.on("open", () => (out.subprotocol = ws.protocol));
client.on("serverInfo", (info) => (out.capabilities = info.capabilities));
client.on("advertise", (channels) => {
  for (const c of channels) {
    out.advertised.push({ topic: c.topic, encoding: c.encoding, schemaEncoding: c.schemaEncoding });
    try {
      const reader = new MessageReader(parse(c.schema, { ros2: true }));
      readers.set(client.subscribe(c.id), [c.topic, reader]);
    } catch (e) {
      out.undecodable.push(`${c.topic}: ${e}`);
    }
  }
});
client.on("time", (t) => out.times_ns.push(t.timestamp));
client.on("message", ({ subscriptionId, data }) => {
  const [topic, reader] = readers.get(subscriptionId) ?? [];
  if (!reader) return;
  let m;
  try {
    m = reader.readMessage(new Uint8Array(data.buffer, data.byteOffset, data.byteLength));
  } catch (e) {
    out.undecodable.push(`${topic}: ${e}`);
    return;
  }
  out.decoded[topic] = (out.decoded[topic] ?? 0) + 1;
  if (topic === "/atitude/truth") out.truth_t_ns.push(BigInt(m.header.t_sim_ns));
  const enough =
    (out.decoded["/atitude/estimate"] ?? 0) >= min &&
    EVERY_STEP.every((t) => (out.decoded[t] ?? 0) > 0) &&
    out.times_ns.length >= 10;
  if (enough && !closing) {
    closing = true;
    client.close();
  }
});
await done;
console.log(JSON.stringify(out, bigints));
