"""Datasets as memory-mapped arrays, written back byte for byte, and re-drifted as the command does."""

import warnings

import numpy as np
import pytest

import echoslam


@pytest.fixture()
def dataset_dir(cli, tmp_path, scenario_file):
    cli("simulate", scenario_file, "--out", "dataset", cwd=tmp_path)
    return tmp_path / "dataset"


def test_dataset_opens_memory_mapped(dataset_dir):
    dataset = echoslam.Dataset.open(dataset_dir)
    assert isinstance(dataset.records, np.memmap) and dataset.partial_bytes == 0
    assert dataset.sensors == ["sonar"]
    sonar = dataset.echoes("sonar")
    assert sonar.dtype == np.float32 and sonar.shape[0] == len(dataset)
    assert dataset.odometry.shape == (len(dataset), 3) and not np.isnan(dataset.ground_truth).any()
    assert dataset.wheel_ticks is not None


def test_closed_datasets_are_checked_and_unclosed_ones_warned_of(dataset_dir, tmp_path):
    import shutil

    # The same checksums in Python (zlib.crc32) as the writer's: a clean dataset reads silently.
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        echoslam.Dataset.open(dataset_dir)
    unclosed = tmp_path / "unclosed"
    shutil.copytree(dataset_dir, unclosed)
    (unclosed / "closed.json").unlink()
    with pytest.warns(UserWarning, match="was not closed"):
        echoslam.Dataset.open(unclosed)
    frames = bytearray((dataset_dir / "frames.bin").read_bytes())
    frames[-1] ^= 1
    (dataset_dir / "frames.bin").write_bytes(bytes(frames))
    with pytest.raises(ValueError, match="checksum"):
        echoslam.Dataset.open(dataset_dir)


def test_written_datasets_equal_the_original(dataset_dir, tmp_path):
    dataset = echoslam.Dataset.open(dataset_dir)
    count = echoslam.Dataset.write(tmp_path / "copy", dataset.header, dataset.frames())
    assert count == len(dataset)
    assert (tmp_path / "copy" / "frames.bin").read_bytes() == (dataset_dir / "frames.bin").read_bytes()
    # A frame that does not fit the header is refused with its index.
    frames = list(dataset.frames())[:3]
    frames[2]["echoes"] = [np.zeros((1, 3), dtype=np.float32)]
    with pytest.raises(echoslam.EchoslamError, match="frame 2"):
        echoslam.write_dataset(tmp_path / "bad", dataset.header, frames)


def test_drift_odometry_equals_the_drift_command(cli, dataset_dir, tmp_path):
    cli("drift", dataset_dir, "--bias", "1", "--noise", "0.5", "--seed", "4", "--out", "drifted", cwd=tmp_path)
    expected = echoslam.Dataset.open(tmp_path / "drifted").odometry
    dataset = echoslam.Dataset.open(dataset_dir)
    drift = {"bias_factor": 1.0, "noise_factor": 0.5}
    got = echoslam.drift_odometry(dataset.odometry, drift, 4, dataset.header, wheel_ticks=np.asarray(dataset.wheel_ticks))
    assert np.array_equal(got, expected)
    # Without ticks the recorded increments are drifted; b = 0 with no noise leaves them as they are.
    same = echoslam.drift_odometry(dataset.odometry, "bias_factor = 0.0\nnoise_factor = 0.0\n", 1, dataset.header)
    assert np.array_equal(same, dataset.odometry)


def test_a_compact_dataset_reads_as_the_full_one(cli, dataset_dir, tmp_path, scenario_file):
    cli("simulate", scenario_file, "--out", "compact", "--dataset", "compact", cwd=tmp_path)
    assert not (tmp_path / "compact" / "frames.bin").exists()
    compact, full = echoslam.Dataset.open(tmp_path / "compact"), echoslam.Dataset.open(dataset_dir)
    assert compact.header["storage"] == {"adc_codes": True, "zstd_chunk_frames": 16}
    assert compact.records["echo.sonar"].dtype == np.int16
    # Lossless: every sample, bit for bit, and every pose.
    assert np.array_equal(compact.echoes("sonar").view(np.uint32), full.echoes("sonar").view(np.uint32))
    assert np.array_equal(compact.odometry, full.odometry) and np.array_equal(compact.ground_truth, full.ground_truth)
    size = (tmp_path / "compact" / "frames.zst").stat().st_size
    assert 2 * size < (dataset_dir / "frames.bin").stat().st_size
