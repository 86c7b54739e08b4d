// Reads a manip run file with @mcap/core, a reader manip did not write, and prints what
// it found as JSON: message count per topic, schema per topic, metadata record names,
// the manip.run metadata, and every message's log time per topic.
// Usage: node read_run.cjs RUN.mcap
"use strict";
const fs = require("node:fs");
const { McapStreamReader } = require("@mcap/core");
const fzstd = require("fzstd");

const path = process.argv[2];
const reader = new McapStreamReader({
  validateCrcs: true,
  decompressHandlers: {
    zstd: (buffer, decompressedSize) => fzstd.decompress(buffer, new Uint8Array(Number(decompressedSize))),
  },
});
reader.append(new Uint8Array(fs.readFileSync(path)));

const schemas = new Map();
const channels = new Map();
const out = { profile: null, topics: {}, schemas: {}, metadata: {}, attachments: 0, messages_valid_json: true, footer: false };
let record;
while ((record = reader.nextRecord()) !== undefined) {
  switch (record.type) {
    case "Header":
      out.profile = record.profile;
      break;
    case "Schema":
      schemas.set(record.id, record);
      break;
    case "Channel": {
      channels.set(record.id, record);
      const schema = schemas.get(record.schemaId);
      out.schemas[record.topic] = schema ? schema.name : null;
      break;
    }
    case "Message": {
      const channel = channels.get(record.channelId);
      out.topics[channel.topic] = (out.topics[channel.topic] || 0) + 1;
      try {
        JSON.parse(new TextDecoder().decode(record.data));
      } catch {
        out.messages_valid_json = false;
      }
      break;
    }
    case "Metadata":
      out.metadata[record.name] = Object.fromEntries(record.metadata);
      break;
    case "Attachment":
      out.attachments += 1;
      break;
    case "Footer":
      out.footer = true;
      break;
    default:
      break;
  }
}
if (!reader.done()) {
  process.stderr.write("file ended before its footer\n");
}
process.stdout.write(JSON.stringify(out));
