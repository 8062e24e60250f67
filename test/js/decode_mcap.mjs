// Decode MCAP files the way the Foxglove app does, and print what was decoded as JSON.
//
// Usage: node decode_mcap.mjs FILE.mcap [...]
//        node decode_mcap.mjs --schemas SCHEMAS.json
//
// Each file is opened with @mcap/core's McapIndexedReader (zstd/lz4 chunks through
// @mcap/support's decompress handlers). For every channel the schema is parsed with
// @foxglove/rosmsg (`ros2: true`) and every message decoded with
// @foxglove/rosmsg2-serialization's MessageReader. Output, one JSON object on stdout:
//   {files: {FILE: {channels: {TOPIC: {schema, schemaEncoding, messageEncoding, count,
//    maxUnreadBytes, messages: [decoded, ...]}}}}}
// where `maxUnreadBytes` is the most bytes a message left undecoded (0-3 are CDR's padding of
// the payload to a multiple of 4). Typed arrays become arrays,
// bigints strings and non-finite numbers the strings "NaN", "Infinity", "-Infinity".
// A schema or message that fails to decode ends the program with exit code 1 and a message
// naming the file, channel and error.
//
// With --schemas, SCHEMAS.json maps type names to ros2msg texts; each is parsed as above and a
// MessageReader built from it; the output maps each name to "ok" or the parser's error.

import { readFile } from "node:fs/promises";

import { parse } from "@foxglove/rosmsg";
import { MessageReader } from "@foxglove/rosmsg2-serialization";
import { McapIndexedReader } from "@mcap/core";
import { loadDecompressHandlers } from "@mcap/support";

function readableOf(bytes) {
  return {
    size: async () => BigInt(bytes.byteLength),
    read: async (offset, length) => bytes.subarray(Number(offset), Number(offset + length)),
  };
}

function plain(value) {
  if (typeof value === "bigint") return value.toString();
  if (typeof value === "number" && !Number.isFinite(value)) return String(value);
  if (ArrayBuffer.isView(value)) return Array.from(value, plain);
  if (Array.isArray(value)) return value.map(plain);
  if (value !== null && typeof value === "object") {
    return Object.fromEntries(Object.entries(value).map(([k, v]) => [k, plain(v)]));
  }
  return value;
}

async function decodeFile(path, decompressHandlers) {
  const bytes = new Uint8Array(await readFile(path));
  const reader = await McapIndexedReader.Initialize({
    readable: readableOf(bytes),
    decompressHandlers,
  });
  const readers = new Map();
  const channels = {};
  for (const channel of reader.channelsById.values()) {
    const schema = reader.schemasById.get(channel.schemaId);
    if (schema === undefined) throw new Error(`${channel.topic}: no schema ${channel.schemaId}`);
    if (schema.encoding !== "ros2msg" || channel.messageEncoding !== "cdr") {
      throw new Error(`${channel.topic}: schema encoding ${schema.encoding}, message ` +
        `encoding ${channel.messageEncoding} (expected ros2msg and cdr)`);
    }
    let definitions;
    try {
      definitions = parse(new TextDecoder().decode(schema.data), { ros2: true });
    } catch (error) {
      throw new Error(`${channel.topic}: schema ${schema.name}: ${error.message}`);
    }
    readers.set(channel.id, new MessageReader(definitions));
    channels[channel.topic] = {
      schema: schema.name,
      schemaEncoding: schema.encoding,
      messageEncoding: channel.messageEncoding,
      count: 0,
      maxUnreadBytes: 0,
      messages: [],
    };
  }
  for await (const message of reader.readMessages({ validateCrcs: true })) {
    const channel = reader.channelsById.get(message.channelId);
    const out = channels[channel.topic];
    const messageReader = readers.get(message.channelId);
    let decoded;
    try {
      decoded = messageReader.readMessage(message.data);
    } catch (error) {
      throw new Error(`${channel.topic}: message ${out.count}: ${error.message}`);
    }
    const unread = message.data.byteLength - messageReader.lastReadByteLength();
    out.maxUnreadBytes = Math.max(out.maxUnreadBytes, unread);
    out.count += 1;
    out.messages.push(plain(decoded));
  }
  return { channels };
}

async function main(paths) {
  const decompressHandlers = await loadDecompressHandlers();
  const files = {};
  for (const path of paths) {
    try {
      files[path] = await decodeFile(path, decompressHandlers);
    } catch (error) {
      process.stderr.write(`${path}: ${error.message}\n`);
      process.exit(1);
    }
  }
  process.stdout.write(JSON.stringify({ files }));
}

function checkSchemas(texts) {
  const out = {};
  for (const [name, text] of Object.entries(texts)) {
    try {
      new MessageReader(parse(text, { ros2: true }));
      out[name] = "ok";
    } catch (error) {
      out[name] = String(error.message);
    }
  }
  return out;
}

const args = process.argv.slice(2);
if (args[0] === "--schemas") {
  const texts = JSON.parse(await readFile(args[1], "utf8"));
  process.stdout.write(JSON.stringify(checkSchemas(texts)));
} else {
  await main(args);
}
