"""The web app in Debian's chromium against the live service (redis-server, uvicorn, a Celery worker).

One stack with API keys for alice and bob. Through the page, alice is refused a file that is
no image (in the API's words), uploads a scene zip and watches its progress move while the API
restarts under the page's events stream, sees the mesh drawn (not a blank canvas), looks
through training cameras by keyboard and mouse (the picture changes), loads the splats, reloads
(the URL keeps the camera), follows a job that fails (its error shows) and deletes it after a
confirmation; bob cannot reach alice's job. Screenshots of each page go to
$G4SPLAT_WEB_SCREENSHOTS (scripts/web_screenshots.sh: docs/web/).
"""

from __future__ import annotations

import httpx
import numpy as np
import pytest
from browser import launch, mean_abs_difference, pixel_std, screenshot_dir
from PIL import Image

from g4splat.core.settings import hash_api_key

pytestmark = [pytest.mark.integration, pytest.mark.timeout(1500)]

ALICE, BOB = "alice-web-key", "bob-web-key"
# A blank canvas has a standard deviation of 0; the mesh over the background gives tens.
MIN_CANVAS_STD = 8.0
# Mean absolute change per pixel value (0-255) when the viewer moves to another camera.
MIN_VIEW_CHANGE = 3.0
# A --preset test job takes under a minute on an idle laptop; a shared CI machine can be 5x slower.
JOB_TIMEOUT_MS = 600_000
TRACK_PROGRESS = """() => {
  window.__progress = [];
  window.__modes = [];
  new MutationObserver(() => {
    for (const id of ['upload-progress', 'job-progress']) {
      const el = document.getElementById(id);
      if (el) window.__progress.push([id, el.value]);
    }
    const mode = document.getElementById('live-mode');
    if (mode && mode.dataset.mode) window.__modes.push(mode.dataset.mode);
  }).observe(document.body, {subtree: true, childList: true, attributes: true, characterData: true});
}"""


def _use_key(page, key: str) -> None:
    page.fill("#api-key", key)
    page.click(".key-form button")


def _stage_screenshot(page) -> bytes:
    return page.locator("#viewer-stage").screenshot()


def _wide_enough(page) -> bool:
    return page.evaluate("document.documentElement.scrollWidth <= window.innerWidth + 1")


def test_the_web_app_in_a_real_browser(service_processes, scene_zip, tmp_path):
    from playwright.sync_api import expect, sync_playwright

    service = service_processes
    service.extra_env["G4SPLAT_API_KEYS"] = f"alice:{hash_api_key(ALICE)},bob:{hash_api_key(BOB)}"
    service.start_redis()
    service.start_api()
    # The reconstruction worker starts only after the API has restarted under the page's open
    # events stream (below): a test-preset job can finish in seconds, before a restart could
    # interrupt its stream.
    shots = screenshot_dir(tmp_path)
    bad_file = tmp_path / "notes.txt"
    bad_file.write_text("these are notes, not a photo\n")
    api_refusal = httpx.post(
        f"{service.api_url}/v1/jobs", files={"files": ("notes.txt", bad_file.read_bytes())},
        headers={"Authorization": f"Bearer {ALICE}"},
    ).json()["error"]

    with sync_playwright() as pw:
        browser = launch(pw)
        page = browser.new_page(viewport={"width": 1280, "height": 900})
        errors: list[str] = []
        page.on("pageerror", lambda exc: errors.append(str(exc)))
        page.goto(f"{service.api_url}/")

        # Without a key the list says what the API says; with alice's it is empty.
        expect(page.locator("#job-list").locator("xpath=..").locator(".error")).to_contain_text("missing_api_key")
        _use_key(page, ALICE)
        expect(page.locator("#job-list")).to_contain_text("No jobs yet")
        expect(page.locator("#opt-method option").first).to_contain_text("(server default)")

        # A file that is no image: the API's message, naming the file and the reason.
        page.set_input_files("#files", str(bad_file))
        page.click("#submit-job")
        refusal = page.locator(".submit-status .error")
        expect(refusal).to_contain_text(f"{api_refusal['code']}: {api_refusal['message']}")
        assert "notes.txt" in api_refusal["message"]
        page.screenshot(path=str(shots / "submit-refused.jpg"), full_page=True, quality=80)
        page.click(".file-list button")

        # The scene zip: upload progress, then the job page, progress moving to the end.
        page.evaluate(TRACK_PROGRESS)
        page.set_input_files("#files", str(scene_zip))
        page.select_option("#opt-method", "2dgs")
        page.select_option("#opt-preset", "test")
        page.click("#submit-job")
        page.wait_for_url("**/#/jobs/*", timeout=60_000)
        job_id = page.url.rsplit("/", 1)[-1]
        expect(page.locator("#live-mode")).to_have_text("live", timeout=30_000)

        # The API restarts under the open events stream of the queued job: the page reconnects
        # or polls meanwhile, then follows the job live again once a worker takes it.
        service.stop("api")
        page.wait_for_function("window.__modes.some((m) => m !== 'live')", timeout=30_000)
        service.start_api()
        service.start_reconstruct_worker()
        page.wait_for_function("Number(document.getElementById('job-progress')?.value) > 0", timeout=120_000)
        page.screenshot(path=str(shots / "job-running.jpg"), full_page=True, quality=80)
        expect(page.locator(".badge.status-succeeded")).to_be_visible(timeout=JOB_TIMEOUT_MS)
        expect(page.locator("#job-progress-text")).to_contain_text("100 %")
        progress = page.evaluate("window.__progress")
        upload = [v for k, v in progress if k == "upload-progress"]
        job = [v for k, v in progress if k == "job-progress"]
        assert upload and max(upload) == pytest.approx(1.0), progress
        assert len({round(v, 3) for v in job}) >= 3 and job[-1] == pytest.approx(1.0), job
        modes = page.evaluate("window.__modes")
        assert modes[0] == "live" and {"reconnecting", "polling"} & set(modes) and modes[-1] == "ended", modes
        ran = page.locator(".timeline .stage-done")
        assert ran.count() >= 5
        expect(page.locator(".timeline .stage-done .stage-time").first).not_to_be_empty()

        # The mesh, drawn: not a blank canvas.
        page.wait_for_selector("#viewer-stage[data-ready=true][data-layer=mesh]", timeout=120_000)
        page.wait_for_timeout(1500)
        overview = _stage_screenshot(page)
        assert pixel_std(overview) > MIN_CANVAS_STD
        page.screenshot(path=str(shots / "job.jpg"), full_page=True, quality=80)
        for artifact in ("mesh.glb", "mesh.ply", "splats_3dgs.ply"):
            expect(page.locator("#downloads")).to_contain_text(f"Download {artifact}")

        # Keyboard: Tab reaches a camera of the strip; Enter looks through it.
        page.focus("#fit-view")
        for _ in range(40):
            page.keyboard.press("Tab")
            if page.evaluate("document.activeElement.classList.contains('thumb')"):
                break
        camera = page.evaluate("document.activeElement.dataset.camera")
        assert camera, "Tab never reached the photo strip"
        page.keyboard.press("Enter")
        expect(page.locator(f".thumb[data-camera='{camera}']")).to_have_attribute("aria-pressed", "true")
        page.wait_for_timeout(1000)
        through_camera = _stage_screenshot(page)
        assert mean_abs_difference(overview, through_camera) > MIN_VIEW_CHANGE
        assert pixel_std(through_camera) > MIN_CANVAS_STD
        assert f"camera={camera}" in page.url

        # A mouse click on another camera moves the view again.
        other = page.locator(f".thumb:not([data-camera='{camera}'])").first
        other.click()
        expect(other).to_have_attribute("aria-pressed", "true")
        page.wait_for_timeout(1000)
        assert mean_abs_difference(_stage_screenshot(page), through_camera) > MIN_VIEW_CHANGE
        page.locator(f".thumb[data-camera='{camera}']").click()
        page.wait_for_timeout(1000)

        # The splats load into the same viewer.
        page.click("button[data-layer=splats]")
        page.wait_for_selector("#viewer-stage[data-layer=splats]", timeout=120_000)
        assert int(page.get_attribute("#viewer-stage", "data-splats")) > 0
        assert "layer=splats" in page.url
        page.click("button[data-layer=mesh]")
        page.wait_for_selector("#viewer-stage[data-layer=mesh]")

        # A reload keeps the chosen camera (the URL holds it).
        page.reload()
        assert page.input_value("#api-key") == ALICE
        page.wait_for_selector("#viewer-stage[data-ready=true]", timeout=120_000)
        expect(page.locator(f".thumb[data-camera='{camera}']")).to_have_attribute("aria-pressed", "true")
        page.wait_for_timeout(1000)
        assert mean_abs_difference(_stage_screenshot(page), through_camera) < MIN_VIEW_CHANGE
        with page.expect_download() as got:
            page.get_by_role("button", name="Download mesh.glb").click()
        assert got.value.suggested_filename == "mesh.glb"

        # Readable at 375 px: nothing wider than the screen.
        page.set_viewport_size({"width": 375, "height": 800})
        page.wait_for_timeout(500)
        assert _wide_enough(page)
        page.screenshot(path=str(shots / "job-375px.jpg"), full_page=True, quality=80)

        # The job list, with the job.
        page.goto(f"{service.api_url}/#/")
        expect(page.locator(f"[data-job='{job_id}']")).to_contain_text("succeeded")
        assert _wide_enough(page)
        page.set_viewport_size({"width": 1280, "height": 900})
        page.screenshot(path=str(shots / "jobs.jpg"), full_page=True, quality=80)

        # A job that fails (two photos of noise cannot be posed) shows its error as the record words it.
        noise = []
        for seed in (0, 1):
            noise.append(tmp_path / f"noise_{seed}.png")
            pixels = np.random.default_rng(seed).integers(0, 256, (120, 160, 3), dtype=np.uint8)
            Image.fromarray(pixels).save(noise[-1])
        page.set_input_files("#files", [str(p) for p in noise])
        page.click("#submit-job")
        page.wait_for_url("**/#/jobs/*", timeout=60_000)
        failed_id = page.url.rsplit("/", 1)[-1]
        expect(page.locator(".badge.status-failed")).to_be_visible(timeout=JOB_TIMEOUT_MS)
        failed = httpx.get(f"{service.api_url}/v1/jobs/{failed_id}", headers={"Authorization": f"Bearer {ALICE}"}).json()
        expect(page.locator("section .error").first).to_contain_text(failed["error"]["message"])
        page.screenshot(path=str(shots / "job-failed.jpg"), full_page=True, quality=80)

        # Deleting asks first; "Keep it" keeps the job, confirming removes it from the list.
        page.goto(f"{service.api_url}/#/")
        row = page.locator(f"[data-job='{failed_id}']")
        row.get_by_role("button", name="Delete").click()
        page.locator("dialog.confirm").get_by_role("button", name="Keep it").click()
        expect(row).to_be_visible()
        row.get_by_role("button", name="Delete").click()
        page.locator("dialog.confirm").get_by_role("button", name="Delete job").click()
        expect(row).to_have_count(0)
        gone = httpx.get(f"{service.api_url}/v1/jobs/{failed_id}", headers={"Authorization": f"Bearer {ALICE}"})
        assert gone.status_code == 404

        # Bob, in his own session, cannot reach alice's job.
        bob = browser.new_page(viewport={"width": 1280, "height": 900})
        bob.goto(f"{service.api_url}/")
        _use_key(bob, BOB)
        expect(bob.locator("#job-list")).to_contain_text("No jobs yet")
        bob.goto(f"{service.api_url}/#/jobs/{job_id}")
        expect(bob.locator(".error")).to_contain_text(f"job_not_found: no job {job_id}")
        assert not errors, errors
        browser.close()
