from __future__ import annotations

import zipfile

import numpy as np
import pytest
from ingest_helpers import job, texture, write_photos
from PIL import Image

from g4splat.core.errors import UserError
from g4splat.ingest.images import read_photo, working_size
from g4splat.ingest.sources import natural_sorted
from g4splat.ingest.stage import IngestStage
from g4splat.job.layout import INGESTED_SCENE_DIR

_ORIENTATION, _EXIF_IFD, _FOCAL_35MM = 0x0112, 0x8769, 0xA405


def ingest(input_path, out_dir, **ingest_config):
    ctx = job(input_path, out_dir, ingest=ingest_config)
    return IngestStage().run(ctx), out_dir / INGESTED_SCENE_DIR, ctx


def write_rotated_jpeg(path, rgb, orientation: int):
    """Store `rgb` so that a viewer applying EXIF `orientation` shows it upright."""
    stored = {6: Image.Transpose.ROTATE_90, 8: Image.Transpose.ROTATE_270, 3: Image.Transpose.ROTATE_180}
    exif = Image.Exif()
    exif[_ORIENTATION] = orientation
    exif.get_ifd(_EXIF_IFD)[_FOCAL_35MM] = 28
    Image.fromarray(rgb).transpose(stored[orientation]).save(path, quality=98, subsampling=0, exif=exif.tobytes())


def test_natural_order_follows_numbers_and_timestamps():
    assert natural_sorted(["img10.jpg", "img2.jpg", "IMG1.jpg", "img02.jpg"]) == [
        "IMG1.jpg", "img02.jpg", "img2.jpg", "img10.jpg"
    ]  # fmt: skip
    tum = ["1341847981.726650.png", "1341847980.722988.png", "1341847990.810771.png"]
    assert natural_sorted(tum) == sorted(tum)


def test_working_size_caps_the_longer_side():
    assert working_size(3072, 2048, 1024) == (1024, 683)
    assert working_size(1080, 1920, 960) == (540, 960)
    assert working_size(640, 480, 960) == (640, 480)


@pytest.mark.parametrize("orientation", [3, 6, 8])
def test_exif_orientation_is_applied_and_removed(tmp_path, orientation):
    upright = texture(3, 40, 24)
    write_rotated_jpeg(tmp_path / "phone.jpg", upright, orientation)
    photo = read_photo(tmp_path / "phone.jpg")
    assert photo.size == (40, 24) and photo.reoriented
    error = np.abs(photo.rgb.astype(int) - upright).mean()
    flipped = np.abs(photo.rgb[::-1, ::-1].astype(int) - upright).mean()
    assert error < 4 and error < flipped / 5
    kept = Image.Exif()
    kept.load(photo.exif)
    assert kept.get(_ORIENTATION, 1) == 1
    assert kept.get_ifd(_EXIF_IFD)[_FOCAL_35MM] == 28, "the focal length prior survives for COLMAP"


def test_folder_ingest_orients_resizes_and_ignores_other_files(tmp_path):
    src = tmp_path / "photos"
    write_photos(src, ["a10.png", "a2.png", "a1.jpg"], width=120, height=80)
    write_rotated_jpeg(src / "a3.jpg", texture(9, 120, 80), 6)
    (src / "notes.txt").write_text("not a photo")
    (src / ".DS_Store").write_bytes(b"\x00")
    summary, scene, ctx = ingest(src, tmp_path / "out", max_image_size=60)
    names = sorted(p.name for p in (scene / "images").iterdir())
    assert names == ["a1.jpg", "a10.png", "a2.png", "a3.jpg"]
    assert summary["images"] == 4 and summary["resized"] == 4 and not summary["posed"]
    assert summary["sizes"] == [[60, 40]]
    for name in names:
        with Image.open(scene / "images" / name) as im:
            assert im.size == (60, 40)
            assert im.getexif().get(_ORIENTATION, 1) == 1
    assert any("notes.txt" in n for n in ctx.notes)


def test_webp_photos_are_refused_not_converted(tmp_path):
    src = tmp_path / "photos"
    write_photos(src, ["a1.jpg", "a2.png"])
    Image.fromarray(texture(5, 64, 48)).save(src / "a3.webp")
    with pytest.raises(UserError, match="WEBP photos are not accepted; convert them") as err:
        ingest(src, tmp_path / "out")
    assert err.value.code == "unsupported_media_type"


def test_small_photos_are_copied_byte_for_byte(tmp_path):
    src = tmp_path / "photos"
    write_photos(src, ["x.jpg", "y.jpg"])
    _, scene, _ = ingest(src, tmp_path / "out", max_image_size=640)
    assert (scene / "images" / "x.jpg").read_bytes() == (src / "x.jpg").read_bytes()


def test_zip_of_a_nested_photo_folder(tmp_path):
    photos = write_photos(tmp_path / "holiday", ["p1.png", "p2.png", "p3.png"])
    archive = tmp_path / "upload.zip"
    with zipfile.ZipFile(archive, "w") as zf:
        for p in photos:
            zf.write(p, f"holiday/{p.name}")
        zf.writestr("__MACOSX/holiday/._p1.png", b"junk")
    summary, scene, _ = ingest(archive, tmp_path / "out")
    assert summary["input"] == "image_folder" and summary["from_zip"]
    assert sorted(p.name for p in (scene / "images").iterdir()) == ["p1.png", "p2.png", "p3.png"]
    assert not (tmp_path / "out" / "work" / "ingest" / "unpacked").exists(), "unpacked files are cleaned up"


def test_a_zip_entry_outside_the_archive_refuses_the_zip(tmp_path):
    photos = write_photos(tmp_path / "holiday", ["p1.png", "p2.png"])
    archive = tmp_path / "upload.zip"
    with zipfile.ZipFile(archive, "w") as zf:
        for p in photos:
            zf.write(p, f"holiday/{p.name}")
        zf.writestr("../escape.png", b"outside")
    with pytest.raises(UserError, match="points outside the archive") as err:
        ingest(archive, tmp_path / "out")
    assert err.value.code == "unsafe_zip_entry"
    assert not (tmp_path / "escape.png").exists() and not (tmp_path / "out" / "work" / "escape.png").exists()
    assert not (tmp_path / "out" / "work" / "ingest" / "unpacked").exists(), "nothing is extracted"


def test_zip_of_a_scene_folder_keeps_its_split(tmp_path):
    root = tmp_path / "scene"
    write_photos(root / "images", ["v0.png", "v1.png", "v2.png"])
    (root / "split.json").write_text('{"train": ["v0.png", "v2.png"], "test": ["v1.png"]}')
    archive = tmp_path / "scene.zip"
    with zipfile.ZipFile(archive, "w") as zf:
        for p in root.rglob("*"):
            if p.is_file():
                zf.write(p, p.relative_to(tmp_path).as_posix())
    summary, scene, _ = ingest(archive, tmp_path / "out")
    assert summary["input"] == "scene" and summary["images"] == 3
    assert (scene / "split.json").read_text().count("v1.png") == 1


def test_input_errors_are_user_errors(tmp_path):
    empty_zip = tmp_path / "empty.zip"
    with zipfile.ZipFile(empty_zip, "w") as zf:
        zf.writestr("__MACOSX/._x", b"")
    not_zip = tmp_path / "bad.zip"
    not_zip.write_bytes(b"not a zip at all")
    unsupported = tmp_path / "model.obj"
    unsupported.write_text("v 0 0 0")
    single = write_photos(tmp_path / "one", ["only.png"])[0]
    nothing = tmp_path / "nothing"
    nothing.mkdir()
    (nothing / "readme.md").write_text("hi")
    cases = [
        (empty_zip, "no_images", "the zip holds no images"),
        (not_zip, "corrupt_zip", "does not open as a zip"),
        (unsupported, "input_unsupported", "unsupported input file"),
        (single, "single_view_needs_diffusion", "a single photo needs a diffusion inpainter"),
        (single.parent, "single_view_needs_diffusion", "inpainter 'opencv' cannot"),
        (nothing, "no_images", "no photos"),
        (tmp_path / "missing", "input_missing", "not found"),
    ]
    for path, code, message in cases:
        with pytest.raises(UserError, match=message) as err:
            ingest(path, tmp_path / f"out_{code}")
        assert err.value.code == code, path


def test_an_unreadable_photo_refuses_the_input(tmp_path):
    src = tmp_path / "photos"
    write_photos(src, ["a.png", "b.png", "c.png"])
    (src / "broken.jpg").write_bytes(b"\xff\xd8\xff\xe0 truncated")
    with pytest.raises(UserError, match="file 'broken.jpg' does not decode as an image") as err:
        ingest(src, tmp_path / "out")
    assert err.value.code == "corrupt_image"


def test_too_few_photos_is_a_user_error(tmp_path):
    src = tmp_path / "photos"
    write_photos(src, ["a.png", "b.png"])
    with pytest.raises(UserError, match="gives 2 usable images; at least 3") as err:
        ingest(src, tmp_path / "out", min_images=3)
    assert err.value.code == "too_few_images"
