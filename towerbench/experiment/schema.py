"""JSON schema of one trial record in ``results.jsonl`` (one object per line, SI units)."""

from __future__ import annotations

from typing import Any

_NUM = {"type": ["number", "null"]}
_INT = {"type": ["integer", "null"]}

TRIAL_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "towerbench trial",
    "type": "object",
    "required": [
        "planner",
        "planner_params",
        "region",
        "query",
        "space",
        "seed",
        "run",
        "status",
        "time_s",
        "first_solution_time_s",
        "cost_cm",
        "joint_length_rad",
        "smoothness",
        "min_manipulability",
        "mean_manipulability",
        "min_clearance_m",
        "collision_checks",
        "iterations",
        "joint_path",
        "ee_path",
        "progress",
        "versions",
        "host",
    ],
    "properties": {
        "planner": {"type": "string"},
        "planner_params": {"type": "object"},
        "region": {"type": "integer", "minimum": 1},
        "query": {"type": "integer", "minimum": 0},
        "query_name": {"type": "string"},
        "space": {"enum": ["task", "joint", "task_free"]},
        "seed": {"type": "integer"},
        "run": {"type": "integer", "minimum": 0},
        "executable": {"type": "boolean"},  # geometric success and an executable dense path
        # the legacy name of ``executable`` (records before the rename); readers see ``executable``
        # (:func:`towerbench.experiment.results.validate_record` renames it)
        "success": {"type": "boolean"},
        # the planner's exact path passed the dense exact re-check (PlanResult.success; the ``success`` of
        # records before executability, which have no ``geometric_success``)
        "geometric_success": {"type": ["boolean", "null"]},
        # why a geometric success is not executable: discontinuous | collision | singular | branch_flip
        "execution_failure": {"type": ["string", "null"]},
        "min_dense_manipulability": _NUM,  # smallest manipulability over the dense path (absolute)
        "manipulability_threshold": _NUM,  # the execution threshold, fraction of C_MAX
        "split": {"enum": ["tuning", "test", None]},  # the screened query set's split (null: legacy frozen set)
        "tower_variant": {"type": ["string", "null"]},  # held-out tower variant (null: the benchmark tower)
        # the screened query's difficulty label (straight_line_free, detour_ratio, narrow_passage, oracle, space)
        "query_difficulty": {"type": ["object", "null"]},
        "status": {"type": "string"},
        "time_s": {"type": "number", "minimum": 0},
        "first_solution_time_s": _NUM,
        "cost_cm": _NUM,  # tool-tip path length, centimetres (as the paper's tables)
        "joint_length_rad": _NUM,
        "smoothness": _NUM,  # Σ of squared joint-angle changes between waypoints, rad² (the paper's R)
        "min_manipulability": _NUM,
        "mean_manipulability": _NUM,
        "min_clearance_m": _NUM,
        "collision_checks": {"type": "integer", "minimum": 0},
        "motion_checks": _INT,
        "iterations": {"type": "integer", "minimum": 0},
        "tree_sizes": {"type": "array", "items": {"type": "integer"}},
        "joint_path": {"type": ["array", "null"], "items": {"type": "array", "items": {"type": "number"}}},
        "ee_path": {"type": ["array", "null"], "items": {"type": "array", "items": {"type": "number"}}},
        "progress": {"type": "array", "items": {"type": "array", "items": {"type": "number"}}},
        # the executable dense joint path: linear interpolation between rows is the checked motion (rad)
        "joint_trajectory": {"type": ["array", "null"], "items": {"type": "array", "items": {"type": "number"}}},
        "joint_trajectory_t": {"type": ["array", "null"], "items": {"type": "number", "minimum": 0}},  # s
        "joint_trajectory_timing": {"enum": ["constant_speed", "toppra", None]},
        "memory_mb": _NUM,  # peak resident-memory increase over the planner call, MiB (OMPL's "memory")
        "started_at": {"type": "string"},  # wall-clock start of the trial (ISO 8601, local time)
        "versions": {"type": "object"},
        "host": {"type": "object"},
        "error": {"type": ["string", "null"]},
        # simulated execution, dense tracking (run with execute=true; null when not executed)
        "executed": {"type": ["boolean", "null"]},
        "execution_reason": {"type": ["string", "null"]},
        "execution_min_manipulability": _NUM,
        "execution_duration_s": _NUM,
        # the same for the joint-waypoint mode (linear joint interpolation between the waypoints' joint vectors)
        "executed_waypoints": {"type": ["boolean", "null"]},
        "execution_reason_waypoints": {"type": ["string", "null"]},
        "execution_min_manipulability_waypoints": _NUM,
        "execution_duration_waypoints_s": _NUM,
        "query_file": {"type": ["string", "null"]},
        "execute": {"type": "boolean"},
        # identity and provenance (records written before them lack these fields)
        "trial_id": {"type": "string", "pattern": "^[0-9a-f]{64}$"},
        "trial_seed": {"type": "integer", "minimum": 0},
        "query_hash": {"type": ["string", "null"]},
        "code_commit": {"type": ["string", "null"]},
        "code_dirty": {"type": ["boolean", "null"]},
        "recording": {"type": ["string", "null"]},  # the MCAP file holding this trial
    },
    # exactly one of the outcome's names: ``executable``, or ``success`` in a record written before the rename
    "oneOf": [{"required": ["executable"]}, {"required": ["success"]}],
}
