"""Reads a run.mcap of the twin with the official `mcap` Python package, as a user would, with
CRC validation, and checks its channels, schemas and message counts against events_*.json."""
import json
import sys
from pathlib import Path

from mcap.reader import make_reader


def main(run_dir: str) -> int:
    d = Path(run_dir)
    with open(d / "run.mcap", "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        header = reader.get_header()
        assert header.library == "lifelong-twin events", header.library
        summary = reader.get_summary()
        topics = {c.topic: c for c in summary.channels.values()}
        twin = {"/st/events", "/so/events", "/st/sweeps", "/so/sweeps"}
        foxglove = {
            "/st/robot": "foxglove.PoseInFrame", "/so/robot": "foxglove.PoseInFrame", "/tf": "foxglove.FrameTransform",
            "/log": "foxglove.Log", "/st/map": "foxglove.VoxelGrid", "/so/map": "foxglove.VoxelGrid",
            "/st/reachability": "foxglove.Grid", "/so/reachability": "foxglove.Grid",
            "/st/cloud": "foxglove.PointCloud", "/so/cloud": "foxglove.PointCloud",
            "/st/gain": "foxglove.Grid", "/so/gain": "foxglove.Grid",
        }
        assert set(topics) == twin | set(foxglove), sorted(topics)
        for t, name in foxglove.items():
            schema = summary.schemas[topics[t].schema_id]
            assert (schema.name, schema.encoding, topics[t].message_encoding) == (name, "jsonschema", "json"), (t, schema.name)
        for t, c in topics.items():
            if t in foxglove:
                continue
            if t.endswith("/events"):
                schema = summary.schemas[c.schema_id]
                assert (schema.name, schema.encoding, c.message_encoding) == ("twin.Event", "jsonschema", "json"), schema
                json.loads(schema.data)
            else:
                assert (c.schema_id, c.message_encoding) == (0, "twin.sweep.v2"), c
        counts = {t: 0 for t in topics}
        last = -1
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            counts[channel.topic] += 1
            if channel.topic in foxglove:
                json.loads(message.data)
            elif channel.topic.endswith("/events"):
                event = json.loads(message.data)
                assert message.log_time == event["time"] * 1_000_000, (message.log_time, event)
            else:
                assert message.data[:4] == b"TWSW", message.data[:4]
            assert message.log_time >= last
            last = message.log_time
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
        assert metadata["twin"]["events_version"] == "2", metadata
    for strategy in ("st", "so"):
        events = json.loads((d / f"events_{strategy}.json").read_text())
        assert counts[f"/{strategy}/events"] == len(events), (strategy, counts, len(events))
        updates = sum(1 for e in events if e["event"] == "map_updated")
        assert counts[f"/{strategy}/sweeps"] == updates, (strategy, counts, updates)
        # One point cloud a sweep, one scene a digest, one grid a plan.
        assert counts[f"/{strategy}/cloud"] == updates, (strategy, counts, updates)
        digests = sum(1 for e in events if e["event"] == "map_digest")
        assert counts[f"/{strategy}/map"] == digests, (strategy, counts, digests)
        plans = sum(1 for e in events if e["event"] == "plan_made")
        assert counts[f"/{strategy}/reachability"] == plans, (strategy, counts, plans)
        assert counts[f"/{strategy}/gain"] == plans, (strategy, counts, plans)
    print(f"run.mcap: {sum(counts.values())} messages on {len(topics)} channels, CRCs valid, schemas and counts as expected")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
