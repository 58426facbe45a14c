"""Object-store benchmark (issue 15): `binast measure` from and into a local folder against the
same run with its manifest and images in an S3 server (read into memory), with its tables
written into the server, and with both; then every catalog question over the local tables
against the same tables in the store, side by side with the ratio.

    pip install "moto[server]"
    python3 benches/reference/store_bench.py [--binast target/release/binast] [--images 20]
        [--size 800] [--stars 200] [--repeat 5]

The server is moto's standalone S3 server on 127.0.0.1 (the one the tests use): a Python
process, so the ratios are binast's cost of a store plus that server's, an upper bound on
what a real S3 endpoint on a fast network adds per request. Reads and writes of `measure`:
wall time with two threads (the survey is uploaded with boto3, which moto installs). Reads: `binast sql --repeat N` (best of N in one session: the planning and
execution of the question, listing and reading the tables through the store).
"""
import argparse
import os
import re
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_server():
    port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "moto.server", "-H", "127.0.0.1", "-p", str(port)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    t0 = time.time()
    while True:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=0.2).close()
            break
        except OSError:
            if proc.poll() is not None or time.time() - t0 > 60:
                sys.exit("moto's S3 server did not start: pip install \"moto[server]\"")
            time.sleep(0.1)
    return proc, port


def timed(cmd, env, may_fail=False):
    t0 = time.perf_counter()
    r = subprocess.run(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    if r.returncode != 0:
        if may_fail:
            return None, r.stderr
        sys.exit(f"{' '.join(cmd)} failed:\n{r.stderr}")
    return time.perf_counter() - t0, r.stderr


def upload(endpoint, folder, bucket, prefix):
    """The survey's manifest and images into the store (boto3 comes with moto)."""
    import boto3
    s3 = boto3.client("s3", endpoint_url=endpoint, aws_access_key_id="bench",
                      aws_secret_access_key="bench", region_name="us-east-1")
    for name in sorted(os.listdir(folder)):
        path = os.path.join(folder, name)
        if os.path.isfile(path):
            s3.upload_file(path, bucket, f"{prefix}/{name}")


def main():
    ap = argparse.ArgumentParser()
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    target = os.environ.get("CARGO_TARGET_DIR", os.path.join(root, "target"))
    ap.add_argument("--binast", default=os.path.join(target, "release", "binast"))
    ap.add_argument("--images", type=int, default=20)
    ap.add_argument("--size", type=int, default=800)
    ap.add_argument("--stars", type=int, default=200)
    ap.add_argument("--repeat", type=int, default=5)
    a = ap.parse_args()
    d = tempfile.mkdtemp(prefix="binast-store-bench-")
    subprocess.run([a.binast, "simulate", "warps", "--out", d, "--images", str(a.images),
                    "--size", str(a.size), "--stars", str(a.stars)], check=True,
                   stdout=subprocess.DEVNULL)
    man = os.path.join(d, "manifest.csv")
    proc, port = start_server()
    try:
        endpoint = f"http://127.0.0.1:{port}"
        urllib.request.urlopen(urllib.request.Request(f"{endpoint}/bench", method="PUT")).read()
        env = dict(os.environ, AWS_ENDPOINT=endpoint, AWS_ALLOW_HTTP="true",
                   AWS_ACCESS_KEY_ID="bench", AWS_SECRET_ACCESS_KEY="bench", AWS_REGION="us-east-1")
        local = os.path.join(d, "tables")
        url = "s3://bench/run"
        measure = [a.binast, "measure", "--manifest", man, "--threads", "2", "--chunk-rows", "4"]
        t_local, _ = timed(measure + ["--out", local], env)
        t_store, _ = timed(measure + ["--out", url, "--staging", os.path.join(d, "staging")], env)
        upload(endpoint, d, "bench", "survey")
        from_store = [a.binast, "measure", "--manifest", "s3://bench/survey/manifest.csv",
                      "--threads", "2", "--chunk-rows", "4"]
        t_read, _ = timed(from_store + ["--out", os.path.join(d, "tables-read")], env)
        t_both, _ = timed(from_store + ["--out", "s3://bench/both", "--staging",
                                        os.path.join(d, "staging-both")], env)
        print(f"measure, {a.images} warps of {a.size} px, 2 threads (wall, s; ratio to local):")
        print(f"  local in, local out {t_local:7.2f}")
        print(f"  local in, store out {t_store:7.2f}   {t_store / t_local:5.2f}")
        print(f"  store in, local out {t_read:7.2f}   {t_read / t_local:5.2f}")
        print(f"  store in, store out {t_both:7.2f}   {t_both / t_local:5.2f}")
        names = subprocess.run([a.binast, "sql", "--list"], check=True, capture_output=True,
                               text=True).stdout.split("\n")
        names = [n.split()[0] for n in names if n.strip()]
        print(f"catalog questions, best of {a.repeat} in one session (ms):")
        print(f"  {'question':28} {'local':>8} {'store':>8} {'ratio':>6}")
        tot_l = tot_s = 0.0
        for q in names:
            best = []
            for data in (local, url):
                t, err = timed([a.binast, "sql", "--data", data, "--name", q, "--format", "csv",
                                "--repeat", str(a.repeat)], env, may_fail=True)
                m = re.search(r"best of \d+: ([\d.]+) ms", err)
                best.append(float(m.group(1)) if t is not None and m else None)
            if None in best:
                # Questions over tables a measurement alone does not write (truth, sensitivity).
                print(f"  {q:28} {'(needs a table measure does not write)':>24}")
                continue
            tot_l += best[0]
            tot_s += best[1]
            print(f"  {q:28} {best[0]:8.1f} {best[1]:8.1f} {best[1] / best[0]:6.2f}")
        print(f"  {'all':28} {tot_l:8.1f} {tot_s:8.1f} {tot_s / tot_l:6.2f}")
    finally:
        proc.terminate()
        proc.wait()


if __name__ == "__main__":
    main()
