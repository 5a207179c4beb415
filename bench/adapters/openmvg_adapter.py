"""openmvg-rs adapter of the benchmark: one dataset's images in, one COLMAP text model out.

Called by `bench` (bench/src/run/openmvg.rs) as `python openmvg_adapter.py CONFIG.json`; the
config names the image folder, the camera matrix file bench wrote from the nominal camera, the
engine, the feature extractor and the seed. It writes the model (COLMAP text, in openmvg-rs's
own frame: bench georegisters it) under `out/sparse/0/`, and `stages.json` (wall seconds,
counts) into `work`. Every failure is an exception with a message, which bench turns into a
failure row.

openmvg-rs is deterministic at any thread count for the same inputs and seed, so nothing here
pins threads or orders images.
"""

import json
import os
import sys
import time

import openmvg_rs


def main(config_path):
    cfg = json.load(open(config_path))
    stages = {"seconds": {}, "openmvg_rs_version": openmvg_rs.__version__}
    t = time.perf_counter()
    scene = openmvg_rs.reconstruct(
        cfg["images"],
        engine=cfg["engine"],
        extraction_method=cfg["extraction_method"],
        seed=int(cfg["seed"]),
        intrinsics=cfg["intrinsics"],
        progress=False,
    )
    stages["seconds"]["reconstruct"] = time.perf_counter() - t
    stages["registered"] = scene.num_registered_images
    stages["points"] = scene.num_points
    stages["intrinsics_mode"] = scene.intrinsics_mode
    scene.write_colmap(cfg["out"])
    with open(os.path.join(cfg["work"], "stages.json"), "w") as f:
        json.dump(stages, f, indent=1)


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: openmvg_adapter.py CONFIG.json")
    try:
        main(sys.argv[1])
    except openmvg_rs.OpenMVGError as e:
        # openmvg-rs's own failures (no verified pair, no initial pair) as one line, the row's
        # reason; anything else keeps its traceback.
        sys.exit(f"openmvg-rs: {type(e).__name__}: {e}")
