"""Reads an lfd steps dataset with pyarrow, polars and DuckDB and checks that
each sees the documented columns, types and nullability (schemas/dataset-steps.json)
and the values the Rust reader saw (expected JSON written by tests/python_interop.rs).

Usage: read_dataset.py DATASET.parquet SCHEMA.json EXPECTED.json LOG.mcap
Exits non-zero with a message on the first mismatch."""

import hashlib
import json
import math
import sys


def fail(msg):
    print(f"FAIL: {msg}", file=sys.stderr)
    sys.exit(1)


def same(a, b):
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    return a == b


def main():
    dataset, schema_path, expected_path, log_path = sys.argv[1:5]
    schema = json.load(open(schema_path))
    expected = json.load(open(expected_path))
    columns = schema["columns"]
    names = [c["name"] for c in columns]
    obs_dim, act_dim = expected["obs_dim"], expected["action_dim"]

    # ---- pyarrow ----
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pq.read_table(dataset)
    if table.column_names != names:
        fail(f"pyarrow columns {table.column_names} != documented {names}")
    want_pa = {
        "int32": pa.int32(),
        "int64": pa.int64(),
        "float64": pa.float64(),
        "utf8": pa.string(),
    }
    for c in columns:
        field = table.schema.field(c["name"])
        t = c["type"]
        if t.startswith("fixed_size_list"):
            n = obs_dim if "obs_dim" in t else act_dim
            if not pa.types.is_fixed_size_list(field.type):
                fail(f"pyarrow: {c['name']} is {field.type}, not a fixed-size list")
            if field.type.list_size != n or field.type.value_type != pa.float64():
                fail(f"pyarrow: {c['name']} is {field.type}, expected float64 x {n}")
        elif field.type != want_pa[t]:
            fail(f"pyarrow: {c['name']} is {field.type}, documented {t}")
        if field.nullable != c["nullable"]:
            fail(f"pyarrow: {c['name']} nullable={field.nullable}, documented {c['nullable']}")
        if c["unit"] and (field.metadata or {}).get(b"unit", b"").decode() != c["unit"]:
            fail(f"pyarrow: {c['name']} unit metadata {field.metadata} != {c['unit']}")
    if table.num_rows != expected["rows"]:
        fail(f"pyarrow: {table.num_rows} rows, expected {expected['rows']}")
    rows = table.to_pylist()
    for idx, want in expected["sample_rows"].items():
        got = rows[int(idx)]
        for k, v in want.items():
            if not same(got[k], v):
                fail(f"pyarrow: row {idx} column {k}: {got[k]!r} != {v!r}")
    meta = pq.read_metadata(dataset)
    kv = meta.metadata
    manifest = json.loads(kv[b"lfd.manifest"])
    if kv[b"lfd.schema_version"] != str(schema["schema_version"]).encode():
        fail(f"footer schema version {kv[b'lfd.schema_version']}")
    if manifest["schema_version"] != schema["schema_version"] or manifest["table_kind"] != "lfd.steps":
        fail(f"manifest header {manifest['table_kind']} v{manifest['schema_version']}")
    digest = hashlib.sha256(open(log_path, "rb").read()).hexdigest()
    if manifest["inputs"][0]["sha256"] != digest:
        fail(f"manifest sha256 {manifest['inputs'][0]['sha256']} != sha256 of {log_path} {digest}")
    if manifest["rows"] != expected["rows"] or manifest["task"]["name"] != expected["task"]:
        fail(f"manifest rows/task {manifest['rows']} {manifest['task']['name']}")
    # The policy that ran (verbatim from the log's lfd.run) and its draw seed
    # (a u64 JSON number: compared exactly, Python ints are unbounded).
    if manifest["inputs"][0].get("policy") != expected["input_policy"]:
        fail(f"manifest inputs[0].policy {manifest['inputs'][0].get('policy')!r} != {expected['input_policy']!r}")
    if manifest["inputs"][0].get("selection_seed") != expected["input_selection_seed"]:
        fail(f"manifest inputs[0].selection_seed {manifest['inputs'][0].get('selection_seed')!r}")
    if len(manifest["task"]["observation"]) != obs_dim:
        fail("manifest observation spec length")
    comp = {meta.row_group(i).column(j).compression for i in range(meta.num_row_groups) for j in range(meta.num_columns)}
    if comp != {"ZSTD"}:
        fail(f"compression {comp}")
    print(f"pyarrow {pa.__version__}: {table.num_rows} rows, {len(names)} columns, types, nullability, units, values, footer manifest: ok")

    # ---- polars ----
    import polars as pl

    df = pl.read_parquet(dataset)
    if df.columns != names:
        fail(f"polars columns {df.columns}")
    want_pl = {"int32": pl.Int32, "int64": pl.Int64, "float64": pl.Float64, "utf8": pl.String}
    for c in columns:
        dt = df.schema[c["name"]]
        t = c["type"]
        if t.startswith("fixed_size_list"):
            n = obs_dim if "obs_dim" in t else act_dim
            if dt != pl.Array(pl.Float64, n):
                fail(f"polars: {c['name']} is {dt}, expected Array(Float64, {n})")
        elif dt != want_pl[t]:
            fail(f"polars: {c['name']} is {dt}, documented {t}")
        nulls = df[c["name"]].null_count()
        if not c["nullable"] and nulls:
            fail(f"polars: {c['name']} has {nulls} nulls but is documented non-null")
    counts = df.group_by("episode_id").agg(pl.len().alias("n"), pl.col("segment").max().alias("seg")).sort("episode_id")
    got = {str(r["episode_id"]): [r["n"], r["seg"]] for r in counts.to_dicts()}
    if got != expected["per_episode"]:
        fail(f"polars per-episode {got} != {expected['per_episode']}")
    pl_rows = df.to_dicts()
    for idx, want in expected["sample_rows"].items():
        for k, v in want.items():
            g = pl_rows[int(idx)][k]
            if hasattr(g, "to_list"):
                g = g.to_list()
            if not same(g, v):
                fail(f"polars: row {idx} column {k}: {g!r} != {v!r}")
    print(f"polars {pl.__version__}: types, nulls, per-episode counts, values: ok")

    # ---- DuckDB ----
    import duckdb

    con = duckdb.connect()
    desc = con.execute("DESCRIBE SELECT * FROM read_parquet(?)", [dataset]).fetchall()
    want_duck = {"int32": "INTEGER", "int64": "BIGINT", "float64": "DOUBLE", "utf8": "VARCHAR"}
    if [d[0] for d in desc] != names:
        fail(f"duckdb columns {[d[0] for d in desc]}")
    for c, d in zip(columns, desc):
        t = c["type"]
        if t.startswith("fixed_size_list"):
            n = obs_dim if "obs_dim" in t else act_dim
            if d[1] not in (f"DOUBLE[{n}]", "DOUBLE[]"):
                fail(f"duckdb: {c['name']} is {d[1]}, expected DOUBLE[{n}]")
        elif d[1] != want_duck[t]:
            fail(f"duckdb: {c['name']} is {d[1]}, documented {t}")
    res = con.execute(
        "SELECT episode_id, count(*), max(segment) FROM read_parquet(?) GROUP BY episode_id ORDER BY episode_id",
        [dataset],
    ).fetchall()
    got = {str(e): [n, s] for e, n, s in res}
    if got != expected["per_episode"]:
        fail(f"duckdb per-episode {got} != {expected['per_episode']}")
    nn = con.execute(
        "SELECT count(*) FILTER (WHERE a IS NULL), count(*) FILTER (WHERE support_distance IS NOT NULL), "
        "sum(x_m) FROM read_parquet(?)",
        [dataset],
    ).fetchone()
    if nn[0] != expected["null_actions"] or nn[1] != expected["rows_with_support"]:
        fail(f"duckdb null actions / support rows {nn[:2]} != {expected['null_actions']}, {expected['rows_with_support']}")
    if not math.isclose(nn[2], expected["sum_x_m"], rel_tol=1e-12, abs_tol=1e-9):
        fail(f"duckdb sum(x_m) {nn[2]} != {expected['sum_x_m']}")
    z0 = con.execute("SELECT z, a FROM read_parquet(?) LIMIT 1 OFFSET 1", [dataset]).fetchone()
    want1 = expected["sample_rows"]["1"]
    if not same(list(z0[0]), want1["z"]) or not same(list(z0[1]) if z0[1] is not None else None, want1["a"]):
        fail(f"duckdb row 1 z/a {z0} != {want1['z']} {want1['a']}")
    print(f"duckdb {duckdb.__version__}: types, per-episode counts, null counts, sums, list values: ok")


if __name__ == "__main__":
    main()
