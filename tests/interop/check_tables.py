"""Interoperability check (run by .ci/run): every table binast wrote under DATA is read with
pyarrow, pandas 3, polars 2 and DuckDB 2; string columns must arrive as plain strings and
timestamps as microseconds UTC; and DuckDB, running the catalog's threshold and candidate
queries on the same files, must return the same numbers as `binast sql`.

    python3 tests/interop/check_tables.py DATA BINAST [--catalog sql]
"""
import csv
import io
import math
import os
import subprocess
import sys

import duckdb
import pandas as pd
import polars as pl
import pyarrow as pa
import pyarrow.dataset as ds

import duckdb_udfs  # this folder: binast's SQL functions for DuckDB

QUERIES = ["image_status", "star_ellipticity_fractions", "crosstrack_thresholds",
           "major_axis_candidates", "crosstrack_candidates", "cross_technique",
           "technique_agreement", "selection_effects"]


def tables(data):
    for name in sorted(os.listdir(data)):
        p = os.path.join(data, name)
        if name.startswith(("_", ".")):
            continue
        if os.path.isdir(p):
            yield name, p, True
        elif name.endswith(".parquet"):
            yield name[: -len(".parquet")], p, False


def check_types(name, path, folder):
    problems = []
    t = ds.dataset(path, format="parquet", partitioning="hive" if folder else None).to_table()
    for f in t.schema:
        if pa.types.is_large_string(f.type) or pa.types.is_string_view(f.type):
            problems.append(f"{name}.{f.name}: {f.type}, expected string")
        if pa.types.is_timestamp(f.type) and (f.type.unit != "us" or f.type.tz != "UTC"):
            problems.append(f"{name}.{f.name}: {f.type}, expected timestamp[us, tz=UTC]")
    df = pd.read_parquet(path)
    for c in t.schema.names:
        if pa.types.is_string(t.schema.field(c).type) and c in df and not (
            pd.api.types.is_string_dtype(df[c]) or df[c].isna().all()
        ):
            problems.append(f"pandas {name}.{c}: {df[c].dtype}")
    glob = os.path.join(path, "**", "*.parquet") if folder else path
    pdf = pl.read_parquet(glob, hive_partitioning=folder)
    for c, dt in pdf.schema.items():
        f = t.schema.field(c) if c in t.schema.names else None
        if f is not None and pa.types.is_string(f.type) and dt != pl.String:
            problems.append(f"polars {name}.{c}: {dt}")
        if f is not None and pa.types.is_timestamp(f.type) and dt != pl.Datetime("us", "UTC"):
            problems.append(f"polars {name}.{c}: {dt}")
    if len(df) != t.num_rows or pdf.height != t.num_rows:
        problems.append(f"{name}: row counts differ (pyarrow {t.num_rows}, pandas {len(df)}, polars {pdf.height})")
    return problems, t.num_rows


def duck(data):
    con = duckdb.connect()
    for name, path, folder in tables(data):
        src = f"'{path}/**/*.parquet', hive_partitioning = true" if folder else f"'{path}'"
        con.execute(f"CREATE VIEW {name} AS SELECT * FROM read_parquet({src})")
        types = dict(con.execute(f"SELECT column_name, column_type FROM (DESCRIBE {name})").fetchall())
        for c, ty in types.items():
            if ty.startswith("TIMESTAMP") and ty != "TIMESTAMP WITH TIME ZONE":
                raise SystemExit(f"duckdb {name}.{c}: {ty}")
    return con


def same(a, b):
    if a == b:
        return True
    try:
        x, y = float(a), float(b)
    except ValueError:
        return a.lower() == b.lower()
    return math.isclose(x, y, rel_tol=1e-9, abs_tol=1e-12)


def main():
    data, binast = sys.argv[1], sys.argv[2]
    catalog = sys.argv[sys.argv.index("--catalog") + 1] if "--catalog" in sys.argv else "sql"
    problems = []
    for name, path, folder in tables(data):
        p, n = check_types(name, path, folder)
        problems += p
        print(f"  {name:12} {n:7} rows: pyarrow, pandas {pd.__version__}, polars {pl.__version__} agree")
    con = duck(data)
    duckdb_udfs.add_functions(con)
    # The catalog's shared views, created from the same file binast's session runs.
    definitions = open(os.path.join(catalog, "_definitions.sql")).read()
    for statement in definitions.split(";\n"):
        if statement.strip() and not all(l.strip().startswith("--") or not l.strip() for l in statement.splitlines()):
            con.execute(statement)
    names = {n for n, _, _ in tables(data)}
    extra = ["injection_recovery", "injection_recovery_binned", "roc_curves"] if {"truth", "binary_fit"} <= names else []
    extra += ["target_epochs", "binary_fit_candidates", "binary_fit_gallery"] if "binary_fit" in names else []
    for q in QUERIES + extra:
        sql = duckdb_udfs.rewrite(open(os.path.join(catalog, f"{q}.sql")).read())
        rows = con.execute(sql).fetchall()
        out = subprocess.run([binast, "sql", "--data", data, "--catalog", catalog, "--name", q, "--format", "csv"],
                             check=True, capture_output=True, text=True).stdout
        ours = list(csv.reader(io.StringIO(out)))[1:]
        theirs = [["" if v is None else str(v) for v in r] for r in rows]
        if len(ours) != len(theirs) or any(
            len(a) != len(b) or not all(same(x, y) for x, y in zip(a, b)) for a, b in zip(ours, theirs)
        ):
            problems.append(f"{q}: binast and DuckDB {duckdb.__version__} differ:\n  {ours[:5]}\n  {theirs[:5]}")
        else:
            print(f"  {q:28} {len(ours):4} rows: binast = DuckDB {duckdb.__version__}")
    if problems:
        print("\n".join(problems))
        raise SystemExit(1)


if __name__ == "__main__":
    main()
