"""The browser operator, driven by a headless Chromium (Debian's, through Playwright): set a
master section's slider on the Meshcat page, check the slave follows, and that the page shows it."""

import json
import shutil
import socket
import subprocess
import sys

import numpy as np
import pytest

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(
        shutil.which("chromium") is None,
        reason="Debian's chromium is not installed (make test installs it as root)",
    ),
]

CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--disable-quic",
]


def free_port():
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]


def image_spread(path):
    import matplotlib.image

    pixels = matplotlib.image.imread(path)[..., :3]
    return float(pixels.std()), len(
        np.unique((pixels * 255).astype(np.uint8).reshape(-1, 3), axis=0)
    )


def test_sliders_in_headless_chromium_move_the_master_and_the_slave_follows(tmp_path):
    playwright = pytest.importorskip("playwright.sync_api")
    summary_path = tmp_path / "browser.json"
    process = subprocess.Popen(
        [
            sys.executable,
            "diagrams/browser_operator.py",
            "--duration",
            "16",
            "--delay",
            "0.1",
            "--meshcat-port",
            str(free_port()),
            "--summary",
            str(summary_path),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        url = process.stdout.readline().strip()
        assert url.startswith("http://localhost:"), process.stderr.read()
        with playwright.sync_playwright() as pw:
            browser = pw.chromium.launch(
                executable_path=shutil.which("chromium"), args=CHROMIUM_ARGS
            )
            page = browser.new_page(viewport={"width": 900, "height": 600})
            page.goto(url)
            slider = page.locator(
                "li.cr.number:has(span.property-name:text-is('master section 2 bend v [rad]'))"
                " input"
            )
            slider.wait_for(state="attached", timeout=30000)
            page.wait_for_timeout(1500)
            page.screenshot(path=str(tmp_path / "before.png"))
            # Typed into the slider's box as a person does (with the controls closed: opening the
            # panel in headless Chromium's software GL dropped Meshcat's connection in our runs).
            slider.evaluate("el => { el.value = '0.5'; el.dispatchEvent(new Event('change')); }")
            page.wait_for_timeout(5000)
            connected = (
                page.evaluate("getComputedStyle(document.getElementById('status-message')).display")
                == "none"
            )
            page.screenshot(path=str(tmp_path / "after.png"))
            browser.close()
        process.wait(timeout=120)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    assert process.returncode == 0 and connected
    summary = json.loads(summary_path.read_text())
    assert summary["sliders"][7] == pytest.approx(0.5)
    assert summary["master_configuration"][7] > 0.4  # the hand took the device there
    assert (
        summary["slave_section_bends"][7] > 0.2
    )  # and the slave followed (V of its distal section)
    for name in ("before.png", "after.png"):
        spread, colours = image_spread(tmp_path / name)
        assert spread > 0.02 and colours > 50, name  # not blank
    before = matplotlib_pixels(tmp_path / "before.png")
    after = matplotlib_pixels(tmp_path / "after.png")
    changed = (np.abs(after - before).max(axis=2) > 0.1).mean()
    assert changed > 5e-4, changed  # the page shows the motion (hundreds of pixels)


def set_slider(page, name, value):
    slider = page.locator(f"li.cr.number:has(span.property-name:text-is('{name}')) input")
    slider.wait_for(state="attached", timeout=30000)
    slider.evaluate(f"el => {{ el.value = '{value}'; el.dispatchEvent(new Event('change')); }}")


def test_the_master_program_takes_the_browser_operator(tmp_path):
    """``continuum-drake master --operator browser`` over LCM: the page's slider moves the slave."""
    playwright = pytest.importorskip("playwright.sync_api")
    import os

    env = dict(
        os.environ, CONTINUUM_DRAKE_KEY="the shared key of the browser test", PYTHONUNBUFFERED="1"
    )
    url = f"udpm://239.255.76.67:{25000 + (os.getpid() * 13) % 20000}?ttl=0"
    common = [sys.executable, "-m", "continuum_drake.tools.cli"]
    link = ["--lcm-url", url, "--session", str(os.getpid()), "--delay", "0.1"]
    slave = subprocess.Popen(
        common
        + [
            "slave",
            *link,
            "--experiment",
            "max_length",
            "--duration",
            "13",
            "--summary",
            str(tmp_path / "slave.json"),
        ],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    master = subprocess.Popen(
        common
        + [
            "master",
            *link,
            "--experiment",
            "max_length",
            "--duration",
            "12",
            "--operator",
            "browser",
            "--meshcat-port",
            str(free_port()),
        ],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        page_url = None
        for line in master.stderr:
            if "the operator's page is" in line:
                page_url = line.split()[-1]
            if "found after" in line:
                break
        assert page_url is not None
        with playwright.sync_playwright() as pw:
            browser = pw.chromium.launch(
                executable_path=shutil.which("chromium"), args=CHROMIUM_ARGS
            )
            page = browser.new_page()
            page.goto(page_url)
            set_slider(page, "master section 2 bend v [rad]", "0.5")
            page.wait_for_timeout(500)
            browser.close()
        master.stderr.read()
        assert master.wait(timeout=120) == 0 and slave.wait(timeout=60) == 0
    finally:
        for process in (master, slave):
            if process.poll() is None:
                process.kill()
                process.wait()
    s = json.loads((tmp_path / "slave.json").read_text())
    assert s["final_distance_from_rest"] > 0.2  # the slave holds the bend the person set


def matplotlib_pixels(path):
    import matplotlib.image

    return matplotlib.image.imread(path)[..., :3].astype(float)
