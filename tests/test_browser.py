"""Real-browser tests of the chapter-4 panels: JupyterLab + headless Debian Chromium (Playwright).

JupyterLab is started on a free local port over a temporary copy of the chapter-4 notebook
(its own config, runtime, settings and workspace folders, so nothing of the user's is read or
written). Chromium (``/usr/bin/chromium``, never downloaded) opens the notebook, runs all
cells, moves the zeta slider with the keyboard on its handle, and the test checks that the
figures-of-merit readout becomes exactly what ``labkit.ui.sliders.ch4.update`` computes for the
new slider value; a second test drags the desired pole on the ipympl z-plane
(``labkit.ui.drag``) with the mouse and checks that the design and the step response follow.
Skipped when Chromium or Playwright is missing, except under CI (``CI``
set), where that is a failure.
"""

from __future__ import annotations

import cmath
import contextlib
import json
import re
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

from labkit.io.paths import PROJECT_ROOT

CHROMIUM = Path("/usr/bin/chromium")
NOTEBOOK = PROJECT_ROOT / "notebooks" / "04_pole_placement.ipynb"
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run",
                 "--disable-quic"]
ZETA_PRESSES = 15          # ArrowRight presses on the zeta handle (step 0.005 each)


def _need(condition: bool, reason: str):
    if not condition:
        if os.environ.get("CI"):
            pytest.fail(reason + " and CI is set: the browser test must run in CI")
        pytest.skip(reason)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_http(url: str, proc: subprocess.Popen, timeout: float, log: Path) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            tail = log.read_text(errors="replace")[-3000:]
            raise RuntimeError(f"jupyter lab exited with code {proc.returncode}:\n{tail}")
        try:
            with urllib.request.urlopen(url, timeout=2) as r:
                if r.status == 200:
                    return
        except OSError:
            pass
        time.sleep(0.3)
    raise TimeoutError(f"jupyter lab did not answer {url} within {timeout:.0f} s")


@pytest.fixture
def lab_server(tmp_path):
    """A JupyterLab server over a temporary copy of the chapter-4 notebook."""
    with _lab(tmp_path, NOTEBOOK) as server:
        yield server


@contextlib.contextmanager
def _lab(tmp_path, notebook: Path, locale: str | None = None):
    """JupyterLab over a temporary copy of ``notebook`` (in JupyterLab's ``locale``)."""
    root = tmp_path / "root"
    root.mkdir()
    # a clean copy: no outputs and no saved widget state (the stored panels of the static view
    # would otherwise be on the page, stale, until Run All replaces them)
    nb = json.loads(notebook.read_text(encoding="utf-8"))
    nb["metadata"].pop("widgets", None)
    for cell in nb["cells"]:
        if cell["cell_type"] == "code":
            cell["outputs"], cell["execution_count"] = [], None
    (root / notebook.name).write_text(json.dumps(nb), encoding="utf-8")
    if locale:                            # Settings > Language, as a user would choose it
        lang = tmp_path / "settings" / "@jupyterlab" / "translation-extension"
        lang.mkdir(parents=True)
        (lang / "plugin.jupyterlab-settings").write_text(json.dumps({"locale": locale}))
    # render every cell (JupyterLab 4 skips the rendering of cells outside the viewport: their
    # text reads empty and an ipympl canvas there stays 0 x 0 until scrolled to)
    tracker = tmp_path / "settings" / "@jupyterlab" / "notebook-extension"
    tracker.mkdir(parents=True)
    (tracker / "tracker.jupyterlab-settings").write_text('{"windowingMode": "none"}')
    port, token = _free_port(), secrets.token_hex(16)
    env = dict(os.environ)
    env.update(JUPYTER_CONFIG_DIR=str(tmp_path / "config"),
               JUPYTER_RUNTIME_DIR=str(tmp_path / "runtime"),
               JUPYTERLAB_SETTINGS_DIR=str(tmp_path / "settings"),
               JUPYTERLAB_WORKSPACES_DIR=str(tmp_path / "workspaces"),
               PYTHONPATH=str(PROJECT_ROOT) + os.pathsep + env.get("PYTHONPATH", ""))
    log = open(tmp_path / "jupyter.log", "wb")
    cmd = [sys.executable, "-m", "jupyterlab", "--no-browser", f"--port={port}",
           "--ip=127.0.0.1", f"--IdentityProvider.token={token}",
           f"--ServerApp.root_dir={root}", "--ServerApp.port_retries=0",
           "--LabApp.news_url=", "--LabApp.extension_manager=readonly",
           "--LabApp.check_for_updates_class=jupyterlab.NeverCheckForUpdate"]
    if hasattr(os, "geteuid") and os.geteuid() == 0:
        cmd.append("--allow-root")       # containers and CI runners often run as root
    proc = subprocess.Popen(cmd, cwd=root, env=env, stdout=log, stderr=subprocess.STDOUT,
                            start_new_session=True)
    try:
        _wait_http(f"http://127.0.0.1:{port}/api/status?token={token}", proc, timeout=45,
                   log=tmp_path / "jupyter.log")
        yield f"http://127.0.0.1:{port}", token, tmp_path / "jupyter.log"
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGTERM)
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(timeout=5)
        log.close()


def _wait_kernel_idle(page, timeout: float = 60.0) -> None:
    """Accept the "Select Kernel" dialog if JupyterLab shows it, wait for an idle kernel."""
    idle = page.locator(".jp-StatusBar-TextItem", has_text="| Idle")
    accept = page.locator(".jp-Dialog .jp-mod-accept")
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if accept.count():
            accept.first.click()
        elif idle.count():
            time.sleep(0.5)                  # a dialog may still be on its way
            if not accept.count() and idle.count():
                return
        time.sleep(0.2)
    raise TimeoutError("the notebook's kernel did not become idle")


def _run_all(page, attempts: int = 3) -> None:
    """Run > Run All Cells, and make sure the kernel really started on the first cell (a
    click while the kernel is still connecting is dropped by JupyterLab): retry if not."""
    first_prompt = page.locator(".jp-CodeCell .jp-InputPrompt").first
    busy = page.locator(".jp-StatusBar-TextItem", has_text="| Busy")
    for _ in range(attempts):
        _wait_kernel_idle(page)
        page.locator(".lm-MenuBar-itemLabel",
                     has_text=re.compile(r"^(Run|Executar)$")).first.click()
        page.locator("li.lm-Menu-item[data-command='runmenu:run-all']").click()
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:
            text = first_prompt.inner_text()
            if busy.count() or "*" in text or any(ch.isdigit() for ch in text):
                return
            time.sleep(0.3)
    raise TimeoutError("Run All Cells did not start the notebook's kernel")


@contextlib.contextmanager
def _notebook_page(pw, base: str, token: str, name: str):
    """Headless Chromium on JupyterLab's page of the notebook ``name``, its cells attached."""
    browser = pw.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS,
                                 headless=True)
    try:
        page = browser.new_page(viewport={"width": 1400, "height": 1000})
        page.set_default_timeout(60_000)
        page.goto(f"{base}/lab/tree/{name}?token={token}")
        page.wait_for_selector(".jp-NotebookPanel .jp-Cell", state="attached")
        yield page
    finally:
        browser.close()


def _readout(page) -> str:
    # JupyterLab does not render cells outside the viewport (innerText is then empty)
    pre = page.locator(".lk-readout pre")
    pre.scroll_into_view_if_needed()
    return pre.inner_text().strip()


def _playwright():
    _need(CHROMIUM.exists(), f"{CHROMIUM} not found (apt-get install chromium)")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        _need(False, "playwright is not installed (pip install playwright)")
    return sync_playwright


def test_chapter4_slider_in_browser(lab_server):
    sync_playwright = _playwright()
    from labkit.ui.sliders import ch4

    base, token, _log = lab_server
    with sync_playwright() as pw, _notebook_page(pw, base, token, NOTEBOOK.name) as page:
        _run_all(page)

        try:
            # the <pre> is attached before the first callback has filled it: wait for text
            page.wait_for_function(
                "() => { const e = document.querySelector('.lk-readout pre');"
                " return e && e.textContent.includes('overshoot'); }", timeout=90_000)
        except Exception:
            page.screenshot(path=str(_log.parent / "failure.png"))
            raise
        before = _readout(page)
        assert "overshoot" in before

        zeta_box = page.locator(".lk-slider-zeta")
        zeta0 = float(zeta_box.locator(".widget-readout").inner_text())
        wn = float(page.locator(".lk-slider-wn .widget-readout").inner_text())
        expected0 = ch4.update(ch4.default_state(), zeta=zeta0, wn=wn, Ts=1e-3)
        assert before == expected0.readout

        handle = zeta_box.locator(".noUi-handle")
        handle.focus()
        for _ in range(ZETA_PRESSES):
            handle.press("ArrowRight")
        zeta1 = round(zeta0 + 0.005 * ZETA_PRESSES, 3)
        page.wait_for_function(
            "z => document.querySelector('.lk-slider-zeta .widget-readout')"
            ".textContent.trim() === z", arg=f"{zeta1:.3f}", timeout=30_000)
        expected = ch4.update(ch4.default_state(), zeta=zeta1, wn=wn, Ts=1e-3)
        title = expected.readout.splitlines()[0]
        page.wait_for_function(
            "t => { const e = document.querySelector('.lk-readout pre');"
            " return e && e.textContent.startsWith(t); }", arg=title, timeout=30_000)
        # let the kernel finish the queued moves: the readout must settle on zeta1
        page.wait_for_function(
            "t => document.querySelector('.lk-readout pre').textContent.trim() === t",
            arg=expected.readout, timeout=30_000)
        after = _readout(page)

    assert after == expected.readout
    assert after != before
    # the design says: more damping, less overshoot (7.70 % -> 4.39 % at zeta 0.70)
    assert expected.overshoot < expected0.overshoot
    ov_line = next(line for line in after.splitlines() if line.startswith("overshoot"))
    assert f"{expected.overshoot:.2f} %" in ov_line and ov_line.endswith("PASS")


DRAG_PX = 45          # how far down (towards the real axis) the pole is dragged, CSS pixels


def _drag_readout(page) -> str:
    pre = page.locator(".lk-drag-readout pre")
    pre.scroll_into_view_if_needed()
    return pre.inner_text().strip()


def _pole_of(readout: str) -> complex:
    """The desired pole from the readout's first line (``... p=0.865516+0.142656j``)."""
    return complex(readout.splitlines()[0].split("p=")[1].strip())


def test_chapter4_drag_pole_in_browser(lab_server):
    """Grab the desired pole on the z-plane (ipympl canvas), drag it towards the real axis:
    the readout becomes the design for the new pole (more damping: less overshoot) and the
    step-response panel is redrawn."""
    sync_playwright = _playwright()
    from labkit.ui.sliders import ch4

    base, token, _log = lab_server
    with sync_playwright() as pw, _notebook_page(pw, base, token, NOTEBOOK.name) as page:
        _run_all(page)
        try:
            page.wait_for_function(
                "() => { const e = document.querySelector('.lk-drag-readout pre');"
                " return e && e.textContent.includes('overshoot'); }", timeout=90_000)
            canvas = page.locator(".lk-drag .jupyter-matplotlib-canvas-div canvas").last
            canvas.scroll_into_view_if_needed()
            canvas.wait_for(state="visible")
        except Exception:
            page.screenshot(path=str(_log.parent / "failure.png"))
            raise
        before = _drag_readout(page)
        pre = page.locator(".lk-drag-readout pre")
        px, py = float(pre.get_attribute("data-px")), float(pre.get_attribute("data-py"))
        fig_w = float(pre.get_attribute("data-w"))
        time.sleep(1.0)                       # let the first frame arrive on the canvas
        box = canvas.bounding_box()
        scale = box["width"] / fig_w          # CSS pixels per figure pixel
        x0, y0 = box["x"] + px * scale, box["y"] + py * scale
        shot0 = canvas.screenshot()
        page.mouse.move(x0, y0)
        page.mouse.down()
        page.mouse.move(x0, y0 + DRAG_PX / 2, steps=4)
        page.mouse.move(x0, y0 + DRAG_PX, steps=4)
        page.mouse.up()
        try:
            page.wait_for_function(
                "t => document.querySelector('.lk-drag-readout pre').textContent.trim() !== t",
                arg=before, timeout=30_000)
        except Exception:
            page.screenshot(path=str(_log.parent / "failure.png"))
            raise
        time.sleep(1.5)                       # the last moves and the redraw
        after = _drag_readout(page)
        shot1 = canvas.screenshot()

    p0, p1 = _pole_of(before), _pole_of(after)
    assert p1.imag < p0.imag - 0.01, (p0, p1)           # dragged down, towards the real axis
    assert abs(p1.real - p0.real) < 0.01, (p0, p1)      # a vertical drag
    exp0 = ch4.update(ch4.default_state(), Ts=1e-3, radius=abs(p0), angle=cmath.phase(p0))
    exp1 = ch4.update(ch4.default_state(), Ts=1e-3, radius=abs(p1), angle=cmath.phase(p1))
    ov = float(next(line for line in after.splitlines() if line.startswith("overshoot")).split()[1])
    assert ov == pytest.approx(exp1.overshoot, abs=0.02)  # the readout is the new design
    assert exp1.overshoot < exp0.overshoot               # more damping, less overshoot
    assert shot1 != shot0                                # the figure was redrawn


PT_NOTEBOOK = PROJECT_ROOT / "notebooks" / "pt_BR" / "00_start_here.ipynb"


def test_a_pt_BR_notebook_in_jupyterlab_in_portuguese(tmp_path):
    """The Portuguese edition's first notebook in JupyterLab with its language pack: JupyterLab
    speaks Portuguese, the notebook's text is its catalog's, and Run All runs it through with
    labkit speaking Portuguese."""
    sync_playwright = _playwright()
    from labkit.course import catalogs
    (src,) = [s for s in catalogs.sources("pt_BR") if s.path.name == PT_NOTEBOOK.name]
    table = catalogs.translations(src, "pt_BR")
    heading = next(v for (ctx, en), v in table.items() if en.startswith("# "))
    with _lab(tmp_path, PT_NOTEBOOK, locale="pt_BR") as (base, token, log), \
            sync_playwright() as pw, _notebook_page(pw, base, token, PT_NOTEBOOK.name) as page:
        try:
            # the language pack (4.5.post3, the newest) translates JupyterLab's panels, dialogs
            # and menus; it has no entries for the menu bar's own labels ("File", "Kernel":
            # counted in its jupyterlab.json), which stay English
            page.wait_for_selector(".jp-DirListing-headerItem")
            headers = page.locator(".jp-DirListing-headerItem").all_inner_texts()
            assert any("Nome" in h for h in headers), headers
            page.locator(".lm-MenuBar-itemLabel",
                         has_text=re.compile(r"^(Run|Executar)$")).first.click()
            item = page.locator("li.lm-Menu-item[data-command='runmenu:run-all'] "
                                ".lm-Menu-itemLabel").inner_text().strip()
            assert item == "Executar todas as células", item
            page.keyboard.press("Escape")
            assert heading.lstrip("# ").strip() in page.locator(".jp-NotebookPanel h1").first \
                .inner_text()
            _run_all(page)
            last = page.locator(".jp-CodeCell .jp-InputPrompt").last
            page.wait_for_function(
                "(el) => /\\d/.test(el.textContent)", arg=last.element_handle(), timeout=180_000)
            text = page.locator(".jp-NotebookPanel").inner_text()
            assert "Traceback" not in text
            outputs = "\n".join(page.locator(".jp-OutputArea-output").all_inner_texts())
            assert "o teste oculto avalia" in outputs, outputs[:2000]   # labkit's check, in pt
        except Exception:
            page.screenshot(path=str(log.parent / "failure.png"))
            raise
