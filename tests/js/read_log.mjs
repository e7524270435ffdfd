// Reads an MCAP log the way the Foxglove app does, with Foxglove's own libraries: @mcap/core's
// stream reader (chunk CRCs checked, LZ4/zstd by Foxglove's wasm decoders), each channel's schema
// parsed as the app's channel parser parses it (protobuf: protobufjs from the FileDescriptorSet;
// ros2msg: @foxglove/rosmsg, decoded by @foxglove/rosmsg2-serialization), every message decoded.
// Prints one JSON object: per topic, the schema, the message count and the first message.
import { readFileSync } from "node:fs";
import { McapStreamReader } from "@mcap/core";
import protobufjs from "protobufjs";
import descriptor from "protobufjs/ext/descriptor/index.js";
import { parse as parseRosMsg } from "@foxglove/rosmsg";
import { MessageReader } from "@foxglove/rosmsg2-serialization";
import lz4 from "@foxglove/wasm-lz4";
import zstd from "@foxglove/wasm-zstd";

function parseChannel(channel, schema) {
  if (channel.messageEncoding === "protobuf") {
    if (schema.encoding !== "protobuf") throw new Error(`${channel.topic}: protobuf message, schema ${schema.encoding}`);
    const root = protobufjs.Root.fromDescriptor(descriptor.FileDescriptorSet.decode(schema.data));
    const type = root.lookupType(schema.name);
    return (data) => type.toObject(type.decode(data), { defaults: true, longs: Number, enums: String });
  }
  if (channel.messageEncoding === "cdr") {
    if (schema.encoding !== "ros2msg") throw new Error(`${channel.topic}: cdr message, schema ${schema.encoding}`);
    const reader = new MessageReader(parseRosMsg(new TextDecoder().decode(schema.data), { ros2: true }));
    return (data) => reader.readMessage(data);
  }
  throw new Error(`${channel.topic}: message encoding ${channel.messageEncoding} is not one Foxglove reads here`);
}

await lz4.isLoaded;
await zstd.isLoaded;
const reader = new McapStreamReader({
  validateCrcs: true,
  decompressHandlers: { lz4: (data, size) => lz4(data, Number(size)), zstd: (data, size) => zstd.decompress(data, Number(size)) },
});
reader.append(readFileSync(process.argv[2]));
const schemas = new Map(), channels = new Map(), topics = {};
let metadata = {}, footer = false;
for (let record; (record = reader.nextRecord()); ) {
  if (record.type === "Schema") schemas.set(record.id, record);
  else if (record.type === "Channel" && !channels.has(record.id)) {  // repeated in the summary section
    const schema = schemas.get(record.schemaId);
    channels.set(record.id, { channel: record, decode: parseChannel(record, schema) });
    topics[record.topic] = { schema: schema.name, encoding: record.messageEncoding, count: 0 };
  } else if (record.type === "Message") {
    const { channel, decode } = channels.get(record.channelId);
    const decoded = decode(record.data);
    const entry = topics[channel.topic];
    if (entry.count++ === 0) entry.first = decoded;
  } else if (record.type === "Metadata") {
    metadata[record.name] = Object.fromEntries(record.metadata);
  } else if (record.type === "Footer") footer = true;
}
console.log(JSON.stringify({ footer, topics, metadata }, (k, v) => (typeof v === "bigint" ? Number(v) : v)));
