"""pycolmap (COLMAP 4.x) adapter of the benchmark: one dataset folder in, one COLMAP model out.

Called by `bench` (bench/src/run/methods.rs) as `python pycolmap_adapter.py CONFIG.json`; the config
names the dataset, the work and output folders and the settings. It writes the model (binary, in
the world frame after alignment to the GNSS priors) into `out`, and `stages.json` (wall seconds per
stage, counts) into `work`. Every failure is an exception with a message, which bench turns into a
failure row.

Runs repeat, as far as pycolmap lets them. Left to itself it does not: its extraction threads
write the images in the order they finish (image ids, hence pair order), its RANSACs seed
themselves from the clock (random_seed = -1 in every nested options struct), and its incremental
mapper's threads change the model even from the same database: repetitive-texture ci registered
4, 6, 10, 11 or 13 of 24 images from run to run, checker-room ci failed or made a model of 2. So
the images enter the database in name order first, every random_seed is the job's, and the
incremental mapper runs on one thread (no slower on uas-seed ci: mapping 1.55 and 1.43 s
against 1.49 and 1.61 s on two threads, alternated); two fresh runs of the ci suite then
registered as many images in every row. The global mapper keeps its threads: on one, its
mapping of repetitive-texture standard took 97 s against 45 s on two (the previous committed
run), and its registration had not varied. What still varies is FAISS, COLMAP 4's CPU matcher
(a few matches per pair from run to run; its exact brute-force matcher repeats but matched 4x
slower on ci) and the global mapper's threads: camera-centre RMSEs differ in the second or
third digit, which is why bench's regression check does not hold pycolmap rows to accuracy
tolerances.
"""

import json
import os
import sys
import time

import numpy as np
import pycolmap


IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg", ".tif", ".tiff")


def seed_everything(options, seed):
    """Set `random_seed` on an options struct and every options struct nested in it."""
    for name in dir(options):
        if name.startswith("_"):
            continue
        try:
            value = getattr(options, name)
        except Exception:
            continue
        if name == "random_seed":
            setattr(options, name, seed)
        elif type(value).__module__.startswith("pycolmap") and hasattr(value, "summary"):
            seed_everything(value, seed)


def main(config_path):
    cfg = json.load(open(config_path))
    dataset, work, out = cfg["dataset"], cfg["work"], cfg["out"]
    images = os.path.join(dataset, "images")
    db_path = os.path.join(work, "database.db")
    stages = {"seconds": {}, "pycolmap_version": pycolmap.__version__}
    seed = int(cfg["seed"])
    pycolmap.set_random_seed(seed)

    def timed(name, f):
        t = time.perf_counter()
        r = f()
        stages["seconds"][name] = stages["seconds"].get(name, 0.0) + time.perf_counter() - t
        return r

    reader = pycolmap.ImageReaderOptions()
    reader.camera_model = cfg["camera_model"]
    reader.camera_params = cfg["camera_params"]
    extraction = pycolmap.FeatureExtractionOptions()
    extraction.use_gpu = False
    extraction.max_image_size = int(cfg["max_image_size"])
    extraction.sift.max_num_features = int(cfg["max_num_features"])
    extraction.sift.first_octave = int(cfg["first_octave"])
    # The images enter the database in name order (image ids in name order) before the
    # extraction threads, which would write them in the order they finish.
    with pycolmap.Database.open(db_path):
        pass
    names = sorted(n for n in os.listdir(images) if n.lower().endswith(IMAGE_EXTENSIONS))
    timed(
        "features",
        lambda: pycolmap.import_images(
            db_path,
            images,
            camera_mode=pycolmap.CameraMode.SINGLE,
            image_names=names,
            options=reader,
        ),
    )
    timed(
        "features",
        lambda: pycolmap.extract_features(
            db_path,
            images,
            camera_mode=pycolmap.CameraMode.SINGLE,
            reader_options=reader,
            extraction_options=extraction,
            device=pycolmap.Device.cpu,
        ),
    )

    # GNSS priors as COLMAP pose priors (local Cartesian frame, metres), as bench's dataset
    # reader checked them. A scene without GNSS (a turntable) has none: matched exhaustively,
    # not aligned.
    gnss = {name: xyz for name, xyz, _ in cfg.get("gnss", [])}
    stated = {name: s for name, _, s in cfg.get("gnss", []) if s}

    # Position priors at the accuracy the GNSS file states per image (horizontal, vertical),
    # else at the preset's sigma; none when the preset asks for none.
    sigma = cfg.get("prior_position_sigma_m")

    def write_priors():
        with pycolmap.Database.open(db_path) as db:
            for image in db.read_all_images():
                if image.name in gnss:
                    prior = pycolmap.PosePrior()
                    prior.position = np.array(gnss[image.name], dtype=np.float64)
                    prior.coordinate_system = pycolmap.PosePriorCoordinateSystem.CARTESIAN
                    if sigma:
                        xy, z = stated.get(image.name, (sigma, sigma))
                        prior.position_covariance = np.diag([xy**2, xy**2, z**2])
                    prior.corr_data_id = image.data_id
                    db.write_pose_prior(prior)

    timed("matching", write_priors)

    matching = pycolmap.FeatureMatchingOptions()
    matching.use_gpu = False
    verification = pycolmap.TwoViewGeometryOptions()
    seed_everything(verification, seed)
    if cfg["matcher"] == "exhaustive" or not gnss:
        timed(
            "matching",
            lambda: pycolmap.match_exhaustive(
                db_path,
                matching_options=matching,
                verification_options=verification,
                device=pycolmap.Device.cpu,
            ),
        )
    else:
        pairing = pycolmap.SpatialPairingOptions()
        pairing.max_num_neighbors = int(cfg["spatial_neighbors"])
        pairing.max_distance = 1e9
        pairing.ignore_z = False
        timed(
            "matching",
            lambda: pycolmap.match_spatial(
                db_path,
                matching_options=matching,
                pairing_options=pairing,
                verification_options=verification,
                device=pycolmap.Device.cpu,
            ),
        )

    sparse = os.path.join(work, "sparse")
    os.makedirs(sparse, exist_ok=True)
    if cfg["mapper"] == "global":
        options = pycolmap.GlobalPipelineOptions()
        seed_everything(options, seed)
        models = timed(
            "mapping", lambda: pycolmap.global_mapping(db_path, images, sparse, options)
        )
    else:
        options = pycolmap.IncrementalPipelineOptions()
        seed_everything(options, seed)
        options.num_threads = 1
        # GNSS positions as priors in the bundle adjustments (COLMAP 4's pose-prior mapping).
        options.use_prior_position = bool(sigma) and bool(gnss)
        models = timed(
            "mapping", lambda: pycolmap.incremental_mapping(db_path, images, sparse, options)
        )
    if not models:
        raise RuntimeError("the mapper made no model (too few verified matches or no initial pair)")
    sizes = sorted((m.num_reg_images() for m in models.values()), reverse=True)
    stages["models"] = sizes
    model = max(models.values(), key=lambda m: (m.num_reg_images(), m.num_points3D()))

    # Georegistration: Sim3 from the model's camera centres to the GNSS priors, robustly.
    def align():
        names = [im.name for im in model.images.values() if im.name in gnss]
        if len(names) < 3:
            return False
        ransac = pycolmap.RANSACOptions()
        ransac.max_error = float(cfg["alignment_max_error_m"])
        sim3 = pycolmap.align_reconstruction_to_locations(
            model, names, np.array([gnss[n] for n in names]), 3, ransac
        )
        if sim3 is None:
            return False
        model.transform(sim3)
        return True

    stages["georegistered"] = bool(timed("adjustment", align))
    stages["registered"] = model.num_reg_images()
    stages["points"] = model.num_points3D()
    os.makedirs(out, exist_ok=True)
    model.write_binary(out)
    with open(os.path.join(work, "stages.json"), "w") as f:
        json.dump(stages, f, indent=1)


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: pycolmap_adapter.py CONFIG.json")
    main(sys.argv[1])
