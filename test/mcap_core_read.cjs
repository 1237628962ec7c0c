// Read an MCAP file with Foxglove's @mcap/core, indexed and streamed, CRCs checked; print counts.
const { McapIndexedReader, McapStreamReader } = require('@mcap/core');
const { decompress } = require('fzstd');
const { readFileSync } = require('fs');

async function main() {
  const bytes = readFileSync(process.argv[2]);
  const decompressHandlers = { zstd: (data, size) => decompress(data, new Uint8Array(Number(size))) };
  const readable = {
    size: async () => BigInt(bytes.length),
    read: async (offset, length) => bytes.subarray(Number(offset), Number(offset + length)),
  };
  const reader = await McapIndexedReader.Initialize({ readable, decompressHandlers });
  const topics = {};
  let indexed = 0;
  for await (const message of reader.readMessages({ validateCrcs: true })) {
    const topic = reader.channelsById.get(message.channelId).topic;
    topics[topic] = (topics[topic] || 0) + 1;
    indexed++;
  }
  const stream = new McapStreamReader({ decompressHandlers, validateCrcs: true });
  stream.append(bytes);
  let streamed = 0;
  for (let record; (record = stream.nextRecord()); ) {
    if (record.type === 'Message') streamed++;
  }
  if (!stream.done()) throw new Error('the stream reader did not reach the end');
  console.log(JSON.stringify({ indexed, streamed, profile: reader.header.profile, topics }));
}

main().catch((error) => { console.error(error.message); process.exit(1); });
