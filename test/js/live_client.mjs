// A Foxglove viewer for the tests: Foxglove's own WebSocket client (@foxglove/ws-protocol)
// subscribes to every advertised channel and decodes each message as the app does: ROS 2 CDR
// with the channel's ros2msg schema (@foxglove/rosmsg + @foxglove/rosmsg2-serialization), JSON
// for JSON channels. It retries the connection until the server is up, and when the server
// goes away (or after TIMEOUT_S) prints one JSON report on stdout and exits.
//
//   node live_client.mjs ws://127.0.0.1:8765 TIMEOUT_S
import rosmsg from "@foxglove/rosmsg";
import serialization from "@foxglove/rosmsg2-serialization";
import wsProtocol from "@foxglove/ws-protocol";
import WebSocket from "ws";

const { parse } = rosmsg;
const { MessageReader } = serialization;
const { FoxgloveClient } = wsProtocol;

const [url, timeoutText] = process.argv.slice(2);
const deadline = Date.now() + 1000 * Number(timeoutText || 120);
const SUBPROTOCOLS = ["foxglove.sdk.v1", FoxgloveClient.SUPPORTED_SUBPROTOCOL];

const channels = {}; // topic -> advertised channel
const counts = {}; // topic -> messages decoded
const errors = {}; // topic -> decode errors (first message)
const first = {}; // topic -> first decoded message
const last = {}; // topic -> last decoded message
const results = []; // decoded TrialResults: [topic, trial_id, attempt, outcome]
const commands = []; // decoded TrialCommands: [topic, trial_id, attempt]
const summaries = []; // every summary message
let serverInfo = null;
let connected = false;

function plain(value) {
  return JSON.parse(JSON.stringify(value, (_, v) => (typeof v === "bigint" ? Number(v) : v)));
}

let reported = false;

function report(reason) {
  if (reported) {
    return;
  }
  reported = true;
  const text = JSON.stringify({
    reason, serverInfo, channels, counts, errors, first, last, results, commands, summaries,
  }) + "\n";
  // Exit once all of it is written: a pipe takes it in pieces.
  process.stdout.write(text, () => process.exit(0));
}

function connect() {
  if (Date.now() > deadline) {
    report(connected ? "timeout" : "never connected");
  }
  const ws = new WebSocket(url, SUBPROTOCOLS);
  const client = new FoxgloveClient({ ws });
  const readers = new Map(); // subscription id -> [topic, decode]
  client.on("error", () => {});
  client.on("serverInfo", (info) => { serverInfo = info; connected = true; });
  client.on("advertise", (advertised) => {
    for (const channel of advertised) {
      channels[channel.topic] = channel;
      let decode;
      if (channel.encoding === "cdr" && channel.schemaEncoding === "ros2msg") {
        try {
          const reader = new MessageReader(parse(channel.schema, { ros2: true }));
          decode = (data) => reader.readMessage(data);
        } catch (error) { // a schema the app could not parse: each message an error
          decode = () => { throw error; };
        }
      } else if (channel.encoding === "json") {
        decode = (data) => JSON.parse(new TextDecoder().decode(data));
      } else {
        decode = () => { throw new Error(`cannot decode ${channel.encoding}`); };
      }
      readers.set(client.subscribe(channel.id), [channel.topic, decode]);
    }
  });
  client.on("message", ({ subscriptionId, data }) => {
    const [topic, decode] = readers.get(subscriptionId);
    let message;
    try {
      message = plain(decode(data));
    } catch (error) {
      errors[topic] = errors[topic] ?? String(error);
      return;
    }
    counts[topic] = (counts[topic] ?? 0) + 1;
    first[topic] = first[topic] ?? message;
    last[topic] = message;
    const schema = channels[topic].schemaName;
    if (schema === "pegimp_msgs/msg/TrialResult") {
      results.push([topic, message.trial_id, message.attempt, message.outcome]);
    } else if (schema === "pegimp_msgs/msg/TrialCommand") {
      commands.push([topic, message.trial_id, message.attempt]);
    } else if (channels[topic].encoding === "json") {
      summaries.push(message);
    }
  });
  client.on("close", () => {
    if (connected) {
      report("server closed");
    }
    setTimeout(connect, 100);
  });
}

setTimeout(() => report(connected ? "timeout" : "never connected"), deadline - Date.now());
connect();
