"""Screenshot a rerun recording in rerun's own web viewer, rendered by headless Chromium.

    python docs/images/screenshot_rerun.py runs/demo/run.rrd docs/images/rerun.png [--wait 40]

rerun's native viewer needs a display and a GPU; its web viewer runs in Chromium, which draws
WebGL with its software rasteriser (SwiftShader) when there is no GPU. The viewer is served by
rerun-sdk's own CLI (`rerun --serve-web`, loopback only); Chromium is driven over the DevTools
protocol (websockets) so that the screenshot is taken after `--wait` seconds of real time (the
viewer loads its wasm and the recording first).
"""

from __future__ import annotations

import argparse
import asyncio
import base64
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
import urllib.parse
import urllib.request


def _capture(ws_url: str) -> bytes:
    import websockets

    async def run() -> bytes:
        async with websockets.connect(ws_url, max_size=2**28) as ws:
            await ws.send(json.dumps({"id": 1, "method": "Page.captureScreenshot", "params": {"format": "png"}}))
            while True:
                message = json.loads(await ws.recv())
                if message.get("id") == 1:
                    return base64.b64decode(message["result"]["data"])

    return asyncio.run(run())


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("recording")
    parser.add_argument("out")
    parser.add_argument("--wait", type=float, default=40.0, help="wall s before the screenshot")
    parser.add_argument("--size", default="1600,1000")
    args = parser.parse_args()
    grpc, web, devtools = 9878, 9098, 9334
    viewer = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "rerun",
            "--serve-web",
            "--bind",
            "127.0.0.1",
            "--port",
            str(grpc),
            "--web-viewer-port",
            str(web),
            args.recording,
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )  # `python -m rerun` runs the viewer as a child
    profile = tempfile.mkdtemp()
    source = urllib.parse.quote(f"rerun+http://127.0.0.1:{grpc}/proxy", safe="")
    url = f"http://127.0.0.1:{web}/?url={source}&renderer=webgl"
    browser = None
    try:
        time.sleep(3.0)
        browser = subprocess.Popen(
            [
                "chromium",
                "--headless",
                "--no-sandbox",
                "--use-gl=angle",
                "--use-angle=swiftshader",
                "--enable-unsafe-swiftshader",
                "--ignore-gpu-blocklist",
                "--hide-scrollbars",
                f"--window-size={args.size}",
                f"--user-data-dir={profile}",
                f"--remote-debugging-port={devtools}",
                url,
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        tabs = []
        for _ in range(100):
            try:
                tabs = json.load(urllib.request.urlopen(f"http://127.0.0.1:{devtools}/json"))
                break
            except OSError:
                time.sleep(0.3)
        page = next(t for t in tabs if t["type"] == "page")
        time.sleep(args.wait)
        with open(args.out, "wb") as f:
            f.write(_capture(page["webSocketDebuggerUrl"]))
        print(args.out)
        return 0
    finally:
        if browser is not None:
            browser.terminate()
            browser.wait(10)
        os.killpg(viewer.pid, signal.SIGTERM)  # the wrapper and the viewer it started
        viewer.wait(10)


if __name__ == "__main__":
    sys.exit(main())
