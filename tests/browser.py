"""A page in headless Chromium (Debian's ``chromium``), driven over the DevTools protocol through
``websockets``: load a URL, wait for its video, collect what the console reported, take a screenshot.

    page = load("file:///.../report.html")   # -> Loaded(errors, video, screenshot)

Chromium runs with a throw-away profile and is always killed at the end."""

from __future__ import annotations

import asyncio
import dataclasses
import json
import os
import re
import signal
import shutil
import subprocess
import tempfile
import time
import urllib.request

import websockets

# Waits for the page's first <video>: its state once it has a frame (loadeddata) or fails.
VIDEO_STATE = """new Promise(done => {
  const v = document.querySelector('video');
  if (!v) { done(null); return; }
  const state = () => ({readyState: v.readyState, duration: v.duration, width: v.videoWidth,
                        height: v.videoHeight, error: v.error ? v.error.code : null,
                        rect: (r => [r.left, r.top, r.width, r.height])(v.getBoundingClientRect())});
  if (v.readyState >= 2) { done(state()); return; }
  v.addEventListener('loadeddata', () => done(state()));
  v.addEventListener('error', () => done(state()));
  setTimeout(() => done(state()), 20000);
})"""


@dataclasses.dataclass
class Loaded:
    errors: list[str]  # console errors, uncaught exceptions and failed loads, one line each
    video: dict | None  # the first <video>'s readyState, duration, size, error code and rect [x, y, w, h] px, or None
    screenshot: bytes  # PNG of the viewport
    title: str


def chromium() -> str:
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    assert exe, "Debian's chromium package is not installed (.ci/run installs it)"
    return exe


class _Session:
    def __init__(self, ws):
        self.ws, self.n, self.events = ws, 0, []

    async def call(self, method: str, **params):
        self.n += 1
        await self.ws.send(json.dumps({"id": self.n, "method": method, "params": params}))
        while True:
            msg = json.loads(await self.ws.recv())
            if msg.get("id") == self.n:
                assert "error" not in msg, (method, msg["error"])
                return msg.get("result", {})
            self.events.append(msg)

    async def until(self, method: str, timeout: float):
        for i, e in enumerate(self.events):
            if e.get("method") == method:
                return self.events.pop(i)
        async with asyncio.timeout(timeout):
            while True:
                msg = json.loads(await self.ws.recv())
                if msg.get("method") == method:
                    return msg
                self.events.append(msg)

    def errors(self) -> list[str]:
        out = []
        for e in self.events:
            m, p = e.get("method"), e.get("params", {})
            if m == "Runtime.consoleAPICalled" and p.get("type") in ("error", "assert"):
                out.append("console: " + " ".join(str(a.get("value", a.get("description"))) for a in p.get("args", [])))
            elif m == "Runtime.exceptionThrown":
                out.append("exception: " + p["exceptionDetails"].get("text", ""))
            elif m == "Log.entryAdded" and p["entry"].get("level") == "error":
                out.append("log: " + p["entry"].get("text", ""))
        return out


async def _drive(ws_url: str, url: str, width: int, height: int) -> Loaded:
    async with websockets.connect(ws_url, max_size=None) as ws:
        s = _Session(ws)
        for domain in ("Page", "Runtime", "Log"):
            await s.call(f"{domain}.enable")
        await s.call("Emulation.setDeviceMetricsOverride", width=width, height=height, deviceScaleFactor=1, mobile=False)
        await s.call("Page.navigate", url=url)
        await s.until("Page.loadEventFired", 60)
        video = (await s.call("Runtime.evaluate", expression=VIDEO_STATE, awaitPromise=True, returnByValue=True))
        title = await s.call("Runtime.evaluate", expression="document.title", returnByValue=True)
        shot = await s.call("Page.captureScreenshot", format="png")
        await asyncio.sleep(0.2)  # late console messages
        import base64

        return Loaded(s.errors(), video["result"].get("value"), base64.b64decode(shot["data"]),
                      title["result"].get("value", ""))


def load(url: str, width: int = 1200, height: int = 900, timeout: float = 120) -> Loaded:
    """Open ``url`` in a fresh headless Chromium and report on it."""
    with tempfile.TemporaryDirectory(prefix="mjquad-chromium-") as profile:
        proc = subprocess.Popen(
            [chromium(), "--headless=new", "--no-sandbox", "--disable-gpu", "--no-first-run",
             "--remote-debugging-port=0", f"--user-data-dir={profile}", "--autoplay-policy=no-user-gesture-required",
             "about:blank"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
            start_new_session=True)  # its own process group: its zygote and renderers go with it
        try:
            port = None
            for line in proc.stderr:  # "DevTools listening on ws://127.0.0.1:PORT/devtools/browser/..."
                found = re.search(r"DevTools listening on ws://[^:]+:(\d+)/", line)
                if found:
                    port = int(found.group(1))
                    break
            assert port, "chromium printed no DevTools address"
            targets = json.load(urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=30))
            page = next(t for t in targets if t.get("type") == "page")
            return asyncio.run(asyncio.wait_for(_drive(page["webSocketDebuggerUrl"], url, width, height), timeout))
        finally:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
            for _ in range(100):  # the group's last members exit after the leader; then the profile is theirs no more
                try:
                    os.killpg(proc.pid, 0)
                except ProcessLookupError:
                    break
                time.sleep(0.05)
