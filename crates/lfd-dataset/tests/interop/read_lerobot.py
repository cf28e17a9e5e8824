"""Reads a LeRobot export (`lfd dataset export-lerobot`) the way LeRobot's
v3.0 loader finds its parts, with pyarrow and pandas only (LeRobot's own
`LeRobotDataset` needs torch, which CI does not install), and checks it
against the published layout and against the values lfd expects; then runs
the PyPI validator `lerobot-doctor` when it is installed (required with
--doctor) and fails on any check that does not pass or warn.

usage: read_lerobot.py DIR EXPECTED_JSON [--doctor]
EXPECTED_JSON: {"fps", "state_names", "action_names", "episodes": [{"length", "task",
                "first_state", "first_action", "last_action"}]}
"""
import json
import math
import os
import subprocess
import sys

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

root, expected_path = sys.argv[1], sys.argv[2]
with open(expected_path) as f:
    want = json.load(f)
with open(os.path.join(root, "meta/info.json")) as f:
    info = json.load(f)

# info.json: the v3.0 fields.
assert info["codebase_version"] == "v3.0", info["codebase_version"]
assert info["fps"] == want["fps"], info["fps"]
eps_want = want["episodes"]
assert info["total_episodes"] == len(eps_want), (info["total_episodes"], len(eps_want))
assert info["total_frames"] == sum(e["length"] for e in eps_want)
assert info["splits"] == {"train": f"0:{len(eps_want)}"}, info["splits"]
assert info["data_path"] == "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
assert info["chunks_size"] == 1000
feats = info["features"]
assert set(feats) == {
    "observation.state", "action", "timestamp", "frame_index", "episode_index", "index", "task_index",
}, feats.keys()
assert feats["observation.state"] == {
    "dtype": "float32", "shape": [len(want["state_names"])], "names": want["state_names"],
}
assert feats["action"] == {"dtype": "float32", "shape": [2], "names": want["action_names"]}
for k in ["frame_index", "episode_index", "index", "task_index"]:
    assert feats[k] == {"dtype": "int64", "shape": [1], "names": None}, feats[k]
assert feats["timestamp"]["dtype"] == "float32"

# Tasks: pandas gives the task text as the index (LeRobot looks tasks up by it).
tasks = pd.read_parquet(os.path.join(root, "meta/tasks.parquet"))
assert tasks.index.name == "task", tasks.index.name
assert list(tasks.columns) == ["task_index"], tasks.columns
assert info["total_tasks"] == len(tasks)
task_of = {int(i): t for t, i in tasks["task_index"].items()}

# Episodes table (all files under meta/episodes/).
episodes = pq.ParquetDataset(os.path.join(root, "meta/episodes")).read().to_pandas()
episodes = episodes.sort_values("episode_index").reset_index(drop=True)
assert list(episodes["episode_index"]) == list(range(len(eps_want)))
for col in ["tasks", "length", "data/chunk_index", "data/file_index", "dataset_from_index",
            "dataset_to_index", "meta/episodes/chunk_index", "meta/episodes/file_index"]:
    assert col in episodes.columns, col

# Data: each episode's file by data_path, its rows by dataset_from/to_index.
files = {}
frames_seen = 0
for i, ep in episodes.iterrows():
    w = eps_want[i]
    rel = info["data_path"].format(chunk_index=int(ep["data/chunk_index"]), file_index=int(ep["data/file_index"]))
    if rel not in files:
        t = pq.read_table(os.path.join(root, rel))
        assert t.schema.field("observation.state").type == pa.list_(pa.float32(), len(want["state_names"])), t.schema
        assert t.schema.field("action").type == pa.list_(pa.float32(), 2), t.schema
        assert t.schema.field("timestamp").type == pa.float32()
        files[rel] = t.to_pandas()
    df = files[rel]
    rows = df[(df["index"] >= ep["dataset_from_index"]) & (df["index"] < ep["dataset_to_index"])]
    n = int(ep["length"])
    assert n == w["length"] == len(rows) == ep["dataset_to_index"] - ep["dataset_from_index"], (i, n, w["length"], len(rows))
    assert (rows["episode_index"] == i).all()
    assert list(rows["frame_index"]) == list(range(n)), i
    ts = rows["timestamp"].to_numpy(dtype=np.float64)
    assert np.allclose(ts, np.arange(n) / info["fps"], atol=1e-6), i
    assert len(set(rows["task_index"])) == 1
    text = task_of[int(rows["task_index"].iloc[0])]
    assert text == w["task"] == list(ep["tasks"])[0], (text, w["task"])
    np.testing.assert_allclose(rows["observation.state"].iloc[0], w["first_state"], rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(rows["action"].iloc[0], w["first_action"], rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(rows["action"].iloc[-1], w["last_action"], rtol=1e-6, atol=1e-6)
    assert int(ep["stats/action/count"][0]) == n
    np.testing.assert_allclose(ep["stats/action/mean"], np.stack(rows["action"]).astype(np.float64).mean(axis=0), rtol=1e-9, atol=1e-9)
    frames_seen += n
all_rows = pd.concat(files.values())
assert frames_seen == len(all_rows) == info["total_frames"]
assert list(all_rows["index"]) == list(range(len(all_rows)))

# stats.json: every feature, over all frames (population std, as numpy).
with open(os.path.join(root, "meta/stats.json")) as f:
    stats = json.load(f)
state = np.stack(all_rows["observation.state"]).astype(np.float64)
for key, values in [("observation.state", state), ("action", np.stack(all_rows["action"]).astype(np.float64)),
                    ("frame_index", all_rows["frame_index"].to_numpy(np.float64)[:, None])]:
    s = stats[key]
    assert s["count"] == [len(all_rows)], s["count"]
    np.testing.assert_allclose(s["mean"], values.mean(axis=0), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(s["std"], values.std(axis=0), rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(s["min"], values.min(axis=0))
    np.testing.assert_allclose(s["max"], values.max(axis=0))
assert set(stats) == set(feats), stats.keys()
print(f"pyarrow: v3.0 layout ok, {len(episodes)} episodes, {frames_seen} frames in {len(files)} data files")

if "--doctor" in sys.argv[3:]:
    out = subprocess.run([sys.executable, "-m", "lerobot_doctor.cli", "check", root, "--json"],
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr
    report = json.loads(out.stdout)
    bad = [(c["name"], c["severity"], c["messages"]) for c in report["checks"] if c["severity"] not in ("PASS", "WARN")]
    assert not bad, bad
    assert report["format_version"] == "v3" and report["total_frames"] == frames_seen, report
    print("lerobot-doctor: " + ", ".join(f"{c['name']}: {c['severity']}" for c in report["checks"]))
