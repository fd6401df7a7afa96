"""The web app's committed bundle (g4splat/api/web/) is what its sources build to."""

from __future__ import annotations

import shutil
import subprocess

import pytest

from g4splat.api.routes.web import WEB_DIR


def test_the_committed_bundle_matches_the_sources(repo_root):
    web = repo_root / "services" / "reconstructor" / "web"
    node = shutil.which("node")
    if node is None:
        pytest.skip("node is not installed (scripts/setup.sh installs it)")
    if not (web / "node_modules" / "esbuild").is_dir():
        pytest.skip("the web app's npm packages are not installed (scripts/setup.sh runs `npm ci` in services/reconstructor/web)")
    done = subprocess.run([node, "build.mjs", "--check"], cwd=web, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "matches the sources" in done.stdout


def test_the_bundle_names_no_remote_resource():
    texts = [p.read_text(encoding="utf-8") for p in WEB_DIR.rglob("*") if p.suffix in (".html", ".css")]
    assert texts and not any("//cdn" in t or "https://" in t or "http://" in t for t in texts)
    page = (WEB_DIR / "index.html").read_text(encoding="utf-8")
    for asset in ("/assets/app-", "/assets/style-"):
        assert asset in page
