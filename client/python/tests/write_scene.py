"""Writes each scene file given into a fresh (zeroed) SceneSnapshot with
``write_snapshot`` and prints one line per file: the path and the
snapshot's bytes in hex. Used by the Rust test
``python_scene_writer_matches_rust_on_every_scene`` to compare with
``Scene::write_snapshot`` byte for byte."""

import ctypes
import json
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

import reactive_planner as rp  # noqa: E402


def main() -> None:
    stamp, deadline = int(sys.argv[1]), int(sys.argv[2])
    for path in sys.argv[3:]:
        with open(path) as f:
            scene = json.load(f)
        snap = rp.SceneSnapshot()
        rp.write_snapshot(scene, stamp, deadline, snap)
        print(path, ctypes.string_at(ctypes.addressof(snap), ctypes.sizeof(snap)).hex())


if __name__ == "__main__":
    main()
