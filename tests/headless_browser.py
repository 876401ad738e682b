"""A real headless Chromium, driven over the DevTools protocol on a pipe (standard library only).

Chromium started with ``--remote-debugging-pipe`` reads protocol commands from fd 3 and
writes answers and events to fd 4, each message a JSON text ended by a NUL byte. This opens a
page from a ``file://`` URL, waits for its load event, evaluates a script in it, collects the
console errors, failed loads and exceptions, and takes a screenshot. No network is used: the
flags switch off every background service that would reach one.
"""

from __future__ import annotations

import base64
import contextlib
import fcntl
import json
import os
import queue
import shutil
import subprocess
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--no-first-run",
         "--disable-default-apps", "--disable-extensions", "--remote-debugging-pipe")


def find_chromium() -> str | None:
    """``$CHROMIUM`` or a chromium on PATH (Debian's package installs ``chromium``)."""
    return os.environ.get("CHROMIUM") or next(
        (p for p in map(shutil.which, ("chromium", "chromium-browser", "google-chrome")) if p),
        None)


@dataclass
class PageReport:
    """What a page did: its load, the script's value, errors, and the screenshot's path."""

    value: Any
    errors: list[str] = field(default_factory=list)
    screenshot: Path | None = None


class Browser:
    """One Chromium process with one page; use as a context manager."""

    def __init__(self, executable: str, width: int = 1400, height: int = 1000,
                 timeout: float = 60.0) -> None:
        self.timeout = timeout
        self.width, self.height = width, height
        self._profile = tempfile.mkdtemp(prefix="gb-chromium-")  # an empty profile
        to_child_r, self._to_child = os.pipe()
        self._from_child, from_child_w = os.pipe()

        def wire() -> None:  # in the child: fd 3 = commands in, fd 4 = answers out
            high = [fcntl.fcntl(fd, fcntl.F_DUPFD, 10) for fd in (to_child_r, from_child_w)]
            os.dup2(high[0], 3)  # (via high numbers: either pipe end may be 3 or 4 itself)
            os.dup2(high[1], 4)

        self._proc = subprocess.Popen(
            [executable, *FLAGS, f"--user-data-dir={self._profile}",
             f"--window-size={width},{height}", "about:blank"],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
            preexec_fn=wire, pass_fds=(3, 4))
        os.close(to_child_r)
        os.close(from_child_w)
        self._messages: queue.Queue[dict[str, Any] | None] = queue.Queue()
        self._events: list[dict[str, Any]] = []
        self._next_id = 0
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        self._stderr: list[str] = []
        threading.Thread(target=self._drain_stderr, daemon=True).start()
        self.session = None
        target = self.send("Target.createTarget", {"url": "about:blank"})["targetId"]
        self.session = self.send("Target.attachToTarget", {"targetId": target,
                                                           "flatten": True})["sessionId"]
        for domain in ("Page", "Runtime", "Log"):
            self.send(f"{domain}.enable")
        self.send("Emulation.setDeviceMetricsOverride", {
            "width": width, "height": height, "deviceScaleFactor": 1, "mobile": False})

    # ---- the pipe ------------------------------------------------------------------------

    def _read(self) -> None:
        buffer = b""
        while True:
            try:
                chunk = os.read(self._from_child, 1 << 20)
            except OSError:
                chunk = b""
            if not chunk:
                self._messages.put(None)
                return
            buffer += chunk
            while b"\0" in buffer:
                message, buffer = buffer.split(b"\0", 1)
                self._messages.put(json.loads(message))

    def _drain_stderr(self) -> None:
        assert self._proc.stderr is not None
        for line in self._proc.stderr:
            self._stderr.append(line.decode(errors="replace").rstrip())

    def _next(self, deadline: float) -> dict[str, Any]:
        try:
            message = self._messages.get(timeout=max(0.01, deadline - time.monotonic()))
        except queue.Empty:
            raise TimeoutError("chromium did not answer in time") from None
        if message is None:
            raise RuntimeError("chromium closed the pipe: " + " | ".join(self._stderr[-5:]))
        return message

    def send(self, method: str, params: dict[str, Any] | None = None) -> dict[str, Any]:
        """One command; its result (events that arrive meanwhile are kept)."""
        self._next_id += 1
        message: dict[str, Any] = {"id": self._next_id, "method": method,
                                   "params": params or {}}
        if self.session is not None:
            message["sessionId"] = self.session
        os.write(self._to_child, json.dumps(message).encode() + b"\0")
        deadline = time.monotonic() + self.timeout
        while True:
            reply = self._next(deadline)
            if reply.get("id") == self._next_id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply.get("result", {})
            self._events.append(reply)

    def wait_for(self, event: str) -> dict[str, Any]:
        deadline = time.monotonic() + self.timeout
        for seen in self._events:
            if seen.get("method") == event:
                return seen
        while True:
            message = self._next(deadline)
            self._events.append(message)
            if message.get("method") == event:
                return message

    # ---- what a test asks ----------------------------------------------------------------

    def errors(self) -> list[str]:
        """Console errors, uncaught exceptions and failed loads (the browser's log)."""
        out = []
        for e in self._events:
            method, params = e.get("method"), e.get("params", {})
            if method == "Runtime.exceptionThrown":
                out.append("exception: " + json.dumps(params.get("exceptionDetails", {}))[:300])
            elif method == "Runtime.consoleAPICalled" and params.get("type") in ("error",
                                                                                  "assert"):
                out.append("console: " + " ".join(str(a.get("value", a.get("description")))
                                                  for a in params.get("args", [])))
            elif method == "Log.entryAdded" and params.get("entry", {}).get("level") == "error":
                entry = params["entry"]
                out.append(f"log: {entry.get('text')} {entry.get('url', '')}".strip())
        return out

    def open(self, url: str, script: str, screenshot: Path | None = None) -> PageReport:
        """Load ``url``, then evaluate ``script`` (an expression; its JSON value is returned)
        and take a screenshot of the top of the page."""
        self._events.clear()  # errors of this page only
        self.send("Page.navigate", {"url": url})
        self.wait_for("Page.loadEventFired")
        value = self.send("Runtime.evaluate", {"expression": script, "returnByValue": True,
                                               "awaitPromise": True})
        if "exceptionDetails" in value:
            raise RuntimeError(f"script failed: {value['exceptionDetails']}")
        shot = None
        if screenshot is not None:
            data = self.send("Page.captureScreenshot", {"format": "png"})["data"]
            screenshot.parent.mkdir(parents=True, exist_ok=True)
            screenshot.write_bytes(base64.b64decode(data))
            shot = screenshot
        return PageReport(value["result"].get("value"), self.errors(), shot)

    def close(self) -> None:
        try:
            self.session = None
            self.send("Browser.close")
        except (RuntimeError, TimeoutError, OSError):
            pass
        try:
            self._proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait()
        for fd in (self._to_child, self._from_child):
            with contextlib.suppress(OSError):
                os.close(fd)
        shutil.rmtree(self._profile, ignore_errors=True)

    def __enter__(self) -> Browser:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()


def main(argv: list[str] | None = None) -> int:
    """``python tests/headless_browser.py PAGE.html SHOT.png``: a screenshot of a page's top,
    with its console errors and broken images listed (exit 1 when there are any)."""
    import argparse

    parser = argparse.ArgumentParser(description=main.__doc__)
    parser.add_argument("page", type=Path)
    parser.add_argument("screenshot", type=Path)
    args = parser.parse_args(argv)
    executable = find_chromium()
    if executable is None:
        print("no chromium (Debian: apt-get install chromium)")
        return 2
    check = ("JSON.stringify(Array.from(document.images).filter(i => !(i.complete && "
             "i.naturalWidth > 0)).map(i => i.alt))")
    with Browser(executable) as browser:
        report = browser.open(args.page.resolve().as_uri(), check, args.screenshot)
    broken = json.loads(report.value)
    for line in report.errors + [f"broken image: {alt}" for alt in broken]:
        print(line)
    print(f"screenshot: {args.screenshot}")
    return 1 if report.errors or broken else 0


if __name__ == "__main__":
    raise SystemExit(main())
