"""Read an MCAP file with the independent `mcap` package (PyPI) and print,
as JSON, its profile, library and per channel the topic, message
encoding, schema name and encoding, and message count (from the
messages themselves, not only the summary); then decode the last `/map`
message with `mcap-protobuf-support` (the schema embedded in the file)
and give its size, cell size, origin and the count of each cell value;
the same of the last `/map/predicted`; and of the `/plan` messages the
most routes, route points and tour stops one of them carries."""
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
    last = {}
    plan = {"routes": 0, "route_points": 0, "stops": 0}
    with open(path, "rb") as f:
        topics = ["/map", "/map/predicted", "/plan"]
        for _schema, channel, _message, msg in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(topics=topics):
            if channel.topic == "/plan":
                # an entity's first line is its route when it has one (thicker than the tour's)
                routes = [e.lines[0] for e in msg.entities if e.lines and e.lines[0].thickness > 0.1]
                plan["routes"] = max(plan["routes"], len(routes))
                plan["route_points"] = max([plan["route_points"]] + [len(r.points) for r in routes])
                plan["stops"] = max([plan["stops"]] + [len(e.spheres) for e in msg.entities])
            else:
                last[channel.topic] = msg
    print(json.dumps({
        "profile": header.profile,
        "library": header.library,
        "channels": channels,
        "last_map": grid_summary(last.get("/map")),
        "last_predicted": grid_summary(last.get("/map/predicted")),
        "plan": plan,
    }))


def grid_summary(grid):
    """Size, cell size, origin, frame, fields and value counts of a decoded foxglove.Grid."""
    if grid is None:
        return None
    values = {}
    for b in grid.data:
        v = b - 256 if b > 127 else b
        values[str(v)] = values.get(str(v), 0) + 1
    return {
        "column_count": grid.column_count,
        "rows": len(grid.data) // max(1, grid.row_stride),
        "cell_size": [grid.cell_size.x, grid.cell_size.y],
        "origin": [grid.pose.position.x, grid.pose.position.y],
        "frame_id": grid.frame_id,
        "fields": [(fd.name, fd.offset, fd.type) for fd in grid.fields],
        "values": values,
    }


if __name__ == "__main__":
    main(sys.argv[1])
