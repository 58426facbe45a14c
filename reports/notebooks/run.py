#!/usr/bin/env python3
"""Executes the notebooks of this folder headless on a data folder, as CI does: each must run
to the end without an error (their cells assert that pandas, DuckDB, polars and binast agree).

    python3 reports/notebooks/run.py DATA --binast BINAST [--out DIR]

Needs nbclient, nbformat and ipykernel, and what the notebooks import (pandas, duckdb, polars,
matplotlib). The executed copies (outputs included) and the figures go to DIR.
"""
import argparse
import os
import pathlib
import sys

import nbclient
import nbformat

HERE = pathlib.Path(__file__).resolve().parent


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("data")
    ap.add_argument("--binast", required=True, help="the binast binary the notebooks compare with")
    ap.add_argument("--out", default="notebooks-out")
    a = ap.parse_args()
    out = pathlib.Path(a.out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    os.environ.update(BINAST_DATA=str(pathlib.Path(a.data).resolve()), BINAST_SQL=str(HERE.parent.parent / "sql"),
                      BINAST_BIN=str(pathlib.Path(a.binast).resolve()), BINAST_NB_OUT=str(out))
    failed = []
    for path in sorted(HERE.glob("*.ipynb")):
        nb = nbformat.read(path, as_version=4)
        try:
            nbclient.NotebookClient(nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(HERE)}}).execute()
            print(f"  {path.name}: ran, {len(nb.cells)} cells")
        except nbclient.exceptions.CellExecutionError as e:
            failed.append(f"{path.name}: {e}")
        nbformat.write(nb, out / path.name)
    if failed:
        print("\n".join(failed), file=sys.stderr)
        sys.exit(1)


if __name__ == "__main__":
    main()
