"""Write each shipped model's config beside its weights: src/tdatrack/weights/NAME.yaml holds
what NAME.pt records (the network and the tracking settings, each with its purpose), so the
values can be read without loading the checkpoint. tests/test_track_config.py checks that
the files are what this script writes from the checkpoints.

    python benchmarks/write_weights_yaml.py [--check]
"""

from __future__ import annotations

import argparse
import sys

from tdatrack.config import to_yaml, yaml_section
from tdatrack.models.checkpoint import checkpoint_format, load_checkpoint
from tdatrack.models.nanotrack import FORMAT as NANOTRACK_FORMAT
from tdatrack.models.nanotrack import read_nanotrack
from tdatrack.models.tdanano import FORMAT as TDANANO_FORMAT
from tdatrack.models.tdanano import TDANanoConfig, read_tdanano
from tdatrack.models.zoo import shipped_models
from tdatrack.tracking.nano_tracker import NanoTrackConfig


def render(name: str) -> str:
    """The YAML text for the shipped model ``name``."""
    path = shipped_models()[name]
    head = (f"# {name}: the config {path.name} records (written by benchmarks/write_weights_yaml.py; the\n"
            f"# checkpoint is what the tracker reads). `tdatrack info {name}` shows it with its provenance.\n")
    fmt = checkpoint_format(path)
    if fmt == NANOTRACK_FORMAT:  # NanoTrack v2: the tracker's settings only (its network is fixed)
        _, config, _ = read_nanotrack(path)
        return head + yaml_section("track", to_yaml(NanoTrackConfig.from_dict(config, str(path))))
    if fmt == TDANANO_FORMAT:  # TDA-Nano: its temporal parts, then the tracker's settings
        _, info = read_tdanano(path)
        model = TDANanoConfig.from_dict(info.get("model", {}), str(path))
        track = NanoTrackConfig.from_dict(info.get("config", {}), str(path))
        return head + yaml_section("model", to_yaml(model)) + yaml_section("track", to_yaml(track))
    _, config, _ = load_checkpoint(path)
    return head + to_yaml(config)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--check", action="store_true", help="only report the files that differ; exit 1 if any")
    args = p.parse_args(argv)
    stale = []
    for name, path in shipped_models().items():
        target, text = path.with_suffix(".yaml"), render(name)
        if target.is_file() and target.read_text() == text:
            continue
        stale.append(target)
        if not args.check:
            target.write_text(text)
            print(f"wrote {target}")
    if args.check and stale:
        print("out of date: " + ", ".join(map(str, stale)), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
