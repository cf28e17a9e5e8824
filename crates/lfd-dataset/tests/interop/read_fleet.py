"""DuckDB, polars and Apache Spark (local mode) read one Hive-partitioned
fleet dataset written by `lfd convert --out-dir`: each must find the
partition columns, and all must agree with each other and with lfd's own
reader on the row counts per (robot, date) and on sum(v_mps).

usage: read_fleet.py DIR EXPECTED_JSON [--spark]
EXPECTED_JSON: {"rows": N, "sum_v_mps": S, "per_robot_date": {"robot|date": n}}
"""
import json
import math
import sys

root, expected_path = sys.argv[1], sys.argv[2]
use_spark = "--spark" in sys.argv[3:]
with open(expected_path) as f:
    want = json.load(f)
glob = root + "/**/*.parquet"


def check(engine, rows, sum_v, per):
    assert rows == want["rows"], f"{engine}: {rows} rows, lfd wrote {want['rows']}"
    assert math.isclose(sum_v, want["sum_v_mps"], rel_tol=1e-9, abs_tol=1e-9), (
        f"{engine}: sum(v_mps) {sum_v}, lfd {want['sum_v_mps']}"
    )
    assert per == want["per_robot_date"], f"{engine}: {per} != {want['per_robot_date']}"
    print(f"{engine}: {rows} rows, sum(v_mps) {sum_v:.6f}, {len(per)} robot/date partitions")


import duckdb

con = duckdb.connect()
q = f"SELECT robot, CAST(date AS VARCHAR), task, count(*), sum(v_mps) FROM read_parquet('{glob}', hive_partitioning = true) GROUP BY ALL"
res = con.execute(q).fetchall()
assert all(r[2] == "positioning" for r in res), res
check(
    "duckdb",
    sum(r[3] for r in res),
    sum(r[4] for r in res),
    {f"{r[0]}|{r[1]}": r[3] for r in res},
)

import polars as pl

df = (
    pl.scan_parquet(glob, hive_partitioning=True)
    .group_by("robot", "date", "task")
    .agg(pl.len().alias("n"), pl.col("v_mps").sum().alias("s"))
    .collect()
)
assert set(df["task"].to_list()) == {"positioning"}, df
check(
    "polars",
    int(df["n"].sum()),
    float(df["s"].sum()),
    {f"{r['robot']}|{r['date']}": r["n"] for r in df.iter_rows(named=True)},
)

if use_spark:
    from pyspark.sql import SparkSession, functions as F

    spark = (
        SparkSession.builder.master("local[1]")
        .appName("lfd-fleet-interop")
        .config("spark.ui.enabled", "false")
        .config("spark.sql.shuffle.partitions", "1")
        .config("spark.driver.bindAddress", "127.0.0.1")
        .getOrCreate()
    )
    spark.sparkContext.setLogLevel("ERROR")
    try:
        sdf = spark.read.parquet(root)
        assert {"robot", "task", "date"} <= set(sdf.columns), sdf.columns
        rows = (
            sdf.groupBy("robot", "date", "task")
            .agg(F.count("*").alias("n"), F.sum("v_mps").alias("s"))
            .collect()
        )
        check(
            "spark",
            sum(r["n"] for r in rows),
            sum(r["s"] for r in rows),
            {f"{r['robot']}|{r['date']}": r["n"] for r in rows},
        )
    finally:
        spark.stop()
