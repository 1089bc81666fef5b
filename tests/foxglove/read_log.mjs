// Read an armcosim log with Foxglove's own libraries (@mcap/core, @foxglove/rosmsg) and print, as
// JSON, what Foxglove Studio would see: each channel's schema parsed as ros2msg, its metadata, the
// number of messages per channel, the first message's fields decoded as CDR, and the metadata records.
import { open } from "node:fs/promises";
import { McapIndexedReader } from "@mcap/core";
import { parse } from "@foxglove/rosmsg";
import decompress from "@foxglove/wasm-lz4";

await decompress.isLoaded;
const fh = await open(process.argv[2], "r");
const readable = {
  size: async () => BigInt((await fh.stat()).size),
  read: async (offset, length) => {
    const buf = new Uint8Array(Number(length));
    await fh.read(buf, 0, Number(length), Number(offset));
    return buf;
  },
};
const reader = await McapIndexedReader.Initialize({
  readable,
  decompressHandlers: { lz4: (buf, size) => decompress(buf, Number(size)) },
});
const out = { channels: {}, metadata: {} };
const definitions = new Map();
for (const [id, ch] of reader.channelsById) {
  const schema = reader.schemasById.get(ch.schemaId);
  const defs = parse(new TextDecoder().decode(schema.data), { ros2: true });
  definitions.set(id, defs[0].definitions);
  out.channels[ch.topic] = {
    schema: schema.name, encoding: schema.encoding, messageEncoding: ch.messageEncoding,
    fields: defs[0].definitions.map((d) => [d.name, d.type]),
    metadata: Object.fromEntries(ch.metadata), messages: 0, first: null,
  };
}
for await (const m of reader.readMessages()) {
  const ch = out.channels[reader.channelsById.get(m.channelId).topic];
  if (ch.messages++ === 0) {  // CDR: a 4-byte encapsulation header, then the float64 fields in order
    const view = new DataView(m.data.buffer, m.data.byteOffset, m.data.byteLength);
    const little = view.getUint8(1) === 1;
    ch.first = { logTime: Number(m.logTime), values: definitions.get(m.channelId).map((d, i) => view.getFloat64(4 + 8 * i, little)) };
  }
}
for await (const md of reader.readMetadata()) out.metadata[md.name] = Object.fromEntries(md.metadata);
console.log(JSON.stringify(out));
await fh.close();
