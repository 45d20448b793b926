// Reads an MCAP file with Foxglove's @mcap/core twice, by its index (McapIndexedReader, as the
// Foxglove app opens a file) and as a stream (McapStreamReader), CRCs checked by both, and prints
// per topic what each saw as JSON: {indexed: {topic: {count, first, last, bytes}}, stream: ...}.
import { open } from "node:fs/promises";
import { readFile } from "node:fs/promises";
import { McapIndexedReader, McapStreamReader } from "@mcap/core";
import { decompress } from "fzstd";

const decompressHandlers = {
  zstd: (data, size) => decompress(data, new Uint8Array(Number(size))),
};

function tally(out, topic, message) {
  const t = (out[topic] ??= { count: 0, first: null, last: null, bytes: 0 });
  t.count += 1;
  t.first ??= message.logTime.toString();
  t.last = message.logTime.toString();
  t.bytes += message.data.byteLength;
}

async function indexed(path) {
  const handle = await open(path, "r");
  try {
    const readable = {
      size: async () => BigInt((await handle.stat()).size),
      read: async (offset, length) => {
        const buffer = new Uint8Array(Number(length));
        await handle.read(buffer, 0, Number(length), Number(offset));
        return buffer;
      },
    };
    const reader = await McapIndexedReader.Initialize({ readable, decompressHandlers });
    const out = {};
    for await (const message of reader.readMessages({ validateCrcs: true })) {
      tally(out, reader.channelsById.get(message.channelId).topic, message);
    }
    const stats = reader.statistics;
    return {
      topics: out,
      statistics: stats && {
        messageCount: stats.messageCount.toString(),
        messageStartTime: stats.messageStartTime.toString(),
        messageEndTime: stats.messageEndTime.toString(),
        chunkCount: stats.chunkCount,
      },
      chunkIndexes: reader.chunkIndexes.length,
    };
  } finally {
    await handle.close();
  }
}

async function stream(path) {
  const reader = new McapStreamReader({ decompressHandlers, validateCrcs: true });
  reader.append(await readFile(path));
  const topics = new Map();
  const out = {};
  let record;
  let done = false;
  while ((record = reader.nextRecord())) {
    if (record.type === "Channel") topics.set(record.id, record.topic);
    else if (record.type === "Message") tally(out, topics.get(record.channelId), record);
    else if (record.type === "Footer") done = true;
  }
  return { topics: out, complete: done && reader.done() };
}

const path = process.argv[2];
const result = {};
try {
  result.indexed = await indexed(path);
} catch (err) {
  result.indexed = { error: String(err && err.message ? err.message : err) };
}
try {
  result.stream = await stream(path);
} catch (err) {
  result.stream = { error: String(err && err.message ? err.message : err) };
}
process.stdout.write(JSON.stringify(result) + "\n");
