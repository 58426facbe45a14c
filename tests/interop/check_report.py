"""The report in a real browser: headless Chromium loads `report.html` and the first candidate
page its summary links to; each must log nothing to the console (no script error, no missing
resource), and a screenshot of each is written. Prints the pages' weights.

    python3 tests/interop/check_report.py REPORT_DIR SCREENSHOT_DIR [--browser chromium]
"""
import os
import re
import subprocess
import sys
import tempfile


def load(browser, page, png):
    """Chromium's console lines for `page`, after writing its screenshot to `png`."""
    with tempfile.TemporaryDirectory() as profile:
        run = subprocess.run(
            [browser, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
             f"--user-data-dir={profile}", "--enable-logging=stderr", "--v=0",
             "--window-size=1280,2400", f"--screenshot={png}", "file://" + os.path.abspath(page)],
            capture_output=True, text=True, timeout=120)
    if run.returncode != 0:
        raise SystemExit(f"{browser} failed on {page} ({run.returncode}):\n{run.stderr[-2000:]}")
    return [l for l in run.stderr.splitlines() if re.search(r":CONSOLE[:(]", l)]


def main():
    report, shots = sys.argv[1], sys.argv[2]
    browser = sys.argv[sys.argv.index("--browser") + 1] if "--browser" in sys.argv else "chromium"
    os.makedirs(shots, exist_ok=True)
    pages = [os.path.join(report, "report.html")]
    # The first candidate the summary links to (the best of technique (iii) when it has one).
    with open(pages[0], encoding="utf-8") as f:
        text = f.read()
    first = re.search(r'href="(candidates/[^"]+\.html)"', text)
    if first:
        if not os.path.isfile(os.path.join(report, first.group(1))):
            raise SystemExit(f"{report}: the summary links to a missing page, {first.group(1)}")
        pages.append(os.path.join(report, first.group(1)))
    elif text.count("no target has a hit") < 3:
        raise SystemExit(f"{report}: the summary lists targets but links to no candidate page")
    else:
        print("  no technique has a hit in these tables: no candidate page to load")
    problems = []
    for page in pages:
        name = os.path.splitext(os.path.basename(page))[0]
        png = os.path.join(shots, f"{name}.png")
        console = load(browser, page, png)
        problems += [f"{page}: {l}" for l in console]
        with open(png, "rb") as f:
            head = f.read(8)
        if head != b"\x89PNG\r\n\x1a\n" or os.path.getsize(png) < 10_000:
            problems.append(f"{page}: no screenshot ({png}, {os.path.getsize(png)} bytes)")
        print(f"  {os.path.relpath(page, report):40} {os.path.getsize(page) / 1024:7.1f} KB, "
              f"{len(console)} console messages, screenshot {png} ({os.path.getsize(png) / 1024:.0f} KB)")
    weight = sum(os.path.getsize(os.path.join(d, f)) for d, _, fs in os.walk(report) for f in fs)
    print(f"  the whole report folder: {weight / 1024:.0f} KB")
    if problems:
        print("\n".join(problems))
        raise SystemExit(1)


if __name__ == "__main__":
    main()
