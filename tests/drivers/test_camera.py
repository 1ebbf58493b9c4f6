"""Camera exports: FLIR radiometric JPEGs written in the real format, CSV matrices, L1/A1/A2, watcher."""

import os

import numpy as np
import pytest
from PIL import Image

from drivers.camera import CameraFileError, read_export, read_flir_jpeg, read_flir_jpeg_flyr, read_temperature_csv
from drivers.camera.regions import TyreGeometry, annotate, tyre_statistics
from drivers.camera.watcher import ExportWatcher
from drivers.config import CameraConfig
from plc_sim.flir_export import encode_flir_jpeg, write_flir_jpeg
from tests.conftest import StepClock


def scene(width=160, height=120, hot=80.0):
    y, x = np.mgrid[0:height, 0:width]
    return 22.0 + (hot - 22.0) * np.exp(-((x - width / 2) ** 2 + (y - height / 2) ** 2) / (2 * (width / 5) ** 2))


@pytest.mark.parametrize("raw_format", ["png", "raw"])
def test_written_image_reads_back_and_agrees_with_flyr(tmp_path, raw_format):
    truth = scene(hot=140.0)
    path = write_flir_jpeg(tmp_path / "IR_0001.jpg", truth, raw_format=raw_format)
    fast = read_flir_jpeg(path)
    reference = read_flir_jpeg_flyr(path)
    assert fast.shape == truth.shape == reference.shape
    assert np.abs(fast.celsius - truth).max() < 0.1            # 16-bit counts
    assert np.abs(fast.celsius - reference.celsius).max() < 1e-5
    assert Image.open(path).format == "JPEG"                   # a viewer still shows a picture


def test_emissivity_and_reflected_overrides_match_flyr(tmp_path):
    path = write_flir_jpeg(tmp_path / "a.jpg", scene())
    stored = read_flir_jpeg(path)
    lower = read_flir_jpeg(path, emissivity=0.85, reflected_c=30.0)
    reference = read_flir_jpeg_flyr(path, emissivity=0.85, reflected_c=30.0)
    assert np.abs(lower.celsius - reference.celsius).max() < 1e-5
    hot = stored.celsius > 60
    assert (lower.celsius[hot] > stored.celsius[hot]).all()     # less emissive: same counts mean hotter
    with pytest.raises(ValueError, match="emissivity"):
        read_flir_jpeg(path, emissivity=1.5)


def corrupt_variants(tmp_path):
    good = encode_flir_jpeg(scene(320, 240), raw_format="raw")  # 150 kB: three APP1 chunks
    plain = tmp_path / "plain.jpg"
    Image.fromarray(np.zeros((8, 8), np.uint8)).save(plain, format="JPEG")
    second = good.index(b"FLIR\x00\x01\x01")  # the second APP1 chunk's header
    variants = {
        "text.jpg": (b"hello, not a picture", "not a JPEG"),
        "plain.jpg": (plain.read_bytes(), "no FLIR radiometric data"),
        "half.jpg": (good[: len(good) // 2], "truncated"),
        "hole.jpg": (good[:second - 4] + good[second - 2 + int.from_bytes(good[second - 2:second], "big"):],
                     "missing"),
        "empty.jpg": (b"", "not a JPEG"),
    }
    for name, (data, _) in variants.items():
        (tmp_path / name).write_bytes(data)
    return {name: why for name, (_, why) in variants.items()}


def test_malformed_files_name_the_file(tmp_path):
    for name, why in corrupt_variants(tmp_path).items():
        with pytest.raises(CameraFileError) as info:
            read_flir_jpeg(tmp_path / name)
        assert str(tmp_path / name) in str(info.value) and why in str(info.value), str(info.value)
    with pytest.raises(CameraFileError, match="flyr could not read it"):
        read_flir_jpeg_flyr(tmp_path / "text.jpg")
    with pytest.raises(CameraFileError, match="cannot be read"):
        read_flir_jpeg(tmp_path / "absent.jpg")


def test_corrupt_png_inside_is_reported(tmp_path):
    data = bytearray(encode_flir_jpeg(scene()))
    at = data.index(b"\x89PNG") + 40
    data[at:at + 64] = bytes(64)
    (tmp_path / "badpng.jpg").write_bytes(bytes(data))
    with pytest.raises(CameraFileError, match="badpng.jpg: RawData PNG is corrupt"):
        read_flir_jpeg(tmp_path / "badpng.jpg")


def test_csv_exports(tmp_path):
    matrix = np.array([[21.5, 22.25, 23.0], [30.0, 31.5, 80.125]])
    comma = tmp_path / "comma.csv"
    comma.write_text("File:,IR_0001.jpg\nTemperature unit:,C\n" + "\n".join(",".join(map(str, r)) for r in matrix))
    semi = tmp_path / "semi.csv"
    semi.write_text("\n".join(";".join(f"{v}".replace(".", ",") for v in r) + ";" for r in matrix))
    for path in (comma, semi):
        np.testing.assert_array_equal(read_temperature_csv(path).celsius, matrix)
        np.testing.assert_array_equal(read_export(path).celsius, matrix)
    ragged = tmp_path / "ragged.csv"
    ragged.write_text("1,2,3\n4,5\n")
    with pytest.raises(CameraFileError, match="ragged.csv: line 2: 2 values, the matrix has 3 columns"):
        read_temperature_csv(ragged)
    words = tmp_path / "words.csv"
    words.write_text("a,b\nc,d\n")
    with pytest.raises(CameraFileError, match="no temperature matrix"):
        read_temperature_csv(words)
    with pytest.raises(CameraFileError, match="unsupported export type"):
        read_export(tmp_path / "image.bmp")


def test_tyre_statistics_follow_line_and_regions():
    img = np.full((100, 120), 25.0)
    img[10:20, 10:30] = 90.0                     # A1 band
    img[40:50, 60:80] = 70.0                     # A2 rim edge
    img[60:91, 100] = np.linspace(40.0, 70.0, 31)  # along L1
    geometry = TyreGeometry(((100, 60), (100, 90)), (10, 10, 20, 10), (60, 40, 20, 10))
    stats = tyre_statistics(img, geometry)
    assert stats == {"tyre_avg_c": pytest.approx(55.0), "tyre_max_c": 90.0, "rim_c": 70.0}
    with pytest.raises(ValueError, match="region A2 .* does not fit the 50×50 image"):
        tyre_statistics(img[:50, :50], TyreGeometry(((1, 1), (2, 2)), (0, 0, 5, 5), (45, 45, 10, 10)))
    with pytest.raises(ValueError, match="L1 end"):
        tyre_statistics(img, TyreGeometry(((1, 1), (200, 2)), (0, 0, 5, 5), (0, 0, 5, 5)))


def test_default_geometry_fits_a_t640_frame_and_annotates(tmp_path):
    geometry = TyreGeometry.from_config(CameraConfig())
    img = scene(640, 480)
    geometry.check(img.shape)
    out = annotate(img, geometry, tmp_path / "geometry.png", title="T640 frame")
    assert out.read_bytes()[:4] == b"\x89PNG" and Image.open(out).size[0] >= 600


def test_watcher_picks_each_complete_export_once_in_order(tmp_path):
    clock = StepClock()
    watcher = ExportWatcher(CameraConfig(interval_s=30.0), clock=clock, directory=tmp_path)
    assert watcher.poll() == []
    for k in range(3):
        path = write_flir_jpeg(tmp_path / f"IR_{k:04d}.jpg", scene(hot=60.0 + k))
        os.utime(path, ns=(k * 10**9, k * 10**9))
    got = watcher.poll()
    assert [e.path.name for e in got] == ["IR_0000.jpg", "IR_0001.jpg", "IR_0002.jpg"]
    assert all(e.ok for e in got) and got[2].thermogram.celsius.max() > got[0].thermogram.celsius.max()
    assert watcher.poll() == []


def test_watcher_waits_for_half_written_files_and_survives_bad_ones(tmp_path):
    clock = StepClock()
    watcher = ExportWatcher(CameraConfig(interval_s=30.0), clock=clock, directory=tmp_path)
    data = encode_flir_jpeg(scene())
    growing = tmp_path / "IR_0005.jpg"
    growing.write_bytes(data[:5000])
    assert watcher.poll() == []                 # no end-of-image marker, first sight
    growing.write_bytes(data[:9000])
    assert watcher.poll() == []                 # still growing
    growing.write_bytes(data)
    (tmp_path / "IR_0006.jpg").write_bytes(b"\xff\xd8garbage\xff\xd9")
    got = {e.path.name: e for e in watcher.poll()}
    assert got["IR_0005.jpg"].ok
    assert not got["IR_0006.jpg"].ok and "IR_0006.jpg" in got["IR_0006.jpg"].error
    assert watcher.errors == 1
    write_flir_jpeg(tmp_path / "IR_0007.jpg", scene())
    assert [e.path.name for e in watcher.poll()] == ["IR_0007.jpg"]


def test_watcher_finds_an_export_renamed_into_place_within_one_tick_of_the_folders_clock(tmp_path):
    """Written under a temporary name, then renamed (plc_sim.flir_export, and many export tools): a
    poll between the two sees the hidden file, and the rename may leave the folder's mtime as it was
    (file system timestamps are coarse). The watcher lists again, rather than trust that mtime."""
    clock = StepClock()
    watcher = ExportWatcher(CameraConfig(interval_s=30.0), clock=clock, directory=tmp_path)
    assert watcher.poll() == []
    part = tmp_path / ".part-0001.jpg"
    part.write_bytes(encode_flir_jpeg(scene()))
    assert watcher.poll() == []                     # the hidden file is not an export
    at = os.stat(tmp_path).st_mtime_ns
    part.rename(tmp_path / "IR_0001.jpg")
    os.utime(tmp_path, ns=(at, at))                 # the rename within the same tick of the folder's clock
    assert [e.path.name for e in watcher.poll()] == ["IR_0001.jpg"]
    assert watcher.poll() == []                     # once, and nothing new after it


def test_watcher_reports_silence(tmp_path):
    clock = StepClock()
    watcher = ExportWatcher(CameraConfig(interval_s=30.0), clock=clock, directory=tmp_path)
    write_flir_jpeg(tmp_path / "IR_0001.jpg", scene())
    clock.sleep(5)
    watcher.poll()
    clock.sleep(59)
    assert watcher.silent_for_s() == 59 and not watcher.stalled()
    clock.sleep(2)
    assert watcher.stalled()
