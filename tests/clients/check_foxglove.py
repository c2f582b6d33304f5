"""Validates every message of a run.mcap's Foxglove channels against Foxglove's official JSON
schemas (npm `@foxglove/schemas` 2.1.0, vendored in viewers/schemas/ by `make foxglove-schemas`)
with Python's `jsonschema`, as Foxglove would read them; checks that each channel carries the
official schema's text; prints the count of messages validated per schema."""
import json
import sys
from collections import Counter
from pathlib import Path

from jsonschema import Draft202012Validator
from mcap.reader import make_reader


def main(run_dir: str, schema_dir: str) -> int:
    official = {}
    for p in sorted(Path(schema_dir).glob("foxglove.*.json")):
        official[p.stem] = (p.read_text(), json.loads(p.read_text()))
    validators = {name: Draft202012Validator(s) for name, (_, s) in official.items()}
    counts = Counter()
    with open(Path(run_dir) / "run.mcap", "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        for schema, channel, message in reader.iter_messages():
            if schema is None or not schema.name.startswith("foxglove."):
                continue
            assert schema.name in official, f"{channel.topic}: no official schema {schema.name}"
            assert json.loads(schema.data) == official[schema.name][1], f"{channel.topic}: {schema.name} is not the official schema"
            value = json.loads(message.data)
            errors = sorted(validators[schema.name].iter_errors(value), key=lambda e: list(e.path))
            if errors:
                e = errors[0]
                print(f"{channel.topic} at {message.log_time} ns: invalid {schema.name}: {e.message} at {list(e.path)}")
                return 1
            counts[schema.name] += 1
    assert counts, "no Foxglove message"
    for name in sorted(counts):
        print(f"{name}: {counts[name]} messages, all valid under the official schema")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], sys.argv[2]))
