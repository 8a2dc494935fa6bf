// A viewer of asesim's live view (`--live`), with the Foxglove WebSocket protocol's own
// client (@foxglove/ws-protocol, pinned in package.json) over the `ws` package. The
// server (the foxglove crate's) names the protocol `foxglove.sdk.v1`, the same protocol
// as `foxglove.websocket.v1` under a new name; the client offers both (since 0.7.5 the
// ws-protocol client leaves the choice to the handshake). It connects, subscribes to every
// channel the server advertises as it is advertised, and collects every message until
// the server closes the connection. Writes what it saw as JSON to OUT:
//   {"protocol": the subprotocol agreed, "why": why it stopped,
//    "channels": [{topic, encoding, schemaName, schemaEncoding, schema}],
//    "messages": [{topic, log_time_ns (string), data (the message bytes as text)}],
//    "capabilities": the server's, "times": [{t_ns (string), before: messages received
//    before it}]}
// (messages and times in arrival order).
//
// Usage: node client.mjs URL OUT [--stall]
//   --stall: subscribe to every channel, then never read again (the socket is paused:
//   the server's writes back up to it), until the server closes or 60 s pass.
// Prints "subscribed N" on stdout once it has subscribed to the N advertised channels.
import wsProtocol from "@foxglove/ws-protocol";
import WebSocket from "ws";
const { FoxgloveClient } = wsProtocol;
import { writeFileSync } from "node:fs";

const [url, out, ...flags] = process.argv.slice(2);
if (!url || !out) {
  console.error("usage: node client.mjs URL OUT [--stall]");
  process.exit(2);
}
const stall = flags.includes("--stall");

const channels = new Map(); // channel id -> channel
const bySub = new Map(); // subscription id -> topic
const messages = [];
const times = [];
let capabilities = [];
const decoder = new TextDecoder("utf-8", { fatal: true });
let done = false;

function finish(ws, why) {
  if (done) return;
  done = true;
  const result = {
    protocol: ws.protocol,
    why,
    channels: [...channels.values()].map((c) => ({
      topic: c.topic,
      encoding: c.encoding,
      schemaName: c.schemaName,
      schemaEncoding: c.schemaEncoding ?? null,
      schema: c.schema,
    })),
    messages,
    capabilities,
    times,
  };
  writeFileSync(out, JSON.stringify(result));
  process.exit(0);
}

// One attempt to connect: the protocol client is made with the socket, before it opens
// (the server's first messages may come with the handshake). Resolves whether it opened.
function attempt() {
  const ws = new WebSocket(url, ["foxglove.sdk.v1", FoxgloveClient.SUPPORTED_SUBPROTOCOL]);
  const client = new FoxgloveClient({ ws });
  client.on("advertise", (list) => {
    for (const c of list) {
      channels.set(c.id, c);
      bySub.set(client.subscribe(c.id), c.topic);
    }
    console.log(`subscribed ${channels.size}`);
    if (stall) {
      // Never read again: what the server sends backs up in the socket's buffers.
      ws._socket.pause();
      setTimeout(() => finish(ws, "stalled 60 s"), 60000);
    }
  });
  client.on("message", (m) => {
    const topic = bySub.get(m.subscriptionId);
    const bytes = new Uint8Array(m.data.buffer, m.data.byteOffset, m.data.byteLength);
    messages.push({ topic, log_time_ns: m.timestamp.toString(), data: decoder.decode(bytes) });
  });
  client.on("serverInfo", (info) => {
    capabilities = info.capabilities ?? [];
  });
  client.on("time", ({ timestamp }) => {
    times.push({ t_ns: timestamp.toString(), before: messages.length });
  });
  client.on("error", () => {});
  return new Promise((resolve) => {
    ws.once("error", () => resolve(false));
    ws.once("open", () => {
      ws.on("close", () => finish(ws, "closed by the server"));
      // A paused socket never completes the closing handshake: its end counts too.
      ws._socket.on("close", () => finish(ws, "socket closed"));
      resolve(true);
    });
  });
}

// The server may not listen yet: try for 30 s.
const until = Date.now() + 30000;
while (!(await attempt())) {
  if (Date.now() > until) {
    console.error(`cannot connect to ${url}`);
    process.exit(1);
  }
  await new Promise((r) => setTimeout(r, 100));
}
