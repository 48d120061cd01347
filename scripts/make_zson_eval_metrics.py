#!/usr/bin/env python3
"""Write an `eval_metrics.json` exactly as ZSON's own trainer writes it.

ZSON (Majumdar et al. 2022; github.com/gunagg/zson at d602c9b8455902c92d83ca816fc1d92f1592ac2a,
"First commit"; the next trainer change, a0415137, deleted this code again) writes it from
`zson/trainer.py::ZSONTrainer._eval_checkpoint` when `EVAL.episodes_eval_data=True`:

  34-36    write_json(data, path): file.write(json.dumps(data))  (default options:
           one line, no indent, keys unsorted, NaN/Infinity as bare tokens)
  39-42    get_episode_json(episode, trajectory): attr.asdict(episode) + ["trajectory"]
  117-122  METRICS_BLACKLIST = {top_down_map, collisions.is_collision,
           agent_position, agent_rotation}
  298-299  episode_stats = {"reward": <float32 sum>.item(), **_extract_scalars_from_info(info)}
  301-312  on the step that ends the episode: append {"metrics": ..., "episode": ...}
           (the final action, STOP or the one hitting the step limit, is NOT recorded)
  339-349  on every other step: trajectory.append({"action": name,
           "position": info["agent_position"].tolist(),
           "rotation": quaternion_to_list(info["agent_rotation"])})   # pose AFTER the action, [x, y, z, w]
  414      write_json(evaluation_meta, EVAL.evaluation_meta_file)   # a list, in completion order
(With several envs, _pause_envs does not re-index the trajectory lists, so episodes running when
an env is paused near the end lose the start of their trajectory; one sequential env here.)
habitat-baselines itself writes no such file (only tensorboard "eval_metrics/<k>" scalars).

This script replays three fixed ObjectNav episodes through that logic, using habitat-lab's
own episode classes. The simulator is replaced by a tiny kinematic model: 0.25 m forward
steps, 30 degree turns, poses rounded to float32, and "geodesic" distance = 3D straight-line
distance to the nearest view point (or inf when the goal is unreachable). The measures
follow habitat-lab challenge-2022 habitat/tasks/nav/nav.py (Success 518, SPL 561, SoftSPL 626,
DistanceToGoal 956), with ZSON's eval settings (scripts/objnav-eval-v2-hm3d.sh:
MEASUREMENTS DISTANCE_TO_GOAL, SUCCESS, SPL, SOFT_SPL, AGENT_ROTATION, AGENT_POSITION;
RL.REWARD_MEASURE distance_to_goal; configs/tasks/objectnav_mp3d.yaml: MAX_EPISODE_STEPS 500,
SUCCESS_DISTANCE 0.1). Output is deterministic.

usage: make_zson_eval_metrics.py OUT.json [--expect EXPECT.json]
"""
import argparse
import copy
import json
import math
import os
import pickle
import sys

try:
    import habitat_sim  # noqa: F401
except ImportError:  # import-only stand-ins for habitat_sim / magnum
    sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "habitat_stubs"))

import attr
import numpy as np
import quaternion
from habitat.core.simulator import AgentState
from habitat.tasks.nav.object_nav_task import ObjectGoal, ObjectGoalNavEpisode, ObjectViewLocation
from habitat.utils.geometry_utils import quaternion_to_list

MAX_EPISODE_STEPS = 500
SUCCESS_DISTANCE = 0.1
FORWARD_STEP, TURN_DEG = 0.25, 30.0
SCENES_DIR = "data/scene_datasets"

# zson/trainer.py:117-122
METRICS_BLACKLIST = {"top_down_map", "collisions.is_collision", "agent_position", "agent_rotation"}


# zson/trainer.py:34-36
def write_json(data, path):
    with open(path, "w") as file:
        file.write(json.dumps(data))


# zson/trainer.py:39-42
def get_episode_json(episode, reference_replay):
    ep_json = attr.asdict(episode)
    ep_json["trajectory"] = reference_replay
    return ep_json


# habitat-lab challenge-2022, habitat_baselines/rl/ppo/ppo_trainer.py:378-401
def extract_scalars_from_info(info):
    result = {}
    for k, v in info.items():
        if k in METRICS_BLACKLIST:
            continue
        if isinstance(v, dict):
            result.update(
                {k + "." + subk: subv for subk, subv in extract_scalars_from_info(v).items()
                 if (k + "." + subk) not in METRICS_BLACKLIST}
            )
        elif np.size(v) == 1 and not isinstance(v, str):
            result[k] = float(v)
    return result


def f32(x):
    return float(np.float32(x))


def yaw_quat(yaw_deg):
    """Rotation about +Y (habitat's up), float32 like magnum's; as np.quaternion (w, x, y, z)."""
    h = math.radians(yaw_deg) / 2
    return quaternion.quaternion(f32(math.cos(h)), 0.0, f32(math.sin(h)), 0.0)


def goal(category, object_id, position, view_points):
    return ObjectGoal(
        position=position, radius=None, object_id=object_id, object_name=f"{category}_{object_id}",
        object_category=category,
        view_points=[ObjectViewLocation(agent_state=AgentState(position=p, rotation=[0.0, 0.0, 0.0, 1.0]), iou=iou)
                     for p, iou in view_points],
    )


def episode(episode_id, scene, category, start, yaw_deg, goals, reachable=True):
    # habitat/datasets/object_nav/object_nav_dataset.py:128-139: episode_id = str(index),
    # scene_id joined onto SCENES_DIR, goals = goals_by_category[goals_key]
    ep = ObjectGoalNavEpisode(
        episode_id=episode_id, scene_id=os.path.join(SCENES_DIR, scene),
        start_position=start, start_rotation=quaternion_to_list(yaw_quat(yaw_deg)),
        goals=goals, start_room=None, shortest_paths=None, object_category=category,
    )
    closest = min(goals, key=lambda g: np.linalg.norm(np.subtract(g.position, start)))
    ep.info = {
        "geodesic_distance": distance_to_goal(ep, np.array(start, dtype=np.float32), reachable),
        "euclidean_distance": f32(np.linalg.norm(np.subtract(closest.position, start))),
        "closest_goal_object_id": closest.object_id,
    }
    return ep


def distance_to_goal(ep, pos, reachable):
    if not reachable:
        return math.inf  # habitat_sim.geodesic_distance when no navmesh path exists
    pts = [vp.agent_state.position for g in ep.goals for vp in g.view_points]
    return f32(min(np.linalg.norm(pos.astype(np.float64) - np.array(p)) for p in pts))


def run_episode(ep, actions, climb=0.0):
    """Replays `actions`; returns ZSON's evaluation_meta entry (trajectory.append / append at done)."""
    reachable = not math.isinf(ep.info["geodesic_distance"])
    pos = np.array(ep.start_position, dtype=np.float32)
    yaw = math.degrees(2 * math.atan2(ep.start_rotation[1], ep.start_rotation[3]))
    d0 = distance_to_goal(ep, pos, reachable)
    prev, walked = pos, 0.0
    reward = np.float32(0.0)  # current_episode_reward: float32 tensor
    ep_actions = []
    for step, name in enumerate(actions, start=1):
        if name == "MOVE_FORWARD":
            r = math.radians(yaw)
            pos = (pos.astype(np.float64) + [-FORWARD_STEP * math.sin(r), climb, -FORWARD_STEP * math.cos(r)]).astype(np.float32)
        elif name in ("TURN_LEFT", "TURN_RIGHT"):
            yaw += TURN_DEG if name == "TURN_LEFT" else -TURN_DEG
        dist = distance_to_goal(ep, pos, reachable)
        walked += float(np.linalg.norm(pos - prev))  # SPL / SoftSPL: 3D Euclidean, nav.py:602-613
        prev = pos
        success = 1.0 if name == "STOP" and dist < SUCCESS_DISTANCE else 0.0
        info = {  # Measurements in config order
            "distance_to_goal": dist,
            "success": success,
            "spl": success * (d0 / max(d0, walked)),
            "softspl": max(0, (1 - dist / d0)) * (d0 / max(d0, walked)),
            "agent_rotation": yaw_quat(yaw),
            "agent_position": pos,
        }
        reward += np.float32(dist)  # RL.REWARD_MEASURE = distance_to_goal
        done = name == "STOP" or step >= MAX_EPISODE_STEPS or bool(success)
        if done:  # zson/trainer.py:295-312
            assert step == len(actions), "actions continue past the end of the episode"
            episode_stats = {"reward": reward.item()}
            episode_stats.update(extract_scalars_from_info(info))
            # current_episodes() crosses VectorEnv's pipe: pickling drops _shortest_path_cache
            sent = pickle.loads(pickle.dumps(ep))
            return {"metrics": copy.deepcopy(episode_stats), "episode": get_episode_json(sent, ep_actions)}
        ep_actions.append(  # zson/trainer.py:339-349
            {"action": name, "position": info["agent_position"].tolist(),
             "rotation": quaternion_to_list(info["agent_rotation"])}
        )
    raise ValueError("episode never ended")


def episodes():
    hm3d_a = "hm3d/val/00800-TEEsavR23oF/TEEsavR23oF.basis.glb"
    hm3d_b = "hm3d/val/00802-wcojb4TFT35/wcojb4TFT35.basis.glb"
    F, L, R = "MOVE_FORWARD", "TURN_LEFT", "TURN_RIGHT"
    chairs = [goal("chair", 57, [-3.0, 0.6, -0.8], [([-3.0, 0.1, -0.05], 0.61), ([-3.5, 0.1, -0.3], 0.43)]),
              goal("chair", 58, [2.0, 0.6, 4.0], [([2.0, 0.1, 3.5], 0.52)])]
    beds = [goal("bed", 12, [4.5, 0.5, -1.5], [([4.0, 0.1, -1.5], 0.74)])]
    toilets = [goal("toilet", 31, [1.0, 3.3, -2.0], [([1.0, 2.9, -1.5], 0.35)])]
    yield (  # success: walks up to the chair's view point and calls STOP
        episode("0", hm3d_a, "chair", [-2.5, 0.1, 1.0], 0.0, chairs),
        [F] * 4 + [L] * 3 + [F] * 2 + ["STOP"], {},
    )
    yield (  # failure: heads for the bed, then dithers left/right until the 500-step limit
        episode("1", hm3d_a, "bed", [0.5, 0.1, -1.5], 0.0, beds),
        ([R] * 3 + [F] * 6 + [L, R] * 246)[:MAX_EPISODE_STEPS], {},
    )
    yield (  # unreachable goal (upstairs, no navmesh path): distance_to_goal = inf, SPL = NaN
        episode("2", hm3d_b, "toilet", [1.0, 0.1, 3.0], 0.0, toilets, reachable=False),
        [F] * 4 + [R, "STOP"], {"climb": 0.1},  # a ramp: y rises 0.1 m per step
    )


def expected(entry, actions):
    """Figures a reader of eval_metrics.json should derive (strict JSON: no NaN/inf here)."""
    ep, traj = entry["episode"], entry["episode"]["trajectory"]
    pts = [ep["start_position"]] + [t["position"] for t in traj]
    seg = lambda a, b, axes: math.sqrt(sum((b[i] - a[i]) ** 2 for i in axes))  # noqa: E731
    return {
        "episode_id": ep["episode_id"],
        "object_category": ep["object_category"],
        "steps": len(traj) + 1,  # + the final action, which ZSON does not record
        "trajectory_len": len(traj),
        "final_action": actions[-1],
        "ended_by": "stop" if actions[-1] == "STOP" else "step_limit",
        "success": entry["metrics"]["success"],
        # habitat's SPL path length is 3D (np.linalg.norm, nav.py:602-613), start_position first
        "path_length_3d": sum(seg(a, b, (0, 1, 2)) for a, b in zip(pts, pts[1:])),
        "path_length_xz": sum(seg(a, b, (0, 2)) for a, b in zip(pts, pts[1:])),
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", help="where to write eval_metrics.json")
    ap.add_argument("--expect", help="also write the derived per-episode figures here (JSON)")
    args = ap.parse_args()
    runs = [(run_episode(ep, actions, **kw), actions) for ep, actions, kw in episodes()]
    evaluation_meta = [entry for entry, _ in runs]
    write_json(evaluation_meta, args.out)
    exp = [expected(entry, actions) for entry, actions in runs]
    if args.expect:
        with open(args.expect, "w") as f:
            json.dump(exp, f, indent=2)
            f.write("\n")
    for e in exp:
        print(" ".join(f"{k}={v}" for k, v in e.items()))


if __name__ == "__main__":
    main()
