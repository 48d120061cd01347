#!/usr/bin/env python3
"""Loads an episode dataset with habitat-lab's own dataset classes and prints what they read.

Usage: read_habitat_dataset.py objectnav|imagenav FILE.json.gz [--scenes-dir DIR]

The file is read twice: by the task's class directly (ObjectNavDatasetV1 for ObjectNav;
PointNavDatasetV1 for ImageNav, the dataset type habitat-lab's ImageNav configs read), with
`from_json` as habitat's own `_load_from_file` calls it, and through `habitat.make_dataset` with the
dataset section of habitat-lab's own benchmark config for the task (objectnav_hm3d.yaml: type
ObjectNav-v1; imagenav_gibson.yaml: type PointNav-v1), pointed at the file. Prints JSON to stdout:
per loader, the episodes as habitat holds them. Exits 1 with the exception on stderr if either
loader fails.

habitat-sim is not on PyPI; where it is not installed, the import-only stand-ins in
habitat_stubs/ are put on sys.path (after everything else, so any real module still wins).
Install habitat-lab with scripts/habitat-requirements.txt.
"""

import argparse
import gzip
import importlib.util
import json
import os
import sys

STUBS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "habitat_stubs")
# habitat-lab's own benchmark configs for the tasks; their dataset types are ObjectNav-v1 and
# PointNav-v1, and make_dataset is given their `habitat.dataset` with the file's path.
BENCHMARKS = {
    "objectnav": "benchmark/nav/objectnav/objectnav_hm3d.yaml",
    "imagenav": "benchmark/nav/imagenav/imagenav_gibson.yaml",
}


def episode_summary(task, ep):
    out = {
        "episode_id": ep.episode_id,
        "scene_id": ep.scene_id,
        "start_position": ep.start_position,
        "start_rotation": ep.start_rotation,
    }
    if task == "objectnav":
        out["object_category"] = ep.object_category
        out["goals_key"] = ep.goals_key
    out["num_goals"] = len(ep.goals)
    out["goal_positions"] = [g.position for g in ep.goals]
    if task == "objectnav":
        out["goal_view_points"] = [len(g.view_points or []) for g in ep.goals]
        out["goal_view_point_ious"] = [[v.iou for v in g.view_points or []] for g in ep.goals]
    out["info"] = ep.info
    return out


def dataset_summary(task, dataset):
    out = {"class": type(dataset).__name__, "num_episodes": len(dataset.episodes)}
    if task == "objectnav":
        out["category_to_task_category_id"] = dataset.category_to_task_category_id
        out["category_to_scene_annotation_category_id"] = (
            dataset.category_to_scene_annotation_category_id
        )
    out["episodes"] = [episode_summary(task, ep) for ep in dataset.episodes]
    return out


def load(task, path, scenes_dir):
    import habitat
    from habitat.datasets.object_nav.object_nav_dataset import ObjectNavDatasetV1
    from habitat.datasets.pointnav.pointnav_dataset import PointNavDatasetV1

    results = {}
    stage = "from_json"
    try:
        dataset = (ObjectNavDatasetV1 if task == "objectnav" else PointNavDatasetV1)()
        with gzip.open(path, "rt") as f:
            dataset.from_json(f.read(), scenes_dir=scenes_dir)
        results[stage] = dataset_summary(task, dataset)

        stage = "make_dataset"
        config = habitat.get_config(BENCHMARKS[task])
        with habitat.config.read_write(config):
            ds_config = config.habitat.dataset
            ds_config.split = os.path.basename(path).split(".")[0]
            # data_path is str.format-ed with the split: escape any braces in the path.
            ds_config.data_path = path.replace("{", "{{").replace("}", "}}")
            # The config always has a scenes_dir; "" leaves scene ids as they are.
            ds_config.scenes_dir = scenes_dir if scenes_dir is not None else ""
        dataset = habitat.make_dataset(id_dataset=ds_config.type, config=ds_config)
        results[stage] = dict(dataset_type=ds_config.type, **dataset_summary(task, dataset))
    except Exception as e:
        raise RuntimeError(f"{stage}: {type(e).__name__}: {e}") from e
    return results


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("task", choices=sorted(BENCHMARKS))
    parser.add_argument("file")
    parser.add_argument("--scenes-dir", default=None)
    args = parser.parse_args()
    if importlib.util.find_spec("habitat_sim") is None:
        sys.path.append(STUBS)
    try:
        results = load(args.task, args.file, args.scenes_dir)
    except Exception as e:
        print(f"{args.file}: {e}", file=sys.stderr)
        return 1
    out = {"task": args.task, "file": args.file, "loaders": results}
    json.dump(out, sys.stdout, indent=1, default=lambda x: x.tolist())
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
