"""Read an MCAP file with the independent `mcap` package (PyPI) and print,
as JSON, its profile, library and per channel the topic, message
encoding, schema name and encoding, and message count (from the
messages themselves, not only the summary); then decode the last `/map`
message with `mcap-protobuf-support` (the schema embedded in the file)
and give its size, cell size, origin and the count of each cell value."""
import json
import sys

from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory


def main(path):
    with open(path, "rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        summary = reader.get_summary()
        counts = {}
        first_last = {}
        for schema, channel, message in reader.iter_messages():
            counts[channel.id] = counts.get(channel.id, 0) + 1
            t = first_last.setdefault(channel.id, [message.log_time, message.log_time])
            t[1] = message.log_time
        channels = {}
        for cid, ch in summary.channels.items():
            schema = summary.schemas.get(ch.schema_id)
            channels[ch.topic] = {
                "message_encoding": ch.message_encoding,
                "schema": schema.name if schema else None,
                "schema_encoding": schema.encoding if schema else None,
                "schema_bytes": len(schema.data) if schema else 0,
                "messages": counts.get(cid, 0),
                "summary_count": summary.statistics.channel_message_counts.get(cid, 0) if summary.statistics else None,
                "span_ns": (first_last[cid][1] - first_last[cid][0]) if cid in first_last else 0,
            }
    last_map = None
    with open(path, "rb") as f:
        for _schema, _channel, _message, grid in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(topics=["/map"]):
            last_map = grid
    decoded = None
    if last_map is not None:
        values = {}
        for b in last_map.data:
            v = b - 256 if b > 127 else b
            values[str(v)] = values.get(str(v), 0) + 1
        decoded = {
            "column_count": last_map.column_count,
            "rows": len(last_map.data) // max(1, last_map.row_stride),
            "cell_size": [last_map.cell_size.x, last_map.cell_size.y],
            "origin": [last_map.pose.position.x, last_map.pose.position.y],
            "frame_id": last_map.frame_id,
            "fields": [(fd.name, fd.offset, fd.type) for fd in last_map.fields],
            "values": values,
        }
    print(json.dumps({"profile": header.profile, "library": header.library, "channels": channels, "last_map": decoded}))


if __name__ == "__main__":
    main(sys.argv[1])
