"""SQL catalog benchmark: every `sql/` query on the same large tables in binast (DataFusion)
and DuckDB, side by side, best of N runs each (table registration excluded for both), with
the ratio and the whole catalog's total.

    cargo build --release
    binast simulate tables --out /tmp/big            # 510 000 images, ~5 M stars
    pip install duckdb
    python3 benches/reference/sql_bench.py /tmp/big [--repeat 3] [--binast BIN]
"""
import os
import re
import subprocess
import sys
import time

import duckdb

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "tests", "interop"))
import duckdb_udfs  # noqa: E402


def main():
    data = sys.argv[1]
    repeat = int(sys.argv[sys.argv.index("--repeat") + 1]) if "--repeat" in sys.argv else 3
    if repeat < 2:
        raise SystemExit("sql_bench.py: --repeat must be at least 2 (binast reports the best of N runs)")
    binast = (sys.argv[sys.argv.index("--binast") + 1] if "--binast" in sys.argv
              else os.path.join(os.environ.get("CARGO_TARGET_DIR", "target"), "release", "binast"))
    catalog = os.path.join(os.path.dirname(__file__), "..", "..", "sql")
    con = duckdb.connect()
    con.execute("SET threads TO 2")
    tables = []
    for name in sorted(os.listdir(data)):
        p = os.path.join(data, name)
        if os.path.isdir(p) and not name.startswith(("_", ".")):
            con.execute(f"CREATE VIEW {name} AS SELECT * FROM read_parquet('{p}/**/*.parquet', hive_partitioning = true)")
            tables.append(name)
        elif name.endswith(".parquet"):
            con.execute(f"CREATE VIEW {name[:-8]} AS SELECT * FROM read_parquet('{p}')")
            tables.append(name[:-8])
    # The catalog's shared views, from the file binast's session runs; a view over a table
    # these folders lack (binary_fit, truth) is left out, as binast leaves it out.
    views = set()
    for statement in open(os.path.join(catalog, "_definitions.sql")).read().split(";\n"):
        body = [l for l in statement.splitlines() if l.strip() and not l.strip().startswith("--")]
        if not body:
            continue
        try:
            con.execute(statement)
            views.add(re.search(r"VIEW\s+(\w+)", statement).group(1))
        except duckdb.Error:
            pass
    duckdb_udfs.add_functions(con)
    names = sorted(f[:-4] for f in os.listdir(catalog) if f.endswith(".sql") and not f.startswith("_"))
    print(f"{'query':28} {'binast':>10} {'DuckDB':>10} {'ratio':>7}")
    tot_b = tot_d = 0.0
    for q in names:
        sql = open(os.path.join(catalog, f"{q}.sql")).read()
        sql = duckdb_udfs.rewrite(sql)
        used = set(re.findall(r"\b(?:FROM|JOIN)\s+(\w+)", sql))
        known = set(tables) | views | set(re.findall(r"\b(\w+)\s+AS\s*\(", sql))
        if not used <= known:
            print(f"{q:28} skipped: needs {', '.join(sorted(used - known))}")
            continue
        r = subprocess.run([binast, "sql", "--data", data, "--name", q, "--repeat", str(repeat), "--format", "csv"],
                           capture_output=True, text=True)
        if r.returncode != 0:
            print(f"{q:28} binast failed: {r.stderr.strip()[:200]}")
            continue
        tb = float(re.search(r"best of \d+: ([0-9.]+) ms", r.stderr).group(1)) / 1e3
        td = float("inf")
        for _ in range(repeat):
            t0 = time.perf_counter()
            con.execute(sql).fetchall()
            td = min(td, time.perf_counter() - t0)
        tot_b += tb
        tot_d += td
        print(f"{q:28} {tb * 1e3:8.1f} ms {td * 1e3:8.1f} ms {tb / td:6.2f}×")
    print(f"{'whole catalog':28} {tot_b * 1e3:8.1f} ms {tot_d * 1e3:8.1f} ms {tot_b / tot_d:6.2f}×  (binast / DuckDB {duckdb.__version__}, 2 threads each)")


if __name__ == "__main__":
    main()
